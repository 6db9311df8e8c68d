"""The MCAP wire format: opcodes, bounds-checked field reads, record types, single-record parsers.

Nothing here holds state or does I/O: every function reads one record from a
buffer (the memory-mapped file or a decompressed chunk) between given byte
offsets, and raises :class:`BadRecord` when the record's content does not
parse. The file-level logic (summary, recovery scan, random access) lives in
:mod:`~mimic_core.io.mcap_file` and the modules it opens files with.
"""

from __future__ import annotations

import mmap
import struct
import threading
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any, NamedTuple

try:  # ISA-L's CRC-32: the same checksum as zlib's, computed about 15 times as fast (carry-less multiply)
    from isal.isal_zlib import crc32
except ImportError:  # pragma: no cover - isal is a dependency; zlib gives the same values, slower
    from zlib import crc32  # noqa: F401 - used by the file and summary readers

MAGIC = b"\x89MCAP0\r\n"

OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

KNOWN_COMPRESSIONS = ("", "zstd", "lz4")
#: Largest decompressed chunk accepted; a larger declared size is treated as damage.
MAX_CHUNK_BYTES = 1 << 30

U16 = struct.Struct("<H")
U32 = struct.Struct("<I")
U64 = struct.Struct("<Q")
RECORD_HEAD = struct.Struct("<BQ")  # opcode, content length
MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel_id, sequence, log_time, publish_time
CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed_size, uncompressed_crc
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQ")  # start, end, chunk offset, chunk length
_FOOTER = struct.Struct("<QQI")  # summary start, summary offset start, summary crc

#: what records are read from: the memory-mapped file or a decompressed chunk (slices of either are bytes)
RecordBuffer = bytes | mmap.mmap


class BadRecord(Exception):
    """A record's content does not parse (the caller turns it into an Issue)."""


class Cursor:
    """Bounds-checked little-endian reads over a buffer slice [pos, end)."""

    __slots__ = ("buf", "pos", "end")

    def __init__(self, buf: RecordBuffer, pos: int, end: int) -> None:
        self.buf, self.pos, self.end = buf, pos, end

    def take(self, n: int) -> bytes:
        if n < 0 or self.pos + n > self.end:
            raise BadRecord(f"field of {n} bytes runs past its record")
        p = self.pos
        self.pos = p + n
        return self.buf[p : p + n]

    def unpack(self, st: struct.Struct) -> tuple[Any, ...]:
        if self.pos + st.size > self.end:
            raise BadRecord("record too short")
        v = st.unpack_from(self.buf, self.pos)
        self.pos += st.size
        return v

    def u16(self) -> int:
        return self.unpack(U16)[0]

    def u32(self) -> int:
        return self.unpack(U32)[0]

    def u64(self) -> int:
        return self.unpack(U64)[0]

    def string(self) -> str:
        try:
            return bytes(self.take(self.u32())).decode("utf-8")
        except UnicodeDecodeError as e:
            raise BadRecord(f"bad UTF-8 string: {e}") from None

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        if end > self.end:
            raise BadRecord("map runs past its record")
        out: dict[str, str] = {}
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
    metadata: dict[str, str]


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
    message_index_channels: tuple[int, ...] = ()  # the channels the chunk index lists a message index for
    verified: bool = False
    bad: str | None = None  # why the chunk is unreadable, once known


class RawMessage(NamedTuple):
    """One message record: a named tuple, made several times as fast as a frozen dataclass (a pass over a
    log makes one per message)."""

    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes | memoryview  # a memoryview into the chunk when read with ``view``


def record_at(buf: RecordBuffer, pos: int, limit: int) -> tuple[int, int, int] | None:
    """(opcode, content start, content end) of the record at ``pos``, or None if it is cut off at ``limit``."""
    if pos + 9 > limit:
        return None
    op, length = RECORD_HEAD.unpack_from(buf, pos)
    start = pos + 9
    if length > limit - start:
        return None
    return op, start, start + length


def read_footer(buf: RecordBuffer, content_start: int) -> tuple[int, int, int]:
    """(summary start, summary offset start, summary CRC) of a footer record's content."""
    return _FOOTER.unpack_from(buf, content_start)


def read_header(c: Cursor) -> tuple[str, str]:
    """(profile, library) of a header record."""
    return c.string(), c.string()


def read_schema(c: Cursor) -> SchemaRecord:
    """A schema record (id 0 means "no schema" and is never registered)."""
    sid = c.u16()
    name, enc = c.string(), c.string()
    return SchemaRecord(sid, name, enc, bytes(c.take(c.u32())))


def read_channel(c: Cursor) -> ChannelRecord:
    cid, sid = c.u16(), c.u16()
    topic, enc = c.string(), c.string()
    return ChannelRecord(cid, sid, topic, enc, c.string_map())


def read_metadata(c: Cursor) -> tuple[str, dict[str, str]]:
    """(name, key -> value) of a metadata record."""
    name = c.string()
    return name, c.string_map()


def read_attachment(c: Cursor) -> tuple[str, str, int, int]:
    """(name, media type, data offset, data size) of an attachment record; the data stays in the buffer."""
    c.take(16)  # log time, create time
    name, media = c.string(), c.string()
    size = c.u64()
    start = c.pos
    c.take(size)
    return name, media, start, size


def read_statistics_chunk_count(c: Cursor) -> int:
    """The chunk count of a statistics record."""
    c.take(8 + 2 + 4 + 4 + 4)  # message, schema, channel, attachment and metadata counts
    return c.u32()


def read_index_offset(c: Cursor) -> tuple[int, int]:
    """(record offset, record length) of a metadata or attachment index record."""
    return c.u64(), c.u64()


def read_chunk_index(c: Cursor) -> ChunkInfo:
    """A chunk index record of the summary as a ChunkInfo (CRC still unknown: 0)."""
    start, end, offset, length = c.unpack(_CHUNK_INDEX_HEAD)
    mi_end = c.pos + c.u32()
    mi_offsets, mi_channels = [], []
    while c.pos < mi_end:
        mi_channels.append(c.u16())
        mi_offsets.append(c.u64())
    mi_length = c.u64()
    compression = c.string()
    compressed_size, uncompressed_size = c.u64(), c.u64()
    # Chunk record: opcode, length, then 8+8+8+4 bytes, compression string, u64 size, records.
    records_offset = offset + 9 + 28 + 4 + len(compression.encode()) + 8
    return ChunkInfo(
        offset=offset,
        length=length,
        start_ns=start,
        end_ns=end,
        compression=compression,
        uncompressed_size=uncompressed_size,
        uncompressed_crc=0,
        records_offset=records_offset,
        records_size=compressed_size,
        message_index_offset=min(mi_offsets) if mi_offsets else offset + length,
        message_index_length=mi_length,
        message_index_channels=tuple(mi_channels),
    )


def read_chunk_head(c: Cursor) -> tuple[int, int, int, int, str, int]:
    """(start, end, uncompressed size, uncompressed CRC, compression, records size) of a chunk record.

    The cursor is left at the first byte of the compressed records.
    """
    start, end, usize, crc = c.unpack(CHUNK_HEAD)
    comp = c.string()
    return start, end, usize, crc, comp, c.u64()


def read_message_head(buf: RecordBuffer, content_start: int) -> tuple[int, int, int, int]:
    """(channel_id, sequence, log_time, publish_time) of a message record's content."""
    return MESSAGE_HEAD.unpack_from(buf, content_start)


def message_at(data: RecordBuffer, off: int, limit: int, view: bool = False) -> RawMessage | None:
    """The message record at ``off`` of ``data``, or None if its opcode or length is wrong.

    ``view``: the payload is a memoryview into ``data`` (no copy) instead of bytes."""
    if off < 0 or off + 9 + MESSAGE_HEAD.size > limit:
        return None
    op, length = RECORD_HEAD.unpack_from(data, off)
    if op != OP_MESSAGE or length < MESSAGE_HEAD.size or off + 9 + length > limit:
        return None
    cid, seq, t, pt = MESSAGE_HEAD.unpack_from(data, off + 9)
    start, stop = off + 9 + MESSAGE_HEAD.size, off + 9 + length
    return RawMessage(cid, seq, t, pt, memoryview(data)[start:stop] if view else data[start:stop])


def decompress(raw: bytes | memoryview, compression: str, uncompressed_size: int) -> bytes:
    """A chunk's records from its compressed bytes ``raw`` (a memoryview of the mapped file).

    Never allocates much more than the chunk's real content: a size in the compressed frame's
    header must agree with ``uncompressed_size``, and without one the output is made in growing
    pieces and stops past ``uncompressed_size``. Raises BadRecord on a size mismatch; zstd / lz4
    raise their own types on corrupt input.
    """
    if compression == "":
        data = bytes(raw)  # messages are sliced from it and outlive the mapping
    elif compression == "zstd":
        data = _zstd_decompress(raw, uncompressed_size)
    elif compression == "lz4":
        data = _lz4_decompress(raw, uncompressed_size)
    else:  # pragma: no cover - rejected at open
        raise BadRecord(f"unknown compression {compression!r}")
    if len(data) != uncompressed_size:
        raise BadRecord(f"decompressed to {len(data)} bytes, expected {uncompressed_size}")
    return data


_MAX_PIECE = 16 << 20


def _first_piece(raw, size: int) -> int:
    """The first output piece when the frame does not say its size: all of ``size`` (and one byte, to see
    more) unless that is more than the input holds at a typical ratio; later pieces double."""
    return min(size + 1, max(256 << 10, 4 * len(raw)))


def _joined(pieces: list[bytes]) -> bytes:
    return pieces[0] if len(pieces) == 1 else b"".join(pieces)


def _zstd_decompress(raw, size: int) -> bytes:
    import zstandard

    in_frame = zstandard.frame_content_size(raw)  # -1: the writer left it out (the Go writer does)
    if in_frame >= 0:
        if in_frame != size:
            raise BadRecord(f"its zstd frame holds {in_frame} bytes, the chunk claims {size}")
        return _zstd().decompress(raw, max_output_size=size)  # allocates the frame's size
    # max_output_size would be allocated up front: a damaged size field could claim up to 1 GiB.
    pieces, n, step = [], 0, _first_piece(raw, size)
    with _zstd().stream_reader(raw) as reader:
        while n <= size:
            want = min(step, size - n + 1)
            piece = reader.read(want)
            pieces.append(piece)
            n += len(piece)
            if len(piece) < want:  # the end of the frame
                break
            step = min(2 * step, _MAX_PIECE)
    if n > size:
        raise BadRecord(f"decompresses past the {size} bytes the chunk claims")
    return _joined(pieces)


def _lz4_decompress(raw, size: int) -> bytes:
    import lz4.frame

    in_frame = lz4.frame.get_frame_info(raw)["content_size"]  # 0: not given
    if in_frame:
        if in_frame != size:
            raise BadRecord(f"its lz4 frame holds {in_frame} bytes, the chunk claims {size}")
        return lz4.frame.decompress(raw)  # allocates the frame's size
    # max_length would be allocated up front, as zstd's max_output_size is.
    d = lz4.frame.LZ4FrameDecompressor()
    pieces, n, data, step = [], 0, raw, _first_piece(raw, size)
    while not d.eof and n <= size:
        want = min(step, size - n + 1)
        piece = d.decompress(data, max_length=want)
        data = b""
        pieces.append(piece)
        n += len(piece)
        if len(piece) < want:  # the end of the frame, or of the input
            break
        step = min(2 * step, _MAX_PIECE)
    if n > size:
        raise BadRecord(f"decompresses past the {size} bytes the chunk claims")
    return _joined(pieces)


def fmt_span(start_ns: int, end_ns: int) -> str:
    """'2026-01-01T00:00:00.000Z to ...T00:00:01.800Z (1.800 s)' for warnings."""

    def iso(t):
        return datetime.fromtimestamp(t / 1e9, tz=UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"

    return f"{iso(start_ns)} to {iso(end_ns)}, {(end_ns - start_ns) / 1e9:.3f} s"


#: one decompressor per thread: a ZstdDecompressor is not safe to use from two threads at once (a web UI
#: serving several browsers reads logs on several threads; sharing one corrupted chunks now and then)
_ZSTD = threading.local()


def _zstd():
    dctx = getattr(_ZSTD, "dctx", None)
    if dctx is None:
        import zstandard

        dctx = _ZSTD.dctx = zstandard.ZstdDecompressor()
    return dctx
