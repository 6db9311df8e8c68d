"""A fuzzed corpus of damaged MCAP files: the reader and `mimic info` / `curate` / `view --save` on each.

Sources: a 4 s simulated log at 32x18 (four zstd chunks: camera, depth,
semantics, state; a summary with a CRC), a 2 s synthetic log in five lz4
chunks, the same messages rewritten in uncompressed chunks without message
indexes or CRCs (as some writers make them: the reader must walk the chunks),
and every file in ``../shared/data/external-mcap`` (other writers: Go and
C++, zstd and uncompressed chunks, the C++ ones without chunk CRCs). From
each, seeded (:data:`SEED`):

- truncations at every 5% of the file (5% ... 95%);
- single flipped bytes (XOR with a random non-zero value): in each chunk's
  header (opcode, length, times, sizes, compression), its records (the data),
  its CRC field and the message indexes after it, two positions for each; in
  the compression name and in the compressed frame's own header;
- the summary removed (cut at the DataEnd record, and just after it), and
  so with a flipped byte in the first schema record of the data section
  (where the file lets it be flipped in place), or with a chunk claiming
  512 MiB uncompressed; a flipped byte in the summary (its CRC reveals it),
  and in a chunk index of a summary without a CRC (only the data reveals it);
- a footer pointing outside the file (just past its end, and at 2**63);
- huge record lengths (2**62) on the first record after the header, the
  first chunk, the first message index and the first summary record, and,
  in uncompressed chunks, on the first message inside the chunk;
- and once: a zero-length file, the magic alone, and a non-MCAP file renamed
  ``.mcap``.

433 cases. For every one:

- the reader (:func:`mimic_core.io.open_log`, then every message of every
  channel) raises nothing but a ``MimicError`` naming the file in one line,
  and only when no message lies before the damage;
- every message wholly before the first damaged byte is read back unchanged.
  The undamaged file's messages and the top-level records holding them come
  from the official ``mcap`` stream parser; a message in a compressed chunk,
  or in one with a CRC, lies where its chunk record does (damage anywhere in
  the chunk can make it unreadable), one in a chunk without compression or
  CRC where its own record does (:func:`_expected`). No message is made up,
  unless the damage is in a chunk without a CRC (nothing can reveal it);
- damage is never silent: a case that reports no issue reads exactly the
  undamaged file's messages, and a file the recovery scan had to rebuild
  always reports something;
- memory: the peak of Python allocations (``tracemalloc``) over the open and
  the read stays under ``MEMORY_FACTOR`` times the file's size plus
  ``MEMORY_BASE``. Intact, these files peak at 2.0x to 6.2x their size: the
  chunk cache holds decompressed chunks (zstd shrinks the simulator's raw
  depth and semantic images about fourfold), and the decoders and indexes
  take a fixed ~50 kB, most of it for the 10 kB files. The worst damaged case
  peaks at 64% of the limit (the recovery scan of the simulated log, all four
  chunks decompressed in the cache: 7.2x its size), while one declared length
  honoured (2**62 bytes, or a chunk claiming up to 1 GiB) would exceed it by
  orders of magnitude;
- ``mimic info`` (the CLI entry point in this process, stderr captured): no
  traceback; exit 0 with only ``warning:`` lines on stderr, at least one naming
  the file when the reader reported an issue at open (chunks are checked when
  first read, so damage in a chunk info never reads is not its to report), or
  exit 1 with one last ``error: <file>: ...`` line exactly when the reader
  raised.

``mimic curate`` and ``mimic view --save`` take 0.1 to 0.5 s a case, so they
run on a representative subset of 48 (``Case.curate_and_view``): the
simulated log's truncations at 10, 30, 50, 70 and 90%, one flip in each
region of each of its chunks, its compression-name, summary, footer and
length cases, the three files that are not logs, and for each other source
the cut at 50% and one flipped data byte of its first chunk (files without a
camera: curate refuses them in one line). For them: no traceback; exit 0 with
only ``warning:`` lines (and view's own progress lines), or exit 1 with one
last ``error: <file>: ...`` line after the warnings met on the way.

The whole file takes about 23 s wall here (2 cores, shared: load average 3).
"""

from __future__ import annotations

import hashlib
import re
import struct
import tracemalloc
import warnings
import zlib
from collections import Counter, defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from iohelpers import (
    MAGIC,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    chunk_layouts,
    inner_messages,
    messages_by_top_record,
    rewrite_plain,
    top_level_records,
)

from mimic_core.errors import MimicError
from mimic_core.io import open_log
from mimic_viz.cli import main

SEED = 20260115
EXTERNAL = (Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "external-mcap").resolve()
EXTERNAL_FILES = sorted(EXTERNAL.glob("*.mcap")) if EXTERNAL.is_dir() else []
FLIPS_PER_REGION = 2
MEMORY_FACTOR = 8
MEMORY_BASE = 512 * 1024
OP_MESSAGE_INDEX = 0x07
OP_MESSAGE = 0x05


@dataclass(frozen=True)
class Source:
    """An undamaged file and what the official parser finds in it."""

    name: str
    data: bytes
    by_record: list  # [(TopRecord, [(topic, log_time, data)])]
    inner: list  # [(file offset, end, (topic, log_time, data))] of messages in uncompressed chunks without a CRC

    @property
    def messages(self) -> list:
        return [m for _r, msgs in self.by_record for m in msgs]


@dataclass(frozen=True)
class Case:
    name: str
    data: bytes
    first_damage: int  # offset of the first damaged (or missing) byte
    undetectable: bool = False  # damage inside a chunk without a CRC: the bytes read may be changed silently
    curate_and_view: bool = False


def _digest(msgs) -> Counter:
    return Counter((topic, t, hashlib.blake2b(bytes(d), digest_size=12).digest()) for topic, t, d in msgs)


def _flip(data: bytes, pos: int, rng) -> bytes:
    bad = bytearray(data)
    bad[pos] ^= int(rng.integers(1, 256))
    return bytes(bad)


def _with_u64(data: bytes, pos: int, value: int) -> bytes:
    bad = bytearray(data)
    struct.pack_into("<Q", bad, pos, value)
    return bytes(bad)


def _cases(src: Source) -> list[Case]:
    """Every damaged copy of ``src`` (see the module docstring), seeded by :data:`SEED` and the source's name."""
    rng = np.random.default_rng([SEED, zlib.crc32(src.name.encode())])
    full = src.name == "sim"  # the source whose every kind of case also goes through curate and view
    return (
        _truncations(src, full)
        + _chunk_damage(src, rng, full)
        + _summary_damage(src, rng, full)
        + _huge_lengths(src, full)
    )


def _layout(data: bytes):
    recs = top_level_records(data)
    footer = next(r for r in recs if r.opcode == OP_FOOTER)
    data_end = next(r for r in recs if r.opcode == OP_DATA_END)
    summary_start = struct.unpack_from("<Q", data, footer.offset + 9)[0]
    return recs, footer, data_end, summary_start


def _truncations(src: Source, full: bool) -> list[Case]:
    n = len(src.data)
    return [
        Case(
            f"cut_{pct}pct",
            src.data[: n * pct // 100],
            n * pct // 100,
            curate_and_view=(full and pct % 20 == 10) or pct == 50,
        )
        for pct in range(5, 100, 5)
    ]


def _chunk_damage(src: Source, rng, full: bool) -> list[Case]:
    data = src.data
    recs, _footer, data_end, _summary_start = _layout(data)
    chunks = chunk_layouts(data)
    out = []
    for i, ch in enumerate(chunks):
        crc = struct.unpack_from("<I", data, ch.crc_offset)[0]
        header = [p for p in range(ch.offset, ch.records_offset) if not ch.crc_offset <= p < ch.crc_offset + 4]
        following = chunks[i + 1].offset if i + 1 < len(chunks) else data_end.offset
        indexes = [
            p
            for r in recs
            if ch.end <= r.offset < following and r.opcode == OP_MESSAGE_INDEX
            for p in range(r.offset, r.end)
        ]  # no CRC covers a message index
        regions = {
            "header": header,
            "crc": range(ch.crc_offset, ch.crc_offset + 4),
            "data": range(ch.records_offset, ch.records_offset + ch.records_size),
            "message_index": indexes,
        }
        for region, positions in regions.items():
            for k in range(FLIPS_PER_REGION if len(positions) else 0):
                pos = int(positions[int(rng.integers(0, len(positions)))])
                out.append(
                    Case(
                        f"chunk{i}_{region}_flip{k}@{pos}",
                        _flip(data, pos, rng),
                        pos,
                        undetectable=region == "data" and crc == 0,
                        curate_and_view=k == 0
                        and region != "message_index"
                        and (full or (i == 0 and region == "data")),
                    )
                )
        if ch.compression:  # the name of the compression, and the compressed frame's own header
            pos = ch.compression_offset + int(rng.integers(0, len(ch.compression)))
            out.append(Case(f"chunk{i}_compression_name_flip@{pos}", _flip(data, pos, rng), pos, curate_and_view=full))
            pos = ch.records_offset + int(rng.integers(0, min(12, ch.records_size)))
            out.append(Case(f"chunk{i}_frame_header_flip@{pos}", _flip(data, pos, rng), pos))
        else:  # an inner record is plain bytes here: give the first message a huge length
            pos = _first_inner_message(data, ch)
            if pos is not None:
                out.append(
                    Case(
                        f"chunk{i}_inner_message_huge_length",
                        _with_u64(data, pos + 1, 2**62),
                        pos + 1,
                        undetectable=crc == 0,
                        curate_and_view=full,
                    )
                )
    return out


def _summary_damage(src: Source, rng, full: bool) -> list[Case]:
    data = src.data
    recs, footer, data_end, summary_start = _layout(data)
    no_summary = data[: data_end.offset]
    out = [
        Case("summary_removed", no_summary, data_end.offset, curate_and_view=full),
        Case("summary_cut_after_data_end", data[: data_end.end], data_end.end, curate_and_view=full),
    ]
    schema = _first_schema_in_data(data, recs, data_end.offset)
    if schema is not None:  # read from the data section only when the summary is gone
        pos = int(rng.integers(*schema))
        out.append(Case(f"summary_removed_schema_flip@{pos}", _flip(no_summary, pos, rng), pos, undetectable=True))
    at = chunk_layouts(data)[0].offset + 9 + 16  # nothing contradicts a chunk claiming 512 MiB uncompressed
    out.append(Case("summary_removed_chunk0_claims_512MiB", _with_u64(no_summary, at, 2**29), at))
    for k in range(FLIPS_PER_REGION):
        pos = int(rng.integers(summary_start, footer.offset))
        out.append(Case(f"summary_flip{k}@{pos}", _flip(data, pos, rng), pos, curate_and_view=full and k == 0))
    index = next((r for r in recs if r.offset >= summary_start and r.opcode == OP_CHUNK_INDEX), None)
    if index is not None:  # a summary that lies, with no CRC to tell: a chunk index's chunk offset is wrong
        pos = index.offset + 9 + 16 + int(rng.integers(0, 3))  # a low byte of the chunk's offset
        no_crc = bytearray(_flip(data, pos, rng))
        struct.pack_into("<I", no_crc, footer.offset + 9 + 16, 0)
        out.append(Case(f"summary_without_crc_chunk_index_flip@{pos}", bytes(no_crc), pos, curate_and_view=full))
    at = footer.offset + 9  # the footer's summary start
    out.append(Case("footer_points_past_the_end", _with_u64(data, at, len(data) + 1000), at, curate_and_view=full))
    out.append(Case("footer_points_at_2**63", _with_u64(data, at, 2**63), at, curate_and_view=full))
    return out


def _huge_lengths(src: Source, full: bool) -> list[Case]:
    recs, footer, _data_end, summary_start = _layout(src.data)
    targets = {
        "first_record": recs[1],
        "first_chunk": next(r for r in recs if r.opcode == OP_CHUNK),
        "first_message_index": next((r for r in recs if r.opcode == OP_MESSAGE_INDEX), None),
        "first_summary_record": next((r for r in recs if summary_start <= r.offset < footer.offset), None),
    }
    return [
        Case(f"huge_length_{what}", _with_u64(src.data, rec.offset + 1, 2**62), rec.offset + 1, curate_and_view=full)
        for what, rec in targets.items()
        if rec is not None
    ]


def _first_schema_in_data(data: bytes, recs, data_end: int) -> tuple[int, int] | None:
    """(start, end) of the first schema record's content in the data section: at the top level or
    in an uncompressed chunk (a compressed one cannot be flipped in place)."""
    for r in recs:
        if r.offset >= data_end:
            return None
        if r.opcode == 0x03:
            return r.offset + 9, r.end
        if r.opcode == OP_CHUNK:
            for ch in chunk_layouts(data):
                if ch.offset == r.offset and ch.compression == "":
                    pos, end = ch.records_offset, ch.records_offset + ch.records_size
                    while pos + 9 <= end:
                        op, length = struct.unpack_from("<BQ", data, pos)
                        if op == 0x03:
                            return pos + 9, pos + 9 + length
                        pos += 9 + length
    return None


def _first_inner_message(data: bytes, ch) -> int | None:
    found = inner_messages(data, ch, topics=defaultdict(str))
    return found[0][0] if found else None


NOT_LOGS = [
    Case("zero_length", b"", 0, curate_and_view=True),
    Case("magic_only", MAGIC, len(MAGIC), curate_and_view=True),
    Case(
        "not_mcap_renamed",
        b"# A README, renamed .mcap\n\n" + b"Some notes about a log.\n" * 200,
        0,
        curate_and_view=True,
    ),
]


@pytest.fixture(scope="module")
def sources(tmp_path_factory) -> dict[str, Source]:
    from mimic_core.io.synthetic import write_synthetic_log
    from mimic_core.sim.simulate import SimConfig, simulate_log

    d = tmp_path_factory.mktemp("fuzz_sources")
    sim = simulate_log(d / "sim.mcap", SimConfig(seconds=4.0, seed=5, width=32, height=18)).path
    lz4 = d / "lz4.mcap"
    write_synthetic_log(lz4, 2.0, width=32, height=18, compression="lz4", chunk_size=16 * 1024)
    plain = d / "plain.mcap"
    rewrite_plain(lz4, plain)
    paths = {"sim": sim, "synthetic_lz4": lz4, "plain_no_index_no_crc": plain, **{p.stem: p for p in EXTERNAL_FILES}}
    return {name: _source(name, p) for name, p in paths.items()}


def _source(name: str, path: Path) -> Source:
    from mcap.reader import make_reader

    data = path.read_bytes()
    with open(path, "rb") as f:
        topics = {cid: c.topic for cid, c in make_reader(f).get_summary().channels.items()}
    inner = [
        m
        for ch in chunk_layouts(data)
        if ch.compression == "" and struct.unpack_from("<I", data, ch.crc_offset)[0] == 0
        for m in inner_messages(data, ch, topics)
    ]
    return Source(name, data, messages_by_top_record(path), inner)


def _expected(src: Source, first_damage: int) -> Counter:
    """The undamaged file's messages wholly before the first damaged byte.

    A message in a top-level record counts when the record ends before it: a compressed chunk's
    bytes, or a chunk's CRC, cover every message in it. In a chunk without compression and CRC, a
    message counts when its own record ends before the damage.
    """
    msgs = [m for r, ms in src.by_record if r.end <= first_damage for m in ms]
    for r, _ms in src.by_record:
        if r.opcode == OP_CHUNK and r.offset < first_damage < r.end:
            msgs += [m for start, end, m in src.inner if r.offset < start and end <= first_damage]
    return _digest(msgs)


def _read_everything(path: Path):
    """(messages as a digest Counter, issues, issues at open, error, peak bytes) through the toolkit's reader.

    Two passes: the first, traced, only opens and reads (the peak is the reader's alone, not this
    test's bookkeeping); the second collects what was read.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tracemalloc.start()
        try:
            try:
                with open_log(path) as log:
                    for _m in log.file.iter_messages(list(log.file.channels)):
                        pass
            except MimicError:
                pass
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        got, issues, opened, error = Counter(), [], [], None
        try:
            with open_log(path) as log:
                opened = list(log.issues)  # what `mimic info` must show; chunks are checked as they are read
                f = log.file
                topics = {cid: ch.topic for cid, ch in f.channels.items()}
                got = _digest(
                    (topics.get(m.channel_id, "?"), m.log_time, m.data) for m in f.iter_messages(list(f.channels))
                )
                issues = list(log.issues)
                if f.recovered_by_scan and not issues:
                    issues = None  # a file that needed the recovery scan but reports nothing: silent
        except MimicError as e:
            error = e
    return got, issues, opened, error, peak


def _cli(capsys, *argv) -> tuple[int, str]:
    rc = main([str(a) for a in argv])
    return rc, capsys.readouterr().err


def _check_cli(
    what: str, rc: int, err: str, path: Path, *, must_warn: bool = False, report_lines: bool = False
) -> list[str]:
    """No traceback; exit 0 with warnings (and, with ``report_lines``, the command's own progress lines),
    or exit 1 with one last ``error: <file>: ...`` line after the warnings met on the way."""
    lines = err.strip().splitlines()
    warned = [ln for ln in lines if ln.startswith("warning: ")]
    errors = [ln for ln in lines if ln.startswith("error: ")]
    other = [ln for ln in lines if not ln.startswith(("warning: ", "error: "))]
    if "Traceback" in err or "internal error" in err:
        return [f"{what}: a traceback or internal error: {err.strip()[-300:]}"]
    if rc == 0:
        if errors or (other and not report_lines):
            return [f"{what}: exit 0 with other lines than warnings: {(errors or other)[:3]}"]
        if must_warn and not any(ln.startswith(f"warning: {path}: ") for ln in warned):
            return [f"{what}: exit 0 without a warning, but the reader reported issues when opening"]
        return []
    if rc == 1:
        if len(errors) != 1 or lines[-1] != errors[0] or not errors[0].startswith(f"error: {path}: ") or other:
            return [f"{what}: exit 1 without one last error line naming the file: {lines[-3:]}"]
        return []
    return [f"{what}: exit {rc}: {lines[-1:]}"]


def _check_case(capsys, case: Case, src: Source | None, path: Path, tmp: Path) -> list[str]:
    path.write_bytes(case.data)
    problems = []
    got, issues, opened, error, peak = _read_everything(path)
    expected = _expected(src, case.first_damage) if src else Counter()
    limit = MEMORY_FACTOR * len(case.data) + MEMORY_BASE
    if peak > limit:
        problems.append(f"peak memory {peak} B > {limit} B for a {len(case.data)} B file")
    if error is not None:
        if str(path) not in str(error) or "\n" in str(error):
            problems.append(f"the error does not name the file in one line: {error}")
        if expected:
            problems.append(
                f"{type(error).__name__} ({error}) although {sum(expected.values())} messages lie before the damage"
            )
    else:
        if issues is None:
            problems.append("silent: the file was recovered by a linear scan, but no issue was reported")
            issues = []
        if missing := expected - got:
            problems.append(
                f"lost {sum(missing.values())} of the {sum(expected.values())} messages before the "
                f"damage at byte {case.first_damage}; issues: {[i.message[-90:] for i in issues]}"
            )
        if src is not None and not case.undetectable and (made_up := got - _digest(src.messages)):
            problems.append(f"{sum(made_up.values())} messages read that the undamaged file does not hold")
        if not issues and src is not None and not case.undetectable and got != _digest(src.messages):
            problems.append("silent: no issue reported, but the messages read differ from the undamaged file's")
    rc, err = _cli(capsys, "info", path)
    problems += _check_cli("mimic info", rc, err, path, must_warn=bool(opened))
    if (rc == 1) != (error is not None):
        problems.append(f"mimic info exits {rc} but the reader {'raised' if error else 'did not raise'}")
    if case.curate_and_view:
        rc, err = _cli(capsys, "curate", path, "--out", tmp / "catalog.parquet")
        problems += _check_cli("mimic curate", rc, err, path)
        rc, err = _cli(capsys, "view", path, "--save", tmp / "view.rrd")
        problems += _check_cli("mimic view --save", rc, err, path, report_lines=True)
    return problems


SOURCE_NAMES = ["sim", "synthetic_lz4", "plain_no_index_no_crc", *[p.stem for p in EXTERNAL_FILES]]


@pytest.mark.parametrize("name", SOURCE_NAMES)
def test_damaged_copies_of_a_log(capsys, tmp_path, sources, name):
    src = sources[name]
    cases = _cases(src)
    assert len(cases) >= 30
    failures = []
    for case in cases:
        for p in _check_case(capsys, case, src, tmp_path / f"{name}.mcap", tmp_path):
            failures.append(f"{name} {case.name}: {p}")
    assert not failures, f"{len(failures)} problems:\n" + "\n".join(failures)


def test_files_that_are_not_logs(capsys, tmp_path):
    failures = []
    for case in NOT_LOGS:
        failures += [f"{case.name}: {p}" for p in _check_case(capsys, case, None, tmp_path / "x.mcap", tmp_path)]
    assert not failures, "\n".join(failures)


def test_the_corpus_is_what_the_docstring_says(sources):
    """Every kind of case exists for every source (a source without chunks or a summary would test less)."""
    total = len(NOT_LOGS)
    for name, src in sources.items():
        cases = _cases(src)
        names = [c.name for c in cases]
        chunks = chunk_layouts(src.data)
        assert chunks, name
        assert sum(n.startswith("cut_") for n in names) == 19, name
        for region in ("header", "crc", "data"):
            flips = [n for n in names if re.match(rf"chunk\d+_{region}_flip", n)]
            assert len(flips) == FLIPS_PER_REGION * len(chunks), (name, region)
        for kind in (
            "summary_removed",
            "summary_flip",
            "footer_points_past_the_end",
            "huge_length_first_chunk",
            "huge_length_first_record",
        ):
            assert any(n.startswith(kind) for n in names), (name, kind)
        total += len(cases)
    assert total >= 300, total
