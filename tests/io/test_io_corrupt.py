"""Damaged files made in the tests: only the toolkit's own errors, nothing before the damage lost, warnings that
say what happened."""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest
from iohelpers import (
    MAGIC,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    as_multiset,
    chunk_layouts,
    inner_messages,
    issues_of,
    make_log,
    messages_by_top_record,
    official_messages,
    recovered_messages,
    rewrite_plain,
    top_level_records,
)

from mimic_core.errors import (
    CorruptLogError,
    FrameIndexError,
    LogError,
    MimicError,
    NoCameraError,
    NotMcapError,
    UnsupportedCompressionError,
)
from mimic_core.io import open_log
from mimic_core.io.describe import describe_log

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


def exercise(path):
    """open_log + trajectory + every frame + describe_log. Returns (log, recovered messages) or (None, error).

    Anything but a MimicError escaping is a failure of the test.
    """
    try:
        log = open_log(path)
    except MimicError as e:
        assert str(path) in str(e), f"error does not name the file: {e}"
        return None, e
    try:
        _ = log.trajectory
        if log.has_camera:
            n = sum(1 for _ in log.frames)
            assert n <= len(log.frames)
        d = describe_log(log)
        assert d["path"] == str(path)
        return log, recovered_messages(log)
    except MimicError as e:
        log.close()
        return None, e


@pytest.fixture(scope="module")
def intact(tmp_path_factory):
    """A 3 s log in ~40 small chunks, with depth (so chunks are not all alike), and what each top record holds."""
    path, written = make_log(tmp_path_factory.mktemp("intact"), seconds=3.0, chunk_size=8 * 1024, compression="lz4")
    return path, written, path.read_bytes(), messages_by_top_record(path)


def _expected_before(by_record, cut: int):
    """Messages held by top-level records that end at or before ``cut``."""
    return [m for rec, msgs in by_record if rec.end <= cut for m in msgs]


def _truncation_offsets(size: int) -> list[int]:
    spread = np.linspace(0, size - 1, 40).astype(int).tolist()
    return sorted(set(spread) | set(range(0, 400)))


def test_truncation_at_many_offsets(intact, tmp_path):
    path, _w, data, by_record = intact
    assert len([r for r, _ in by_record if r.opcode == OP_CHUNK]) > 10
    cut_path = tmp_path / "cut.mcap"
    for cut in _truncation_offsets(len(data)):
        cut_path.write_bytes(data[:cut])
        log, got = exercise(cut_path)
        expected = _expected_before(by_record, cut)
        if log is None:
            assert not expected, f"cut at {cut}: {got!r} although {len(expected)} messages lie before it"
            continue
        with log:
            assert as_multiset(got) == as_multiset(expected), f"cut at {cut}"
            trunc = issues_of(log, "truncated")
            assert len(trunc) == 1, f"cut at {cut}: {log.issues}"
            msg = trunc[0].message
            assert str(cut_path) in msg
            assert f"{cut}" in msg, msg  # where the file ends
            assert f"{len(expected)} messages" in msg, msg


def test_truncation_inside_the_summary_still_warns(intact, tmp_path):
    """Cut after the DataEnd record: no message is lost, but the file is still damaged and says so."""
    path, _w, data, by_record = intact
    data_end = next(r for r, _ in by_record if r.opcode == OP_DATA_END)
    cut_path = tmp_path / "cut.mcap"
    for cut in (data_end.end, data_end.end + 30, len(data) - 10, len(data) - 1):
        cut_path.write_bytes(data[:cut])
        log, got = exercise(cut_path)
        assert log is not None, got
        with log:
            assert as_multiset(got) == as_multiset(official_messages(path))
            assert issues_of(log, "truncated"), f"cut at {cut} of {len(data)}: no warning ({log.issues})"


def test_summary_removed_by_cutting_at_data_end(intact, tmp_path):
    path, w, data, by_record = intact
    data_end = next(r for r, _ in by_record if r.opcode == OP_DATA_END)
    cut_path = tmp_path / "nosummary.mcap"
    cut_path.write_bytes(data[: data_end.offset])
    log, got = exercise(cut_path)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path))
        assert log.file.recovered_by_scan
        assert [f.encoded(k).data for f in [log.frames] for k in range(len(f))] == w["jpeg"]
        np.testing.assert_allclose(log.trajectory.x, w["x"])
        assert log.metadata["robot"]["name"] == "synthetic"
        (t,) = issues_of(log, "truncated")
        assert f"{len(got)} messages" in t.message


def test_zeroed_summary_start_reads_everything_by_scan(intact, tmp_path):
    path, w, data, by_record = intact
    footer = next(r for r, _ in by_record if r.opcode == OP_FOOTER)
    bad = bytearray(data)
    bad[footer.offset + 9 : footer.offset + 9 + 20] = bytes(20)  # summary_start, summary_offset_start, crc
    p = tmp_path / "zeroed.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert log.file.recovered_by_scan
        assert as_multiset(got) == as_multiset(official_messages(path))
        assert len(log.frames) == len(w["jpeg"])


@pytest.mark.parametrize("summary_start", ["past_the_end", "2**63", "inside_the_magic"])
def test_a_footer_pointing_outside_the_file_is_reported(intact, tmp_path, summary_start):
    """Everything is read back by the scan, but the damage was silent."""
    path, _w, data, by_record = intact
    footer = next(r for r, _ in by_record if r.opcode == OP_FOOTER)
    value = {"past_the_end": len(data) + 1000, "2**63": 2**63, "inside_the_magic": 3}[summary_start]
    bad = bytearray(data)
    struct.pack_into("<Q", bad, footer.offset + 9, value)
    p = tmp_path / "footer.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert log.file.recovered_by_scan
        assert as_multiset(got) == as_multiset(official_messages(path))
        (issue,) = issues_of(log, "bad_summary")
        assert str(p) in issue.message and f"byte {value}" in issue.message, issue


@pytest.mark.parametrize("field", ["chunk_offset", "uncompressed_size"])
def test_a_summary_that_lies_about_a_chunk_is_rebuilt_from_the_data(intact, tmp_path, field):
    """A chunk index (in a summary without CRC) that does not match its chunk lost that chunk's messages,
    although the chunk itself is intact."""
    path, _w, data, by_record = intact
    footer = next(r for r, _ in by_record if r.opcode == OP_FOOTER)
    index = [r for r, _ in by_record if r.opcode == OP_CHUNK_INDEX][3]
    bad = bytearray(data)
    struct.pack_into("<I", bad, footer.offset + 9 + 16, 0)  # no summary CRC: nothing reveals the lie but the data
    if field == "chunk_offset":  # start time, end time, then the chunk's offset
        bad[index.offset + 9 + 16] ^= 0x01
    else:  # the last field of the chunk index
        struct.pack_into("<Q", bad, index.end - 8, struct.unpack_from("<Q", data, index.end - 8)[0] + 1)
    p = tmp_path / "lying_summary.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path))
        assert log.file.recovered_by_scan and not issues_of(log, "bad_chunk"), log.issues
        (issue,) = issues_of(log, "bad_summary")
        assert "does not match the file" in issue.message and "rebuilt the index by scanning" in issue.message


def test_a_damaged_chunk_record_keeps_the_summary_for_the_rest(intact, tmp_path):
    """The other way round: the chunk's own length is damaged, so the summary still finds every other chunk."""
    path, _w, data, by_record = intact
    chunk = [r for r, _ in by_record if r.opcode == OP_CHUNK][2]
    bad = bytearray(data)
    struct.pack_into("<Q", bad, chunk.offset + 1, 2**62)
    p = tmp_path / "damaged_chunk.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        lost = _chunk_message_span(path, by_record, chunk)
        assert not log.file.recovered_by_scan
        assert as_multiset(got) == as_multiset(official_messages(path)) - as_multiset(lost)
        (issue,) = issues_of(log, "bad_chunk")
        assert f"byte {chunk.offset}" in issue.message


def _chunk_message_span(path, by_record, chunk):
    for rec, msgs in by_record:
        if rec.offset == chunk.offset:
            return msgs
    raise AssertionError("chunk not found")


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
@pytest.mark.parametrize("with_summary", [True, False])
def test_flipped_bytes_in_a_chunk_skip_only_that_chunk(tmp_path, compression, with_summary):
    path, w = make_log(tmp_path, seconds=3.0, chunk_size=8 * 1024, compression=compression)
    data = path.read_bytes()
    by_record = messages_by_top_record(path)
    chunks = chunk_layouts(data)
    victim = chunks[len(chunks) // 2]
    lost = _chunk_message_span(path, by_record, victim)
    assert lost
    bad = bytearray(data)
    mid = victim.records_offset + victim.records_size // 2
    for i in range(mid, mid + 16):
        bad[i] ^= 0xFF
    if not with_summary:
        de = next(r for r, _ in by_record if r.opcode == OP_DATA_END)
        bad = bad[: de.offset]
    p = tmp_path / "flipped.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        expected = as_multiset(official_messages(path)) - as_multiset(lost)
        assert as_multiset(got) == expected
        (issue,) = issues_of(log, "bad_chunk")
        assert str(p) in issue.message and f"byte {victim.offset}" in issue.message
        # the frames of the other chunks all read; the bad chunk's frames keep their numbers (frame k is the
        # same message whichever chunks were read first) and are never served
        lost_t = {t for topic, t, _ in lost if topic == log.roles["camera"]}
        assert lost_t
        jpegs = {int(t): j for t, j in zip(w["t_ns"], w["jpeg"])}
        fr = log.frames
        assert len(fr) == len(w["jpeg"]) - (0 if with_summary else len(lost_t))  # the scan drops it at open
        served = set()
        for k in range(len(fr)):
            try:
                e = fr.encoded(k)
            except FrameIndexError:
                assert int(fr.t_ns[k]) in lost_t
                continue
            assert e.t_ns not in lost_t and e.data == jpegs[e.t_ns]
            served.add(e.t_ns)
        assert served == set(jpegs) - lost_t
        assert sum(1 for _ in fr) == len(served)
        assert len(log.trajectory) == len(w["t_ns"]) - len({t for topic, t, _ in lost if topic == "/robot/odometry"})


def _patch_compression(data: bytes, old: str, new: str) -> bytes:
    """Rename the compression in every chunk and in every chunk index (same length)."""
    assert len(old) == len(new)
    bad = bytearray(data)
    n = 0
    for c in chunk_layouts(data):
        assert c.compression == old
        bad[c.compression_offset : c.compression_offset + len(old)] = new.encode()
        n += 1
    pat = struct.pack("<I", len(old)) + old.encode()
    for r in top_level_records(data):
        if r.opcode == OP_CHUNK_INDEX:
            i = data.index(pat, r.offset, r.end)
            bad[i + 4 : i + 4 + len(old)] = new.encode()
            n += 1
    assert n
    return bytes(bad)


@pytest.mark.parametrize("with_summary", [True, False])
def test_unknown_compression_is_a_one_line_error(tmp_path, with_summary):
    path, _w = make_log(tmp_path, seconds=1.0, compression="zstd")
    bad = _patch_compression(path.read_bytes(), "zstd", "zzzz")
    if not with_summary:
        de = next(r for r in top_level_records(bad) if r.opcode == OP_DATA_END)
        bad = bad[: de.offset]
    p = tmp_path / "zzzz.mcap"
    p.write_bytes(bad)
    with pytest.raises(UnsupportedCompressionError) as e:
        open_log(p)
    msg = str(e.value)
    assert str(p) in msg and "'zzzz'" in msg and "\n" not in msg


@pytest.mark.parametrize("with_summary", [True, False])
def test_one_chunk_with_a_garbled_compression_name_is_skipped(tmp_path, with_summary):
    """A flipped byte in one chunk's compression name refused the whole file as 'unknown compression'."""
    path, _w = make_log(tmp_path, seconds=3.0, chunk_size=8 * 1024, compression="zstd")
    data = path.read_bytes()
    chunks = chunk_layouts(data)
    victim = chunks[len(chunks) // 2]
    bad = bytearray(data)
    bad[victim.compression_offset + 1] = ord("x")  # zstd -> zxtd, in the chunk record only
    if not with_summary:
        bad = bad[: next(r for r in top_level_records(data) if r.opcode == OP_DATA_END).offset]
    p = tmp_path / "zxtd.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        lost = _chunk_message_span(path, messages_by_top_record(path), victim)
        assert lost and as_multiset(got) == as_multiset(official_messages(path)) - as_multiset(lost)
        (issue,) = issues_of(log, "bad_chunk")
        assert f"byte {victim.offset}" in issue.message and "unknown compression 'zxtd'" in issue.message


@pytest.mark.parametrize("target", ["first_record", "first_chunk", "middle_chunk"])
@pytest.mark.parametrize("with_summary", [True, False])
def test_absurd_top_level_length_is_bounded(tmp_path, with_summary, target):
    """A top-level record (the one right after the header, or a chunk) declares 2**62 bytes."""
    path, _w = make_log(tmp_path, seconds=2.0, chunk_size=8 * 1024)
    data = path.read_bytes()
    recs = top_level_records(data)
    assert recs[0].opcode == 0x01  # the header
    chunks = [r for r in recs if r.opcode == OP_CHUNK]
    rec = {"first_record": recs[1], "first_chunk": chunks[0], "middle_chunk": chunks[len(chunks) // 2]}[target]
    bad = bytearray(data)
    struct.pack_into("<Q", bad, rec.offset + 1, 2**62)
    if not with_summary:
        de = next(r for r in recs if r.opcode == OP_DATA_END)
        bad = bad[: de.offset]
    p = tmp_path / "absurd.mcap"
    p.write_bytes(bytes(bad))
    t0 = time.perf_counter()
    log, got = exercise(p)
    assert time.perf_counter() - t0 < 5.0
    by_record = messages_by_top_record(path)
    if log is None:  # only acceptable when nothing at all lies before the damage
        assert not [m for r, msgs in by_record if r.end <= rec.offset for m in msgs], got
        return
    with log:
        assert log.issues, "the damage must be reported"
        assert any(str(p) in i.message and str(rec.offset) in i.message for i in log.issues), log.issues
        if with_summary:  # the summary still indexes everything after the damaged record
            expected = [m for r, msgs in by_record if r.offset != rec.offset for m in msgs]
        else:  # a linear scan cannot get past a record of unknown length
            expected = [m for r, msgs in by_record if r.end <= rec.offset for m in msgs]
        assert as_multiset(got) == as_multiset(expected)


@pytest.mark.parametrize("with_summary", [True, False])
def test_absurd_length_inside_a_chunk_is_bounded(tmp_path, with_summary):
    """A message record inside an (uncompressed) chunk declares 2**62 bytes; the chunk CRC is zeroed so only the
    length is wrong."""
    path, w = make_log(tmp_path, seconds=2.0, chunk_size=8 * 1024, compression="none")
    data = path.read_bytes()
    chunks = chunk_layouts(data)
    victim = chunks[3]
    bad = bytearray(data)
    struct.pack_into("<I", bad, victim.crc_offset, 0)
    # walk the chunk's inner records to its last message record
    pos, end, last_msg = victim.records_offset, victim.records_offset + victim.records_size, None
    while pos < end:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x05:
            last_msg = pos
        pos += 9 + length
    assert last_msg is not None
    struct.pack_into("<Q", bad, last_msg + 1, 2**62)
    if not with_summary:
        de = next(r for r in top_level_records(data) if r.opcode == OP_DATA_END)
        bad = bad[: de.offset]
    p = tmp_path / "absurd_inner.mcap"
    p.write_bytes(bytes(bad))
    t0 = time.perf_counter()
    log, got = exercise(p)
    assert time.perf_counter() - t0 < 5.0
    assert log is not None, got
    with log:
        by_record = messages_by_top_record(path)
        in_victim = _chunk_message_span(path, by_record, victim)
        others = [m for r, msgs in by_record if r.offset != victim.offset for m in msgs]
        # everything outside the damaged chunk is kept; of the damaged chunk at most the intact messages
        assert as_multiset(others) <= as_multiset(got)
        assert as_multiset(got) <= as_multiset(others) + as_multiset(in_victim)
        assert len(got) < len(others) + len(in_victim)  # the damaged message is not made up
        assert log.issues, "the damaged record must be reported, not dropped silently"
        assert any(str(victim.offset) in i.message or "chunk" in i.message for i in log.issues)


def test_not_mcap_empty_directory_missing(tmp_path):
    txt = tmp_path / "notes.mcap"
    txt.write_text("hello, this is not a log\n" * 10)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    magic_only = tmp_path / "magic_only.mcap"
    magic_only.write_bytes(MAGIC)
    garbage_after_magic = tmp_path / "garbage.mcap"
    garbage_after_magic.write_bytes(MAGIC + bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8)))
    cases = [(txt, NotMcapError), (empty, NotMcapError), (tmp_path, LogError), (tmp_path / "missing.mcap", LogError)]
    for p, err in cases:
        with pytest.raises(err) as e:
            open_log(p)
        msg = str(e.value)
        assert msg.startswith(str(p) + ":") and "\n" not in msg, msg
    assert "empty" in str(pytest.raises(NotMcapError, open_log, empty).value)
    assert "no such file" in str(pytest.raises(LogError, open_log, tmp_path / "missing.mcap").value)
    for p in (magic_only, garbage_after_magic):
        log, got = exercise(p)
        if log is None:
            assert isinstance(got, (CorruptLogError, NoCameraError, LogError)), got
        else:
            with log:
                assert got == [] and log.issues


def test_damaged_message_index_falls_back_to_scanning_the_chunk(intact, tmp_path):
    path, _w, data, by_record = intact
    bad = bytearray(data)
    n = 0
    for rec, _msgs in by_record:
        if rec.opcode == 0x07 and n < 3:  # message index: channel u16, length u32, (time u64, offset u64)*
            struct.pack_into("<Q", bad, rec.offset + 9 + 6 + 8, 2**63 + 5)  # first entry's offset
            n += 1
    assert n == 3
    p = tmp_path / "bad_message_index.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path))


def test_random_byte_damage_never_escapes_as_a_foreign_error(intact, tmp_path):
    """Fuzz: random runs of bytes overwritten, single bits flipped, 0xff runs, anywhere in the file."""
    _path, _w, data, _by_record = intact
    rng = np.random.default_rng(7)
    p = tmp_path / "fuzz.mcap"
    for i in range(150):
        bad = bytearray(data)
        at = int(rng.integers(0, len(data) - 8))
        if i % 3 == 0:
            bad[at : at + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
        elif i % 3 == 1:
            bad[at] ^= 1 << int(rng.integers(0, 8))
        else:
            bad[at : at + 8] = b"\xff" * 8
        p.write_bytes(bytes(bad))
        log, _got = exercise(p)
        if log is not None:
            log.close()


@pytest.mark.parametrize("with_summary", [True, False])
def test_a_damaged_record_in_a_chunk_without_message_index_keeps_what_lies_before(tmp_path, with_summary):
    """Chunks without message index or CRC are walked; a record there with an absurd length raised the
    internal BadRecord out of open_log (with the summary) or lost the whole chunk (by the recovery scan)."""
    src, _w = make_log(tmp_path, seconds=2.0)
    plain = tmp_path / "plain.mcap"
    rewrite_plain(src, plain)
    data = plain.read_bytes()
    topics = {cid: topic for cid, topic in _topics(plain).items()}
    chunks = chunk_layouts(data)
    victim = chunks[len(chunks) // 2]
    inner = inner_messages(data, victim, topics)
    assert len(inner) >= 3
    start, _end, _m = inner[len(inner) // 2]
    bad = bytearray(data)
    struct.pack_into("<Q", bad, start + 1, 2**62)
    if not with_summary:
        bad = bad[: next(r for r in top_level_records(data) if r.opcode == OP_DATA_END).offset]
    p = tmp_path / "damaged.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        others = [m for r, msgs in messages_by_top_record(plain) if r.offset != victim.offset for m in msgs]
        before = [m for s, e, m in inner if e <= start]
        assert as_multiset(got) == as_multiset(others + before)
        (issue,) = [i for i in log.issues if f"chunk at byte {victim.offset}" in i.message]
        assert str(p) in issue.message and f"kept the {len(before)} messages before it" in issue.message, issue


def _topics(path):
    from mcap.reader import make_reader

    with open(path, "rb") as f:
        return {cid: c.topic for cid, c in make_reader(f).get_summary().channels.items()}


@pytest.mark.parametrize("layout", ["no_index_no_crc", "python_writer_none"])
def test_a_cut_through_an_uncompressed_chunk_keeps_its_complete_messages(tmp_path, layout):
    """The messages of an uncompressed chunk that lie wholly before the cut were lost with the whole chunk."""
    if layout == "no_index_no_crc":
        src, _w = make_log(tmp_path, seconds=2.0)
        path = tmp_path / "plain.mcap"
        rewrite_plain(src, path)
    else:
        path, _w = make_log(tmp_path, seconds=2.0, chunk_size=8 * 1024, compression="none")
    data = path.read_bytes()
    victim = chunk_layouts(data)[2]
    inner = inner_messages(data, victim, _topics(path))
    start, end, _m = inner[len(inner) // 2]
    for cut in (end, end + 5, start + 3):
        p = tmp_path / "cut.mcap"
        p.write_bytes(data[:cut])
        log, got = exercise(p)
        assert log is not None, got
        with log:
            before = [m for r, msgs in messages_by_top_record(path) if r.end <= victim.offset for m in msgs]
            kept = [m for s, e, m in inner if e <= cut]
            assert as_multiset(got) == as_multiset(before + kept), cut
            (t,) = issues_of(log, "truncated")
            assert (
                f"stopped at byte {victim.offset} of {cut}, {len(kept)} of them from the uncompressed chunk"
                in t.message
            )


@pytest.mark.parametrize("compression", ["zstd_without_size", "zstd", "lz4", "lz4_without_size"])
def test_a_chunk_claiming_a_huge_size_allocates_no_more_than_it_holds(compression):
    """A damaged uncompressed-size field (up to the 1 GiB accepted) made zstd allocate all of it up front
    when the frame does not store its size (as the Go writer's frames do)."""
    import tracemalloc

    import lz4.frame
    import zstandard

    from mimic_core.io.mcap_records import BadRecord, decompress

    content = np.random.default_rng(0).integers(0, 4, 300_000, dtype=np.uint8).tobytes()
    raw = {
        "zstd_without_size": lambda: zstandard.ZstdCompressor(write_content_size=False).compress(content),
        "zstd": lambda: zstandard.ZstdCompressor().compress(content),
        "lz4": lambda: lz4.frame.compress(content),
        "lz4_without_size": lambda: lz4.frame.compress(content, store_size=False),
    }[compression]()
    codec = compression.split("_")[0]
    assert decompress(memoryview(raw), codec, len(content)) == content
    for claimed in (2**29, len(content) - 1):
        tracemalloc.start()
        try:
            with pytest.raises(BadRecord):
                decompress(memoryview(raw), codec, claimed)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        assert peak < 4 * len(content) + (2 << 20), (claimed, peak)


@pytest.mark.parametrize("layout", ["plain_no_summary", "with_message_index"])
def test_a_log_time_past_2262_is_dropped_and_reported(tmp_path, layout):
    """A message's log time is a u64; a flipped top byte made the recovery scan raise OverflowError, and
    the message index path wrapped it to a negative time."""
    src, _w = make_log(tmp_path, seconds=2.0)
    if layout == "plain_no_summary":
        path = tmp_path / "plain.mcap"
        rewrite_plain(src, path)
    else:
        path, _w = make_log(tmp_path, "none.mcap", seconds=2.0, chunk_size=8 * 1024, compression="none")
    data = path.read_bytes()
    victim = chunk_layouts(data)[1]
    (start, _end, damaged), *_ = inner_messages(data, victim, _topics(path))
    bad = bytearray(data)
    bad[start + 9 + 2 + 4 + 7] ^= 0x80  # the top byte of the log time: channel u16, sequence u32, log time u64
    struct.pack_into("<I", bad, victim.crc_offset, 0)  # only the time is wrong
    if layout == "plain_no_summary":
        bad = bad[: next(r for r in top_level_records(data) if r.opcode == OP_DATA_END).offset]
    else:  # the message index gives the time, as the writer recorded it: damage it there too
        following = [r for r in top_level_records(data) if r.offset >= victim.end]
        until = next(i for i, r in enumerate(following) if r.opcode != 0x07)
        for r in following[:until]:  # the message indexes of the victim chunk
            if struct.unpack_from("<H", data, r.offset + 9)[0] == struct.unpack_from("<H", data, start + 9)[0]:
                for k in range(struct.unpack_from("<I", data, r.offset + 9 + 2)[0] // 16):
                    at = r.offset + 9 + 6 + 16 * k
                    if struct.unpack_from("<Q", data, at + 8)[0] == start - victim.records_offset:
                        bad[at + 7] ^= 0x80
    p = tmp_path / "time.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path)) - as_multiset([damaged])
        assert log.start_ns >= 0
        (issue,) = issues_of(log, "bad_time")
        assert str(p) in issue.message and "1 message" in issue.message and damaged[0] in issue.message


def test_a_damaged_ros2_schema_prints_nothing_but_is_reported(tmp_path, capfd):
    """The ROS 2 message-definition parser prints its own 'Error processing ...' lines on stderr before it
    raises: stray lines beside the CLI's one-line warnings."""
    path, _w = make_log(tmp_path, seconds=1.0, layout="ros2", compression="none")
    data = path.read_bytes()
    bad = bytearray(data[: next(r for r in top_level_records(data) if r.opcode == OP_DATA_END).offset])
    at = bytes(bad).index(b"string child_frame_id") + len("string chi")  # in a chunk: the scan reads it there
    bad[at] = ord("@")  # a field name the parser refuses
    for c in chunk_layouts(data):
        if c.records_offset <= at < c.records_offset + c.records_size:
            struct.pack_into("<I", bad, c.crc_offset, 0)  # only the schema is wrong
    p = tmp_path / "ros2_schema.mcap"
    p.write_bytes(bytes(bad))
    capfd.readouterr()
    with open_log(p) as log:
        out, err = capfd.readouterr()
        assert out == "" and err == "", (out, err)
        (issue,) = issues_of(log, "undecodable_topic")
        assert "topic /odom " in issue.message and "chi@d_frame_id" in issue.message


def test_a_message_index_pointing_at_another_topics_record_finds_the_right_one(intact, tmp_path):
    """Message index records have no CRC: an offset that lands on another channel's record served that
    record as a message of the asked channel (the trajectory then failed with a KeyError). The chunk is
    walked for the message of that channel and time instead."""
    path, _w, data, by_record = intact
    recs = [r for r, _ in by_record]
    chunk_i = next(
        i
        for i, r in enumerate(recs)
        if r.opcode == OP_CHUNK and recs[i + 1].opcode == 0x07 and recs[i + 2].opcode == 0x07
    )
    a, b = recs[chunk_i + 1], recs[chunk_i + 2]  # the message indexes of two channels of one chunk
    topics = _topics(path)
    channel_a = topics[struct.unpack_from("<H", data, a.offset + 9)[0]]
    bad = bytearray(data)
    bad[a.offset + 9 + 6 + 8 : a.offset + 9 + 6 + 16] = data[b.offset + 9 + 6 + 8 : b.offset + 9 + 6 + 16]
    p = tmp_path / "crossed_index.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path))
        (issue,) = issues_of(log, "bad_index")
        assert str(p) in issue.message and channel_a in issue.message and "walking the chunk" in issue.message


@pytest.mark.parametrize("damage", ["opcode", "channel_id", "time_high_byte", "entries_length", "fewer_entries"])
def test_a_damaged_message_index_is_reported_and_the_chunk_walked(intact, tmp_path, damage):
    """A message index has no CRC. An opcode or channel id flipped there lost the channel's messages in that
    chunk silently, and so did an entries length that still fits the record; a flipped time made them
    'past 2262' and dropped them; a bad length was walked silently."""
    path, _w, data, by_record = intact
    recs = [r for r, _ in by_record]
    index = next(r for i, r in enumerate(recs) if r.opcode == 0x07 and recs[i - 1].opcode == OP_CHUNK and i > 10)
    at = {
        "opcode": index.offset,
        "channel_id": index.offset + 9,
        "time_high_byte": index.offset + 9 + 6 + 7,
        "entries_length": index.offset + 9 + 2,
        "fewer_entries": index.offset + 9 + 2,
    }[damage]
    bad = bytearray(data)
    if damage == "fewer_entries":  # still a whole number of entries, inside the record: the last ones dropped
        assert struct.unpack_from("<I", data, at)[0] >= 32
        struct.pack_into("<I", bad, at, struct.unpack_from("<I", data, at)[0] - 16)
    else:
        bad[at] ^= 0x80 if damage != "entries_length" else 0x01
    p = tmp_path / "index.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path))
        (issue,) = issues_of(log, "bad_index")
        assert str(p) in issue.message and "indexed the chunk by walking its records" in issue.message


def test_a_damaged_index_offset_among_messages_of_one_time_finds_the_lost_one(tmp_path):
    """Several messages of a channel at one log time (all at 0 in one of the external bags): the repair
    must serve the message the damaged entry lost, not one another entry already gives."""
    from mcap.writer import CompressionType, Writer

    path = tmp_path / "same_time.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.NONE)
        w.start()
        sid = w.register_schema("s", "jsonschema", b"{}")
        cid = w.register_channel("/t", "json", sid)
        for k in range(40):
            w.add_message(cid, 0, f'{{"k": {k}}}'.encode(), 0)
        w.finish()
    data = path.read_bytes()
    index = next(r for r in top_level_records(data) if r.opcode == 0x07)
    bad = bytearray(data)
    bad[index.offset + 9 + 6 + 16 * 20 + 8] ^= 0x04  # the low byte of the 21st entry's offset
    p = tmp_path / "damaged.mcap"
    p.write_bytes(bytes(bad))
    log, got = exercise(p)
    assert log is not None, got
    with log:
        assert as_multiset(got) == as_multiset(official_messages(path))
        assert issues_of(log, "bad_index") or issues_of(log, "bad_record")
