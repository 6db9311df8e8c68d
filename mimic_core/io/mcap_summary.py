"""Opening an intact MCAP file through its footer, summary section and message indexes.

The fast path: schemas, channels, chunk indexes, metadata and attachments come
from the summary, and every message's (chunk, offset) from the message index
records after each chunk, without decompressing anything. A chunk whose
message index is missing or damaged is indexed by walking its records.
:func:`read_summary` returns False when the summary is missing or unusable;
the caller then recovers by the linear scan (:mod:`~mimic_core.io.mcap_recovery`).
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import Issue
from mimic_core.io.mcap_index import IndexParts
from mimic_core.io.mcap_records import (
    MAGIC,
    MAX_CHUNK_BYTES,
    OP_ATTACHMENT,
    OP_ATTACHMENT_INDEX,
    OP_CHUNK,
    OP_CHUNK_INDEX,
    OP_DATA_END,
    OP_FOOTER,
    OP_HEADER,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_METADATA_INDEX,
    OP_STATISTICS,
    U16,
    U32,
    BadRecord,
    ChunkInfo,
    Cursor,
    crc32,
    read_attachment,
    read_chunk_head,
    read_chunk_index,
    read_footer,
    read_header,
    read_index_offset,
    read_metadata,
    read_statistics_chunk_count,
)

if TYPE_CHECKING:
    from mimic_core.io.mcap_file import McapFile


def read_summary(f: McapFile) -> bool:
    """Fill ``f`` from the footer's summary section; False when it is missing or unusable."""
    foot_pos = f.size - len(MAGIC) - 29
    if foot_pos < len(MAGIC) or f.buf[f.size - len(MAGIC) :] != MAGIC:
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
        f.report_issue(
            Issue(
                "bad_summary",
                f"{f.path}: the footer puts the summary at byte {summary_start}, {where} "
                f"({f.size} bytes); rebuilt the index by scanning the file",
            )
        )
        return False
    if summary_crc:
        crc = crc32(f.buf[summary_start : foot_pos + 9 + 16])
        if crc != summary_crc:
            f.report_issue(
                Issue("bad_summary", f"{f.path}: summary section fails its CRC; rebuilt the index by scanning the file")
            )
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
            if f.add_definition(op, c):
                pass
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
    mismatched = []
    read = _ReadBehind(f)
    for ch in f.chunks:
        if _check_chunk_record(f, ch):
            mismatched.append(ch)
        read.upto(ch.offset + 64)  # its head is read
    read.upto(f.size)
    if mismatched and _data_section_walks(f, summary_start):
        # The chunk records are all there and intact in their framing: the index is what is wrong.
        ch = mismatched[0]
        return _unusable(f, f"summary's index of the chunk at byte {ch.offset} does not match the file ({ch.bad})")
    for ch in mismatched:  # a damaged chunk record: its messages are left out, the summary finds the rest
        f.report_bad_chunk(ch)
    f.check_compressions()
    if f.index_messages:
        _index_from_message_indexes(f)
    return True


def _unusable(f: McapFile, why: str | None = None) -> bool:
    """Forget what the summary gave (the scan rebuilds it); report ``why`` unless the summary is merely incomplete."""
    if why:
        f.report_issue(Issue("bad_summary", f"{f.path}: {why}; rebuilt the index by scanning the file"))
    f.schemas.clear()
    f.channels.clear()
    f.metadata.clear()
    f.attachments.clear()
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
        with contextlib.suppress(BadRecord):  # a damaged header: the profile stays unknown
            f.header_profile, f.header_library = read_header(Cursor(f.buf, rec[1], rec[2]))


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
    """Every message's (chunk, offset) from the message index records that follow each chunk.

    A chunk without message indexes is walked record by record; one whose indexes are damaged (no
    CRC covers them) is walked too, and that is reported.
    """
    parts: IndexParts = {}
    read = _ReadBehind(f)
    for i, ch in enumerate(f.chunks):
        if ch.bad:
            continue
        if ch.message_index_length == 0:
            f.index_chunk_by_scan(i, parts)
            continue
        found, problem = _read_message_indexes(f, ch)
        read.upto(ch.offset + ch.length + ch.message_index_length)
        if problem is None:
            for cid, times, offsets in found:
                parts.setdefault(cid, []).append((times, i, offsets))
            continue
        f.report_issue(
            Issue(
                "bad_index",
                f"{f.path}: the message index of the chunk at byte {ch.offset} is damaged "
                f"({problem}); indexed the chunk by walking its records",
            )
        )
        f.index_chunk_by_scan(i, parts)
    read.upto(f.size)
    f.set_index(parts)


class _ReadBehind:
    """Lets go of the mapped pages behind a walk through the file (:meth:`McapFile.release_pages`) every
    :data:`RELEASE_EVERY` bytes: the chunk heads and message indexes of an hour-long log are spread over
    all of it, and each page read would stay resident; one call per page range, not per record."""

    def __init__(self, f: McapFile) -> None:
        self.f, self.start = f, 0

    def upto(self, pos: int) -> None:
        if pos - self.start >= RELEASE_EVERY or pos >= self.f.size:
            self.f.release_pages(self.start, pos - self.start)
            self.start = pos


#: bytes of the file walked between two releases of its pages (see :class:`_ReadBehind`)
RELEASE_EVERY = 16 << 20


def _read_message_indexes(f: McapFile, ch: ChunkInfo) -> tuple[list[tuple[int, np.ndarray, np.ndarray]], str | None]:
    """[(channel id, log times (M,) uint64, offsets (M,) int64)] of the message indexes after ``ch``, and
    what is wrong with them (None: nothing seen). Checked against the file: only message index records,
    sizes, known channels, one index for each channel the chunk index lists, offsets inside the chunk,
    times inside the chunk's time range."""
    out: list[tuple[int, np.ndarray, np.ndarray]] = []
    seen: set[int] = set()
    pos, end = ch.offset + ch.length, min(ch.offset + ch.length + ch.message_index_length, f.size)
    start_ns, end_ns = np.uint64(ch.start_ns), np.uint64(ch.end_ns)
    while pos < end:
        rec = f.record_at(pos, end)
        if rec is None:
            return out, f"the record at byte {pos} is cut off"
        op, s, e = rec
        if op == OP_MESSAGE_INDEX:
            if e - s < 6:
                return out, f"the record at byte {pos} is too short"
            cid = U16.unpack_from(f.buf, s)[0]
            n = U32.unpack_from(f.buf, s + 2)[0]
            if n % 16 or s + 6 + n != e:  # the entries fill the record exactly
                return out, f"the entries of the record at byte {pos} do not fill it"
            if (f.channels and cid not in f.channels) or cid in seen:
                return out, f"the record at byte {pos} names channel {cid}, unknown or already indexed"
            seen.add(cid)
            pairs = np.frombuffer(f.buf, dtype="<u8", count=n // 8, offset=s + 6).reshape(-1, 2)
            times, offsets = pairs[:, 0], pairs[:, 1]
            if len(pairs) and offsets.max() >= ch.uncompressed_size:
                return out, f"the record at byte {pos} points past the chunk's records"
            if len(pairs) and start_ns <= end_ns and (times.min() < start_ns or times.max() > end_ns):
                return out, f"the record at byte {pos} gives a log time outside the chunk's"
            out.append((cid, times.copy(), offsets.astype(np.int64)))  # copies: the mapped pages are let go
        else:  # only message indexes follow a chunk, up to the length its index gives
            return out, f"the record at byte {pos} is not a message index (opcode 0x{op:02x})"
        pos = e
    if ch.message_index_channels and seen != set(ch.message_index_channels):
        return out, f"it indexes channels {sorted(seen)}, the chunk index lists {sorted(ch.message_index_channels)}"
    return out, None
