"""Opening an intact MCAP file through its footer, summary section and message indexes.

The fast path: schemas, channels, chunk indexes, metadata and attachments come
from the summary, and every message's (chunk, offset) from the message index
records after each chunk, without decompressing anything. A chunk whose
message index is missing or damaged is indexed by walking its records.
:func:`read_summary` returns False when the summary is missing or unusable;
the caller then recovers by the linear scan (:mod:`~mimic_core.io.mcap_recovery`).
"""

from __future__ import annotations

import zlib
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import Issue
from mimic_core.io.mcap_index import IndexParts, add_parts, count, scan_chunk_records
from mimic_core.io.mcap_records import (
    MAGIC,
    MAX_CHUNK_BYTES,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_SCHEMA,
    OP_STATISTICS,
    U16,
    U32,
    BadRecord,
    ChunkInfo,
    Cursor,
    read_attachment,
    read_channel,
    read_chunk_head,
    read_chunk_index,
    read_footer,
    read_header,
    read_index_offset,
    read_metadata,
    read_schema,
    read_statistics_chunk_count,
)

if TYPE_CHECKING:
    from mimic_core.io.mcap_file import McapFile


def read_summary(f: McapFile) -> bool:
    """Fill ``f`` from the footer's summary section; False when it is missing or unusable."""
    foot_pos = f.size - len(MAGIC) - 29
    if foot_pos < len(MAGIC) or f.buf[f.size - len(MAGIC):] != MAGIC:
        return False
    rec = f.record_at(foot_pos)
    if rec is None or rec[0] != OP_FOOTER or rec[2] - rec[1] != 20:
        return False
    f.has_footer = True
    summary_start, _summary_offset_start, summary_crc = read_footer(f.buf, rec[1])
    if summary_start == 0:  # written without a summary (valid): the scan reads everything
        return False
    if not len(MAGIC) < summary_start < foot_pos:
        where = "past the end of the file" if summary_start >= f.size else "where no summary can be"
        f.report_issue(Issue("bad_summary", f"{f.path}: the footer puts the summary at byte {summary_start}, {where} "
                                            f"({f.size} bytes); rebuilt the index by scanning the file"))
        return False
    if summary_crc:
        crc = zlib.crc32(f.buf[summary_start : foot_pos + 9 + 16])
        if crc != summary_crc:
            f.report_issue(Issue("bad_summary", f"{f.path}: summary section fails its CRC; "
                                                "rebuilt the index by scanning the file"))
            return False
    _read_header(f)
    stats_chunks = None
    chunk_indexes: list[ChunkInfo] = []
    pos = summary_start
    try:
        while pos < foot_pos:
            rec = f.record_at(pos, foot_pos)
            if rec is None:
                return _unusable(f, "summary section does not parse")
            op, s, e = rec
            c = Cursor(f.buf, s, e)
            if op == OP_SCHEMA:
                sch = read_schema(c)
                if sch.id != 0:
                    f.schemas[sch.id] = sch
            elif op == OP_CHANNEL:
                ch = read_channel(c)
                f.channels[ch.id] = ch
            elif op == OP_CHUNK_INDEX:
                chunk_indexes.append(read_chunk_index(c))
            elif op == OP_STATISTICS:
                stats_chunks = read_statistics_chunk_count(c)
            elif op == OP_METADATA_INDEX:
                _read_metadata_at(f, read_index_offset(c)[0])
            elif op == OP_ATTACHMENT_INDEX:
                _read_attachment_at(f, read_index_offset(c)[0])
            pos = e
    except BadRecord:
        return _unusable(f, "summary section does not parse")
    if stats_chunks is not None and stats_chunks != len(chunk_indexes):
        return _unusable(f)  # chunks without an index (or none at all): scan to find them
    if stats_chunks is None and not chunk_indexes:
        return _unusable(f)
    f.chunks = sorted(chunk_indexes, key=lambda ch: ch.offset)
    mismatched = [ch for ch in f.chunks if _check_chunk_record(f, ch)]
    if mismatched and _data_section_walks(f, summary_start):
        # The chunk records are all there and intact in their framing: the index is what is wrong.
        ch = mismatched[0]
        return _unusable(f, f"summary's index of the chunk at byte {ch.offset} does not match the file ({ch.bad})")
    for ch in mismatched:  # a damaged chunk record: its messages are left out, the summary finds the rest
        f.report_bad_chunk(ch)
    f.check_compressions()
    _index_from_message_indexes(f)
    return True


def _unusable(f: McapFile, why: str | None = None) -> bool:
    """Forget what the summary gave (the scan rebuilds it); report ``why`` unless the summary is merely incomplete."""
    if why:
        f.report_issue(Issue("bad_summary", f"{f.path}: {why}; rebuilt the index by scanning the file"))
    f.schemas.clear(), f.channels.clear(), f.metadata.clear(), f.attachments.clear()
    f.chunks = []
    return False


def _data_section_walks(f: McapFile, summary_start: int) -> bool:
    """True when the records from the magic to the summary follow one another up to a DataEnd record.

    Only the 9-byte record headers are read (nothing is decompressed): a damaged length field
    stops the walk, a record of unknown opcode does not.
    """
    pos = len(MAGIC)
    while pos < summary_start:
        rec = f.record_at(pos, summary_start)
        if rec is None:
            return False
        if rec[0] == OP_DATA_END:
            return True
        pos = rec[2]
    return False


def _read_header(f: McapFile) -> None:
    rec = f.record_at(len(MAGIC))
    if rec is not None and rec[0] == OP_HEADER:
        try:
            f.header_profile, f.header_library = read_header(Cursor(f.buf, rec[1], rec[2]))
        except BadRecord:
            pass


def _check_chunk_record(f: McapFile, ch: ChunkInfo) -> bool:
    """Check a chunk index against the chunk record it points at; True (with ``ch.bad`` set) if they disagree."""
    rec = f.record_at(ch.offset)
    if rec is None or rec[0] != OP_CHUNK:
        ch.bad = "its record is missing or cut off"
    else:
        try:
            c = Cursor(f.buf, rec[1], rec[2])
            _s, _e, usize, crc, comp, size = read_chunk_head(c)
            ch.uncompressed_crc = crc
            ch.records_offset, ch.records_size, ch.compression = c.pos, size, comp
            if c.pos + size > rec[2]:
                raise BadRecord("records run past the chunk")
            if usize > MAX_CHUNK_BYTES or usize != ch.uncompressed_size:
                raise BadRecord(f"implausible uncompressed size {usize}")
        except BadRecord as e:
            ch.bad = str(e)
    return ch.bad is not None


def _read_metadata_at(f: McapFile, off: int) -> None:
    rec = f.record_at(off)
    if rec is None or rec[0] != OP_METADATA:
        f.report_issue(Issue("bad_metadata", f"{f.path}: metadata record at byte {off} is missing"))
        return
    name, values = read_metadata(Cursor(f.buf, rec[1], rec[2]))
    f.metadata[name] = values


def _read_attachment_at(f: McapFile, off: int) -> None:
    rec = f.record_at(off)
    if rec is None or rec[0] != OP_ATTACHMENT:
        f.report_issue(Issue("bad_attachment", f"{f.path}: attachment at byte {off} is missing"))
        return
    f.attachments.append(read_attachment(Cursor(f.buf, rec[1], rec[2])))


def _index_from_message_indexes(f: McapFile) -> None:
    """Every message's (chunk, offset) from the message index records that follow each chunk."""
    parts: IndexParts = {}
    for i, ch in enumerate(f.chunks):
        if ch.bad:
            continue
        if ch.message_index_length == 0:
            _index_chunk_by_scan(f, i, parts)
            continue
        pos, end = ch.offset + ch.length, ch.offset + ch.length + ch.message_index_length
        end = min(end, f.size)
        ok = True
        while pos < end:
            rec = f.record_at(pos, end)
            if rec is None:
                ok = False
                break
            op, s, e = rec
            if op == OP_MESSAGE_INDEX:
                if e - s < 6:
                    ok = False
                    break
                cid = U16.unpack_from(f.buf, s)[0]
                n = U32.unpack_from(f.buf, s + 2)[0]
                if n % 16 or s + 6 + n > e:
                    ok = False
                    break
                pairs = np.frombuffer(f.buf, dtype="<u8", count=n // 8, offset=s + 6).reshape(-1, 2)
                if len(pairs) and pairs[:, 1].max() >= ch.uncompressed_size:  # damaged: index by scanning
                    ok = False
                    break
                parts.setdefault(cid, []).append((pairs[:, 0], i, pairs[:, 1].astype(np.int64)))
            pos = e
        if not ok:
            _index_chunk_by_scan(f, i, parts, replace=True)
    f.set_index(parts)


def _index_chunk_by_scan(f: McapFile, i: int, parts: IndexParts, replace: bool = False) -> None:
    """Index chunk ``i`` by walking its records (``replace``: drop what its message indexes gave first)."""
    if replace:
        for channel_parts in parts.values():
            channel_parts[:] = [p for p in channel_parts if p[1] != i]
    data = f.chunk_data(i, verify=True)
    if data is None:
        return
    found, problem = scan_chunk_records(data, f.schemas, f.channels)
    add_parts(parts, found, i)
    if problem:
        f.report_damaged_chunk_records(f.chunks[i], problem, count(found))
