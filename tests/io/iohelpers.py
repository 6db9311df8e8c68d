"""Shared helpers for the I/O tests: tiny synthetic logs and an independent view of their bytes.

The "truth" a test compares against comes from what was written
(``write_synthetic_log`` returns it) or from the official ``mcap`` reader,
never from the toolkit's own reader.
"""

from __future__ import annotations

import io
import struct
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader

from mimic_core.io.synthetic import write_synthetic_log

MAGIC = b"\x89MCAP0\r\n"
OP_CHUNK, OP_DATA_END, OP_FOOTER, OP_CHUNK_INDEX, OP_MESSAGE = 0x06, 0x0F, 0x02, 0x08, 0x05


def make_log(tmp_path: Path, name: str = "log.mcap", **kw) -> tuple[Path, dict]:
    path = tmp_path / name
    return path, write_synthetic_log(path, kw.pop("seconds", 3.0), **kw)


@dataclass(frozen=True)
class TopRecord:
    """A record of the file's top level (not inside a chunk)."""

    offset: int  # of its opcode
    end: int  # one past its last byte
    opcode: int


def top_level_records(data: bytes) -> list[TopRecord]:
    """Walk the records after the magic (9-byte opcode + length headers) up to the footer."""
    out = []
    pos = len(MAGIC)
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        end = pos + 9 + length
        out.append(TopRecord(pos, end, op))
        if op == OP_FOOTER:
            break
        pos = end
    return out


@dataclass(frozen=True)
class ChunkLayout:
    offset: int
    end: int
    compression: str
    compression_offset: int  # where the compression string's bytes start
    crc_offset: int
    records_offset: int
    records_size: int


def chunk_layouts(data: bytes) -> list[ChunkLayout]:
    out = []
    for r in top_level_records(data):
        if r.opcode != OP_CHUNK:
            continue
        p = r.offset + 9 + 24
        crc_offset = p
        p += 4
        (n,) = struct.unpack_from("<I", data, p)
        comp = data[p + 4 : p + 4 + n].decode()
        comp_off = p + 4
        p += 4 + n
        (size,) = struct.unpack_from("<Q", data, p)
        out.append(ChunkLayout(r.offset, r.end, comp, comp_off, crc_offset, p + 8, size))
    return out


def official_messages(path) -> list[tuple[str, int, bytes]]:
    """(topic, log_time, data) of every message, by the official reader, in log-time order."""
    with open(path, "rb") as f:
        return [(c.topic, m.log_time, bytes(m.data)) for _s, c, m in make_reader(f).iter_messages()]


def messages_by_top_record(path) -> list[tuple[TopRecord, list[tuple[str, int, bytes]]]]:
    """For each top-level record of an intact file, the messages it holds (official stream parser)."""
    data = Path(path).read_bytes()
    with open(path, "rb") as f:
        topics = {cid: c.topic for cid, c in make_reader(f).get_summary().channels.items()}
    out = []
    for r in top_level_records(data):
        msgs = []
        if r.opcode in (OP_CHUNK, OP_MESSAGE):
            try:
                for rec in StreamReader(io.BytesIO(data[r.offset : r.end]), skip_magic=True).records:
                    if isinstance(rec, Message):
                        msgs.append((topics[rec.channel_id], rec.log_time, bytes(rec.data)))
            except EndOfFile:  # the stream reader wants a footer after the record; there is none
                pass
        out.append((r, msgs))
    return out


def recovered_messages(log) -> list[tuple[str, int, bytes]]:
    """(topic, log_time, data) of every message the toolkit's reader still yields."""
    f = log.file
    return [(f.channels[m.channel_id].topic, m.log_time, bytes(m.data)) for m in f.iter_messages(list(f.channels))]


def as_multiset(msgs) -> Counter:
    return Counter(msgs)


def issues_of(log, kind: str):
    return [i for i in log.issues if i.kind == kind]


def rewrite_plain(src, out, chunk_size: int = 8 * 1024) -> None:
    """The messages of ``src`` rewritten (official writer) in uncompressed chunks with no message indexes and
    no CRCs: valid MCAP, as some writers make it, whose chunks a reader must walk to find the messages."""
    from mcap.writer import CompressionType, IndexType, Writer

    with open(src, "rb") as f, open(out, "wb") as o:
        reader = make_reader(f)
        summary = reader.get_summary()
        w = Writer(
            o,
            chunk_size=chunk_size,
            compression=CompressionType.NONE,
            index_types=IndexType.ALL & ~IndexType.MESSAGE,
            enable_crcs=False,
        )
        w.start(profile="", library="iohelpers.rewrite_plain")
        for sch in summary.schemas.values():
            w.register_schema(sch.name, sch.encoding, sch.data)
        for ch in summary.channels.values():
            w.register_channel(ch.topic, ch.message_encoding, ch.schema_id, ch.metadata)
        for _s, ch, m in reader.iter_messages(log_time_order=False):
            w.add_message(ch.id, m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()


def inner_messages(data: bytes, chunk: ChunkLayout, topics: dict[int, str]):
    """(record offset, record end, (topic, log_time, data)) of the messages in an uncompressed chunk, by walking it."""
    out = []
    pos, end = chunk.records_offset, chunk.records_offset + chunk.records_size
    while pos + 9 <= end:
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == OP_MESSAGE:
            cid, _seq, t, _pt = struct.unpack_from("<HIQQ", data, pos + 9)
            out.append((pos, pos + 9 + length, (topics[cid], t, data[pos + 9 + 22 : pos + 9 + length])))
        pos += 9 + length
    return out
