"""Recovering an MCAP file without a usable summary: a linear scan of its records.

Used when the footer or summary is missing, damaged or incomplete (a crash
while recording). The scan walks the data section record by record from the
magic, keeps every complete record, indexes chunks by walking their records,
skips (and reports) records and chunks that do not parse, and reports where it
stopped and how much it recovered.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from mimic_core.errors import CorruptLogError, Issue
from mimic_core.io.mcap_index import IndexParts, MessageLocations, add_parts, count, scan_chunk_records, time_span
from mimic_core.io.mcap_records import (
    KNOWN_COMPRESSIONS,
    MAGIC,
    MAX_CHUNK_BYTES,
    MESSAGE_HEAD,
    OP_ATTACHMENT,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE,
    OP_METADATA,
    BadRecord,
    ChunkInfo,
    Cursor,
    fmt_span,
    read_attachment,
    read_chunk_head,
    read_header,
    read_metadata,
)

if TYPE_CHECKING:
    from mimic_core.io.mcap_file import McapFile


def scan_file(f: McapFile) -> None:
    """Rebuild everything of ``f`` by walking the data section record by record."""
    f.recovered_by_scan = True
    f.chunks = []
    loose: dict[int, MessageLocations] = {}  # messages outside any chunk
    parts: IndexParts = {}
    pos = len(MAGIC)
    clean_end = False
    from_cut_chunk = 0
    while True:
        rec = f.record_at(pos)
        if rec is None:
            from_cut_chunk = _scan_cut_chunk(f, pos, parts)
            break
        op, s, e = rec
        c = Cursor(f.buf, s, e)
        try:
            if op == OP_HEADER:
                f.header_profile, f.header_library = read_header(c)
            elif f.add_definition(op, c):
                pass
            elif op == OP_MESSAGE:
                cid, _seq, t, _pt = c.unpack(MESSAGE_HEAD)
                loose.setdefault(cid, MessageLocations()).add(t, pos)
            elif op == OP_CHUNK:
                _scan_chunk(f, pos, c, e, parts)
            elif op == OP_METADATA:
                name, values = read_metadata(c)
                f.metadata[name] = values
            elif op == OP_ATTACHMENT:
                f.attachments.append(read_attachment(c))
            elif op in (OP_DATA_END, OP_FOOTER):
                clean_end = True
                break
        except BadRecord as err:
            f.report_issue(
                Issue(
                    "bad_record", f"{f.path}: record (opcode 0x{op:02x}) at byte {pos} does not parse ({err}); skipped"
                )
            )
        pos = e
    f.check_compressions()
    add_parts(parts, loose, -1)
    f.set_index(parts)
    n_msgs = sum(len(ix.log_time) for ix in f.channel_indexes.values())
    span = time_span(f.channel_indexes)
    rng = fmt_span(*span) if span else "no messages"
    if not clean_end:
        cut = (
            f", {from_cut_chunk} of them from the uncompressed chunk cut off there (not CRC-checked)"
            if from_cut_chunk
            else ""
        )
        f.report_issue(
            Issue(
                "truncated",
                f"{f.path}: file is truncated (no summary or footer); recovered {n_msgs} messages "
                f"({rng}) by a linear scan that stopped at byte {pos} of {f.size}{cut}",
            )
        )
    elif not f.has_footer:  # cut after the data section: nothing lost, but still damaged
        f.report_issue(
            Issue(
                "truncated",
                f"{f.path}: file is truncated after its data section (no footer at byte {f.size}); "
                f"recovered all {n_msgs} messages ({rng}) by a linear scan",
            )
        )
    if not f.channels and not f.chunks and not loose and pos <= len(MAGIC) + 9 and f.size > 64:
        raise CorruptLogError(f.path, f"no readable MCAP record after the magic (byte {len(MAGIC)})")


def _scan_cut_chunk(f: McapFile, pos: int, parts: IndexParts) -> int:
    """Index the complete messages of an uncompressed chunk that the file's end (or a length past it) cuts.

    Its records are plain bytes, so every message record before the cut is whole; its CRC covers
    the whole chunk and cannot be checked. Returns how many messages were kept (0: not such a chunk).
    """
    if pos + 9 > f.size or f.buf[pos] != OP_CHUNK:
        return 0
    c = Cursor(f.buf, pos + 9, f.size)
    try:
        start, stop, _usize, _crc, comp, size = read_chunk_head(c)
    except BadRecord:
        return 0
    if comp != "":  # a compressed chunk cut short does not decompress
        return 0
    avail = min(size, f.size - c.pos)
    ch = ChunkInfo(
        offset=pos,
        length=f.size - pos,
        start_ns=start,
        end_ns=stop,
        compression="",
        uncompressed_size=avail,
        uncompressed_crc=0,
        records_offset=c.pos,
        records_size=avail,
    )
    f.chunks.append(ch)
    data = f.chunk_data(len(f.chunks) - 1)
    if data is None:  # not expected: an uncompressed chunk without a CRC is only ever its own bytes
        return 0
    found, _cut = scan_chunk_records(data, f.schemas, f.channels)  # stops at the record the cut runs through
    add_parts(parts, found, len(f.chunks) - 1)
    return count(found)


def _scan_chunk(f: McapFile, pos: int, c: Cursor, end: int, parts: IndexParts) -> None:
    """Register the chunk record at ``pos`` (content cursor ``c``) and index its messages."""
    start, stop, usize, crc, comp, size = read_chunk_head(c)
    ch = ChunkInfo(
        offset=pos,
        length=end - pos,
        start_ns=start,
        end_ns=stop,
        compression=comp,
        uncompressed_size=usize,
        uncompressed_crc=crc,
        records_offset=c.pos,
        records_size=size,
    )
    if c.pos + size > end:
        ch.bad = "records run past the chunk"
    elif usize > MAX_CHUNK_BYTES:
        ch.bad = f"implausible uncompressed size {usize}"
    i = len(f.chunks)
    f.chunks.append(ch)
    if ch.bad:
        f.report_bad_chunk(ch)
        return
    if comp not in KNOWN_COMPRESSIONS:  # judged with the other chunks, once all are found
        return
    f.index_chunk_by_scan(i, parts)
