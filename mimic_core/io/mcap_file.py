"""A fast, damage-tolerant MCAP reader with chunk-level random access.

Why not only the official reader: it seeks to whole chunks and re-parses them
for every query, and it stops at the first damaged record. Here the file is
memory-mapped, the summary's chunk and message indexes give every message's
(chunk, offset) up front, a message is sliced straight out of its decompressed
chunk, and a small LRU cache keeps recently decompressed chunks.

Damage is recovered, never raised past what is lost:

* no summary or footer (a crash while recording): a linear scan keeps every
  complete record before the damage and reports where it stopped;
* a chunk that fails its CRC or does not decompress: skipped and reported with
  its byte offset and time range, the rest of the file still reads;
* lengths are checked against the file size before anything is read or
  allocated, so an absurd declared length cannot exhaust memory.

Fatal problems (not MCAP, empty, unknown compression) raise one-line
:class:`~mimic_core.errors.LogError` subclasses naming the file.
"""

from __future__ import annotations

import mmap
import os
import struct
import zlib
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mimic_core.errors import (
    CorruptLogError,
    Issue,
    LogError,
    NotMcapError,
    UnsupportedCompressionError,
)

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

KNOWN_COMPRESSIONS = ("", "zstd", "lz4")
#: Largest decompressed chunk accepted; a larger declared size is treated as damage.
MAX_CHUNK_BYTES = 1 << 30

_U8 = struct.Struct("<B")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed_size, uncompressed_crc


class _Bad(Exception):
    """A record's content does not parse (internal: becomes an Issue)."""


class _Cursor:
    """Bounds-checked little-endian reads over a buffer slice [pos, end)."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf, pos: int, end: int):
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, n: int):
        if n < 0 or self.pos + n > self.end:
            raise _Bad(f"field of {n} bytes runs past its record")
        p = self.pos
        self.pos = p + n
        return self.buf[p : p + n]

    def unpack(self, st: struct.Struct):
        if self.pos + st.size > self.end:
            raise _Bad("record too short")
        v = st.unpack_from(self.buf, self.pos)
        self.pos += st.size
        return v

    def u16(self) -> int:
        return self.unpack(_U16)[0]

    def u32(self) -> int:
        return self.unpack(_U32)[0]

    def u64(self) -> int:
        return self.unpack(_U64)[0]

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode("utf-8")
        except UnicodeDecodeError as e:
            raise _Bad(f"bad UTF-8 string: {e}") from None

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        if end > self.end:
            raise _Bad("map runs past its record")
        out = {}
        while self.pos < end:
            k = self.string()
            out[k] = self.string()
        return out


@dataclass(frozen=True)
class SchemaRecord:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class ChannelRecord:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class ChunkInfo:
    """Where one chunk lies and what it holds."""

    offset: int  # file offset of the chunk record's opcode
    length: int  # the whole record, opcode and length field included
    start_ns: int
    end_ns: int
    compression: str
    uncompressed_size: int
    uncompressed_crc: int
    records_offset: int  # file offset of the compressed records
    records_size: int
    message_index_offset: int = 0
    message_index_length: int = 0
    verified: bool = False
    bad: str | None = None  # why the chunk is unreadable, once known


@dataclass(frozen=True)
class RawMessage:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass
class ChannelIndex:
    """Every message of one channel, sorted by log time.

    ``chunk[i] == -1`` marks a message outside any chunk; then ``offset[i]``
    is its record's file offset, else the offset inside the decompressed chunk.
    """

    log_time: np.ndarray  # (M,) int64 ns
    chunk: np.ndarray  # (M,) int32
    offset: np.ndarray  # (M,) int64


@dataclass
class _Builder:
    times: list = field(default_factory=list)
    chunks: list = field(default_factory=list)
    offsets: list = field(default_factory=list)

    def add(self, t, c, o):
        self.times.append(t)
        self.chunks.append(c)
        self.offsets.append(o)


class McapFile:
    """An open MCAP file: schemas, channels, metadata, and indexed messages.

    ``issues`` lists what was recovered from (truncation, bad chunks).
    """

    def __init__(self, path: str | os.PathLike, *, chunk_cache: int = 8, on_issue=None):
        self.path = Path(path)
        self.issues: list[Issue] = []
        self._on_issue = on_issue
        self.schemas: dict[int, SchemaRecord] = {}
        self.channels: dict[int, ChannelRecord] = {}
        self.metadata: dict[str, dict] = {}
        self.attachments: list[tuple[str, str, int, int]] = []  # name, media type, data offset, size
        self.chunks: list[ChunkInfo] = []
        self.header_profile = ""
        self.header_library = ""
        self.recovered_by_scan = False
        self._has_footer = False  # the file ends with a footer record and the magic
        self._index: dict[int, ChannelIndex] = {}
        self._cache: OrderedDict[int, bytes] = OrderedDict()
        self._bad_messages: set[tuple[int, int]] = set()  # (chunk, offset) already reported
        self._cache_size = max(1, int(chunk_cache))
        self._open()

    def _issue(self, issue: Issue) -> None:
        self.issues.append(issue)
        if self._on_issue is not None:
            self._on_issue(issue)

    # -- opening ------------------------------------------------------------
    def _open(self) -> None:
        try:
            self._fh = open(self.path, "rb")
        except FileNotFoundError:
            raise LogError(self.path, "no such file") from None
        except IsADirectoryError:
            raise LogError(self.path, "is a directory, not an MCAP file") from None
        except OSError as e:
            raise LogError(self.path, f"cannot open ({e.strerror})") from None
        self.size = os.fstat(self._fh.fileno()).st_size
        if self.size == 0:
            self._fh.close()
            raise NotMcapError(self.path, "empty file (0 bytes), not an MCAP log")
        self.buf = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ)
        if self.size < len(MAGIC) or self.buf[: len(MAGIC)] != MAGIC:
            head = bytes(self.buf[:8])
            self.close()
            raise NotMcapError(self.path, f"not an MCAP file (starts with {head!r}, expected the MCAP magic)")
        try:
            if not self._read_summary():
                self._scan()
        except LogError:
            self.close()
            raise
        for ch in self.chunks:
            if ch.compression not in KNOWN_COMPRESSIONS and ch.bad is None:
                self.close()
                raise UnsupportedCompressionError(
                    self.path, f"chunk at byte {ch.offset} uses unknown compression {ch.compression!r}"
                    f" (known: zstd, lz4, none)")

    def close(self) -> None:
        buf = getattr(self, "buf", None)
        if buf is not None:
            try:
                buf.close()
            except BufferError:  # a message view is still alive; the GC closes it
                pass
        if getattr(self, "_fh", None) is not None:
            self._fh.close()
        self._cache.clear()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _record_at(self, pos: int, limit: int | None = None) -> tuple[int, int, int] | None:
        """(opcode, content start, content end) of the record at ``pos``, or None if it is cut off."""
        limit = self.size if limit is None else limit
        if pos + 9 > limit:
            return None
        op, length = _REC.unpack_from(self.buf, pos)
        start = pos + 9
        if length > limit - start:
            return None
        return op, start, start + length

    def _read_summary(self) -> bool:
        """Use the footer's summary section; False when it is missing or unusable."""
        foot_pos = self.size - len(MAGIC) - 29
        if foot_pos < len(MAGIC) or self.buf[self.size - len(MAGIC):] != MAGIC:
            return False
        rec = self._record_at(foot_pos)
        if rec is None or rec[0] != OP_FOOTER or rec[2] - rec[1] != 20:
            return False
        self._has_footer = True
        summary_start, _summary_offset_start, summary_crc = struct.unpack_from("<QQI", self.buf, rec[1])
        if summary_start == 0 or summary_start >= foot_pos:
            return False
        if summary_crc:
            crc = zlib.crc32(self.buf[summary_start : foot_pos + 9 + 16])
            if crc != summary_crc:
                self._issue(Issue("bad_summary", f"{self.path}: summary section fails its CRC; "
                                         "rebuilt the index by scanning the file"))
                return False
        self._read_header()
        stats_chunks = None
        chunk_indexes: list[ChunkInfo] = []
        pos = summary_start
        try:
            while pos < foot_pos:
                rec = self._record_at(pos, foot_pos)
                if rec is None:
                    return False
                op, s, e = rec
                c = _Cursor(self.buf, s, e)
                if op == OP_SCHEMA:
                    self._add_schema(c)
                elif op == OP_CHANNEL:
                    self._add_channel(c)
                elif op == OP_CHUNK_INDEX:
                    chunk_indexes.append(self._parse_chunk_index(c))
                elif op == OP_STATISTICS:
                    c.take(8 + 2 + 4 + 4 + 4)
                    stats_chunks = c.u32()
                elif op == OP_METADATA_INDEX:
                    off, length = c.u64(), c.u64()
                    self._read_metadata_at(off, length)
                elif op == OP_ATTACHMENT_INDEX:
                    off, length = c.u64(), c.u64()
                    self._read_attachment_at(off, length)
                pos = e
        except _Bad:
            self._issue(Issue("bad_summary", f"{self.path}: summary section does not parse; "
                                     "rebuilt the index by scanning the file"))
            self.schemas.clear(), self.channels.clear(), self.metadata.clear(), self.attachments.clear()
            return False
        if stats_chunks is not None and stats_chunks != len(chunk_indexes):
            return False  # chunks without an index (or none at all): scan to find them
        if stats_chunks is None and not chunk_indexes:
            return False
        self.chunks = sorted(chunk_indexes, key=lambda ch: ch.offset)
        for i, ch in enumerate(self.chunks):
            self._validate_chunk_bounds(i, ch)
        self._build_index_from_message_indexes()
        return True

    def _read_header(self) -> None:
        rec = self._record_at(len(MAGIC))
        if rec is not None and rec[0] == OP_HEADER:
            c = _Cursor(self.buf, rec[1], rec[2])
            try:
                self.header_profile, self.header_library = c.string(), c.string()
            except _Bad:
                pass

    def _parse_chunk_index(self, c: _Cursor) -> ChunkInfo:
        start, end, offset, length = c.unpack(struct.Struct("<QQQQ"))
        mi_end = c.pos + c.u32()
        mi_offsets = []
        while c.pos < mi_end:
            c.u16()
            mi_offsets.append(c.u64())
        mi_length = c.u64()
        compression = c.string()
        compressed_size, uncompressed_size = c.u64(), c.u64()
        # Chunk record: opcode, length, then 8+8+8+4 bytes, compression string, u64 size, records.
        records_offset = offset + 9 + 28 + 4 + len(compression.encode()) + 8
        return ChunkInfo(offset=offset, length=length, start_ns=start, end_ns=end, compression=compression,
                         uncompressed_size=uncompressed_size, uncompressed_crc=0,
                         records_offset=records_offset, records_size=compressed_size,
                         message_index_offset=min(mi_offsets) if mi_offsets else offset + length,
                         message_index_length=mi_length)

    def _validate_chunk_bounds(self, i: int, ch: ChunkInfo) -> None:
        rec = self._record_at(ch.offset)
        if rec is None or rec[0] != OP_CHUNK:
            ch.bad = "its record is missing or cut off"
        else:
            try:
                c = _Cursor(self.buf, rec[1], rec[2])
                _s, _e, usize, crc = c.unpack(_CHUNK_HEAD)
                comp = c.string()
                size = c.u64()
                ch.uncompressed_crc = crc
                ch.records_offset, ch.records_size, ch.compression = c.pos, size, comp
                if c.pos + size > rec[2]:
                    raise _Bad("records run past the chunk")
                if usize > MAX_CHUNK_BYTES or usize != ch.uncompressed_size:
                    raise _Bad(f"implausible uncompressed size {usize}")
            except _Bad as e:
                ch.bad = str(e)
        if ch.bad:  # its messages are left out of the index: say so
            self._report_bad_chunk(ch)

    def _add_schema(self, c: _Cursor) -> None:
        sid = c.u16()
        name, enc = c.string(), c.string()
        data = bytes(c.take(c.u32()))
        if sid != 0:
            self.schemas[sid] = SchemaRecord(sid, name, enc, data)

    def _add_channel(self, c: _Cursor) -> None:
        cid, sid = c.u16(), c.u16()
        topic, enc = c.string(), c.string()
        self.channels[cid] = ChannelRecord(cid, sid, topic, enc, c.string_map())

    def _read_metadata_at(self, off: int, length: int) -> None:
        rec = self._record_at(off)
        if rec is None or rec[0] != OP_METADATA:
            self._issue(Issue("bad_metadata", f"{self.path}: metadata record at byte {off} is missing"))
            return
        c = _Cursor(self.buf, rec[1], rec[2])
        name = c.string()
        self.metadata[name] = c.string_map()

    def _read_attachment_at(self, off: int, length: int) -> None:
        rec = self._record_at(off)
        if rec is None or rec[0] != OP_ATTACHMENT:
            self._issue(Issue("bad_attachment", f"{self.path}: attachment at byte {off} is missing"))
            return
        self._add_attachment(_Cursor(self.buf, rec[1], rec[2]))

    def _add_attachment(self, c: _Cursor) -> None:
        c.take(16)
        name, media = c.string(), c.string()
        size = c.u64()
        start = c.pos
        c.take(size)
        self.attachments.append((name, media, start, size))

    def attachment(self, name: str) -> bytes | None:
        """The bytes of the first attachment called ``name``, or None."""
        for n, _media, start, size in self.attachments:
            if n == name:
                return bytes(self.buf[start : start + size])
        return None

    # -- message indexes ------------------------------------------------------
    def _build_index_from_message_indexes(self) -> None:
        builders: dict[int, list] = {}
        for i, ch in enumerate(self.chunks):
            if ch.bad:
                continue
            if ch.message_index_length == 0:
                self._index_chunk_by_scan(i, builders)
                continue
            pos, end = ch.offset + ch.length, ch.offset + ch.length + ch.message_index_length
            end = min(end, self.size)
            ok = True
            while pos < end:
                rec = self._record_at(pos, end)
                if rec is None:
                    ok = False
                    break
                op, s, e = rec
                if op == OP_MESSAGE_INDEX:
                    if e - s < 6:
                        ok = False
                        break
                    cid = _U16.unpack_from(self.buf, s)[0]
                    n = _U32.unpack_from(self.buf, s + 2)[0]
                    if n % 16 or s + 6 + n > e:
                        ok = False
                        break
                    pairs = np.frombuffer(self.buf, dtype="<u8", count=n // 8, offset=s + 6).reshape(-1, 2)
                    if len(pairs) and pairs[:, 1].max() >= ch.uncompressed_size:  # damaged: index by scanning
                        ok = False
                        break
                    builders.setdefault(cid, []).append((pairs[:, 0].astype(np.int64), i, pairs[:, 1].astype(np.int64)))
                pos = e
            if not ok:
                self._index_chunk_by_scan(i, builders, replace=True)
        self._finish_index(builders)

    def _index_chunk_by_scan(self, i: int, builders: dict, replace: bool = False) -> None:
        if replace:
            for parts in builders.values():
                parts[:] = [p for p in parts if p[1] != i]
        data = self.chunk_data(i, verify=True)
        if data is None:
            return
        per: dict[int, _Builder] = {}
        self._scan_chunk_records(data, per, chunk_no=i)
        for cid, b in per.items():
            builders.setdefault(cid, []).append(
                (np.asarray(b.times, np.int64), i, np.asarray(b.offsets, np.int64)))

    def _finish_index(self, builders: dict) -> None:
        self._index.clear()
        for cid, parts in builders.items():
            if not parts:
                continue
            times = np.concatenate([p[0] for p in parts])
            chunks = np.concatenate([np.full(len(p[0]), p[1], np.int32) for p in parts])
            offs = np.concatenate([p[2] for p in parts])
            order = np.lexsort((offs, chunks, times))
            self._index[cid] = ChannelIndex(times[order], chunks[order], offs[order])
            stored = times[np.lexsort((offs, chunks))]  # in file order
            n_back = int(np.sum(np.diff(stored) < 0))
            if n_back:
                ch = self.channels.get(cid)
                topic = ch.topic if ch else f"channel {cid}"
                self._issue(Issue("out_of_order", f"{self.path}: {n_back} messages on {topic} are stored out of "
                                                  "log-time order; they are read sorted by log time"))

    def _scan_chunk_records(self, data, per: dict, chunk_no: int) -> None:
        """Register schemas/channels and collect message offsets inside one chunk's records."""
        pos, end = 0, len(data)
        while pos < end:
            if pos + 9 > end:
                raise _Bad(f"record header cut off at chunk offset {pos}")
            op, length = _REC.unpack_from(data, pos)
            s = pos + 9
            if length > end - s:
                raise _Bad(f"record of {length} bytes runs past the chunk at offset {pos}")
            e = s + length
            if op == OP_MESSAGE:
                if length < _MSG.size:
                    raise _Bad("message record too short")
                cid, _seq, t, _pt = _MSG.unpack_from(data, s)
                per.setdefault(cid, _Builder()).add(t, chunk_no, pos)
            elif op == OP_SCHEMA:
                self._add_schema(_Cursor(data, s, e))
            elif op == OP_CHANNEL:
                self._add_channel(_Cursor(data, s, e))
            pos = e

    # -- linear scan recovery ---------------------------------------------------
    def _scan(self) -> None:
        """Rebuild everything by walking the data section record by record."""
        self.recovered_by_scan = True
        self.chunks = []
        per: dict[int, _Builder] = {}
        builders: dict[int, list] = {}
        pos = len(MAGIC)
        clean_end = False
        while True:
            rec = self._record_at(pos)
            if rec is None:
                break
            op, s, e = rec
            c = _Cursor(self.buf, s, e)
            try:
                if op == OP_HEADER:
                    self.header_profile, self.header_library = c.string(), c.string()
                elif op == OP_SCHEMA:
                    self._add_schema(c)
                elif op == OP_CHANNEL:
                    self._add_channel(c)
                elif op == OP_MESSAGE:
                    cid, _seq, t, _pt = c.unpack(_MSG)
                    per.setdefault(cid, _Builder()).add(t, -1, pos)
                elif op == OP_CHUNK:
                    self._scan_chunk(pos, c, e, builders)
                elif op == OP_METADATA:
                    name = c.string()
                    self.metadata[name] = c.string_map()
                elif op == OP_ATTACHMENT:
                    self._add_attachment(c)
                elif op in (OP_DATA_END, OP_FOOTER):
                    clean_end = True
                    break
            except _Bad as err:
                self._issue(Issue("bad_record", f"{self.path}: record (opcode 0x{op:02x}) at byte "
                                         f"{pos} does not parse ({err}); skipped"))
            pos = e
        for cid, b in per.items():
            builders.setdefault(cid, []).append(
                (np.asarray(b.times, np.int64), -1, np.asarray(b.offsets, np.int64)))
        self._finish_index(builders)
        n_msgs = sum(len(ix.log_time) for ix in self._index.values())
        span = self._time_span()
        rng = fmt_span(*span) if span else "no messages"
        if not clean_end:
            self._issue(Issue(
                "truncated",
                f"{self.path}: file is truncated (no summary or footer); recovered {n_msgs} messages "
                f"({rng}) by a linear scan that stopped at byte {pos} of {self.size}"))
        elif not self._has_footer:  # cut after the data section: nothing lost, but still damaged
            self._issue(Issue(
                "truncated",
                f"{self.path}: file is truncated after its data section (no footer at byte {self.size}); "
                f"recovered all {n_msgs} messages ({rng}) by a linear scan"))
        if not self.channels and not self.chunks and not per and pos <= len(MAGIC) + 9 and self.size > 64:
            raise CorruptLogError(self.path, f"no readable MCAP record after the magic (byte {len(MAGIC)})")

    def _scan_chunk(self, pos: int, c: _Cursor, end: int, builders: dict) -> None:
        start, stop, usize, crc = c.unpack(_CHUNK_HEAD)
        comp = c.string()
        size = c.u64()
        ch = ChunkInfo(offset=pos, length=end - pos, start_ns=start, end_ns=stop, compression=comp,
                       uncompressed_size=usize, uncompressed_crc=crc, records_offset=c.pos, records_size=size)
        if c.pos + size > end:
            ch.bad = "records run past the chunk"
        elif usize > MAX_CHUNK_BYTES:
            ch.bad = f"implausible uncompressed size {usize}"
        elif comp not in KNOWN_COMPRESSIONS:
            raise UnsupportedCompressionError(
                self.path, f"chunk at byte {pos} uses unknown compression {comp!r} (known: zstd, lz4, none)")
        i = len(self.chunks)
        self.chunks.append(ch)
        if ch.bad:
            self._report_bad_chunk(ch)
            return
        data = self.chunk_data(i, verify=True)
        if data is None:
            return
        per: dict[int, _Builder] = {}
        try:
            self._scan_chunk_records(data, per, chunk_no=i)
        except _Bad as err:
            ch.bad = str(err)
            self._report_bad_chunk(ch)
            return
        for cid, b in per.items():
            builders.setdefault(cid, []).append((np.asarray(b.times, np.int64), i, np.asarray(b.offsets, np.int64)))

    def _time_span(self) -> tuple[int, int] | None:
        spans = [(int(ix.log_time.min()), int(ix.log_time.max())) for ix in self._index.values() if len(ix.log_time)]
        if not spans:
            return None
        return min(s[0] for s in spans), max(s[1] for s in spans)

    # -- chunk access -------------------------------------------------------------
    def _report_bad_chunk(self, ch: ChunkInfo) -> None:
        self._issue(Issue(
            "bad_chunk",
            f"{self.path}: skipped the chunk at byte {ch.offset} ({fmt_span(ch.start_ns, ch.end_ns)}): "
            f"{ch.bad}"))

    def chunk_data(self, i: int, verify: bool = False):
        """Decompressed records of chunk ``i`` (cached), or None if the chunk is bad.

        ``verify`` checks the chunk's CRC the first time it is decompressed.
        """
        data = self._cache.get(i)
        ch = self.chunks[i]
        if data is not None and (ch.verified or not verify):
            self._cache.move_to_end(i)
            return data
        if ch.bad:
            return None
        # A view, not a copy: zstd/lz4 read the mapped bytes directly.
        raw = memoryview(self.buf)[ch.records_offset : ch.records_offset + ch.records_size]
        try:
            if ch.compression == "":
                data = bytes(raw)  # messages are sliced from it and outlive the mapping
            elif ch.compression == "zstd":
                data = _zstd().decompress(raw, max_output_size=ch.uncompressed_size)
            elif ch.compression == "lz4":
                import lz4.frame

                data = lz4.frame.decompress(raw)
            else:  # pragma: no cover - rejected at open
                raise _Bad(f"unknown compression {ch.compression!r}")
            if len(data) != ch.uncompressed_size:
                raise _Bad(f"decompressed to {len(data)} bytes, expected {ch.uncompressed_size}")
        except _Bad as e:
            ch.bad = str(e)
        except Exception as e:  # zstd/lz4 raise their own types on corrupt input
            ch.bad = f"does not decompress ({type(e).__name__}: {e})"
        if not ch.bad and verify and not ch.verified:
            if ch.uncompressed_crc and zlib.crc32(data) != ch.uncompressed_crc:
                ch.bad = "fails its CRC"
            else:
                ch.verified = True
        if ch.bad:
            self._cache.pop(i, None)
            self._report_bad_chunk(ch)
            self._drop_chunk_from_index(i)
            return None
        self._cache[i] = data
        self._cache.move_to_end(i)
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return data

    def _drop_chunk_from_index(self, i: int) -> None:
        for cid, ix in list(self._index.items()):
            keep = ix.chunk != i
            if not keep.all():
                self._index[cid] = ChannelIndex(ix.log_time[keep], ix.chunk[keep], ix.offset[keep])

    def verify(self, channel_ids=None) -> None:
        """Decompress and CRC-check every chunk (that holds one of ``channel_ids``); bad ones are dropped."""
        want = None
        if channel_ids is not None:
            want = set()
            for cid in channel_ids:
                ix = self._index.get(cid)
                if ix is not None:
                    want.update(np.unique(ix.chunk).tolist())
        for i, ch in enumerate(self.chunks):
            if ch.bad or ch.verified or (want is not None and i not in want):
                continue
            self.chunk_data(i, verify=True)

    # -- messages -------------------------------------------------------------------
    def channel_index(self, channel_id: int) -> ChannelIndex:
        ix = self._index.get(channel_id)
        if ix is None:
            empty = np.zeros(0, np.int64)
            return ChannelIndex(empty, np.zeros(0, np.int32), empty)
        return ix

    def message_count(self, channel_id: int) -> int:
        return len(self.channel_index(channel_id).log_time)

    def read_message(self, channel_id: int, k: int, verify: bool = False) -> RawMessage | None:
        """The k-th message of a channel (by log time), or None if its chunk is bad."""
        ix = self.channel_index(channel_id)
        return self.read_at(int(ix.chunk[k]), int(ix.offset[k]), verify=verify)

    def read_at(self, chunk: int, offset: int, verify: bool = False) -> RawMessage | None:
        """The message record at ``offset`` of chunk ``chunk`` (-1: of the file), or None if it is damaged."""
        if chunk < 0:
            m = self._message_at(self.buf, offset, self.size)
        else:
            data = self.chunk_data(chunk, verify=verify)
            if data is None:
                return None
            m = self._message_at(data, offset, len(data))
        if m is None and (chunk, offset) not in self._bad_messages:
            self._bad_messages.add((chunk, offset))
            where = f"byte {offset}" if chunk < 0 else \
                f"offset {offset} of the chunk at byte {self.chunks[chunk].offset}"
            self._issue(Issue("bad_record", f"{self.path}: the message record at {where} is damaged "
                                            "(bad opcode or length); skipped"))
        return m

    def _message_at(self, data, off: int, limit: int) -> RawMessage | None:
        if off < 0 or off + 9 + _MSG.size > limit:
            return None
        op, length = _REC.unpack_from(data, off)
        if op != OP_MESSAGE or length < _MSG.size or off + 9 + length > limit:
            return None
        cid, seq, t, pt = _MSG.unpack_from(data, off + 9)
        return RawMessage(cid, seq, t, pt, data[off + 9 + _MSG.size : off + 9 + length])

    def iter_messages(self, channel_ids, start_ns: int | None = None, end_ns: int | None = None,
                      verify: bool = True):
        """Yield RawMessages of ``channel_ids`` in log-time order within [start_ns, end_ns)."""
        parts = []
        for cid in channel_ids:
            ix = self.channel_index(cid)
            lo = 0 if start_ns is None else int(np.searchsorted(ix.log_time, start_ns, "left"))
            hi = len(ix.log_time) if end_ns is None else int(np.searchsorted(ix.log_time, end_ns, "left"))
            if hi > lo:
                parts.append((ix.log_time[lo:hi], ix.chunk[lo:hi], ix.offset[lo:hi]))
        if not parts:
            return
        # Locations, not positions in the index: a chunk that fails its CRC while this runs is
        # dropped from the index, which would shift every later position.
        t = np.concatenate([p[0] for p in parts])
        chunks = np.concatenate([p[1] for p in parts])
        offsets = np.concatenate([p[2] for p in parts])
        order = np.argsort(t, kind="stable")
        for j in order:
            m = self.read_at(int(chunks[j]), int(offsets[j]), verify=verify)
            if m is not None:
                yield m


def fmt_span(start_ns: int, end_ns: int) -> str:
    """'2026-01-01T00:00:00.000Z to ...T00:00:01.800Z (1.800 s)' for warnings."""
    from datetime import datetime, timezone

    def iso(t):
        return datetime.fromtimestamp(t / 1e9, tz=timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"

    return f"{iso(start_ns)} to {iso(end_ns)}, {(end_ns - start_ns) / 1e9:.3f} s"


_ZSTD = None


def _zstd():
    global _ZSTD
    if _ZSTD is None:
        import zstandard

        _ZSTD = zstandard.ZstdDecompressor()
    return _ZSTD
