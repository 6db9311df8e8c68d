"""Where every message of an MCAP file lies: per-channel indexes sorted by log time.

An index is assembled from parts, one per (channel, chunk): the message log
times and offsets, read from the file's message index records
(:mod:`~mimic_core.io.mcap_summary`) or found by walking a chunk's records
(:func:`scan_chunk_records`, also used by the recovery scan).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from mimic_core.io.mcap_records import (
    MESSAGE_HEAD,
    OP_CHANNEL,
    OP_MESSAGE,
    OP_SCHEMA,
    RECORD_HEAD,
    BadRecord,
    ChannelRecord,
    Cursor,
    SchemaRecord,
    read_channel,
    read_schema,
)

#: One part of a channel's index: (log times (M,) uint64 ns as stored, chunk number or -1, offsets (M,) int64).
IndexPart = tuple[np.ndarray, int, np.ndarray]
#: Channel id -> the parts of its index, in the order they were found.
IndexParts = dict[int, list[IndexPart]]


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
class MessageLocations:
    """Log times and record offsets of one channel's messages in one chunk (or outside chunks), as found."""

    times: list = field(default_factory=list)
    offsets: list = field(default_factory=list)

    def add(self, t: int, offset: int) -> None:
        self.times.append(t)
        self.offsets.append(offset)


def add_parts(parts: IndexParts, found: dict[int, MessageLocations], chunk_no: int) -> None:
    """Append what was found in chunk ``chunk_no`` (-1: outside chunks) to ``parts``."""
    for cid, loc in found.items():
        parts.setdefault(cid, []).append(
            (np.asarray(loc.times, np.uint64), chunk_no, np.asarray(loc.offsets, np.int64))
        )


def scan_chunk_records(
    data: bytes, schemas: dict[int, SchemaRecord], channels: dict[int, ChannelRecord]
) -> tuple[dict[int, MessageLocations], str | None]:
    """Message locations per channel inside one chunk's records; schemas and channels met are registered.

    Returns the locations and why the walk stopped early: None when every record parsed, else a
    one-line reason naming the offset of the first record that is cut off, too short or does not
    parse. What lies before that record is kept (a length cannot be trusted past it).
    """
    found: dict[int, MessageLocations] = {}
    pos, end = 0, len(data)
    try:
        while pos < end:
            if pos + 9 > end:
                raise BadRecord("record header cut off")
            op, length = RECORD_HEAD.unpack_from(data, pos)
            s = pos + 9
            if length > end - s:
                raise BadRecord(f"record of {length} bytes runs past the chunk")
            e = s + length
            if op == OP_MESSAGE:
                if length < MESSAGE_HEAD.size:
                    raise BadRecord("message record too short")
                cid, _seq, t, _pt = MESSAGE_HEAD.unpack_from(data, s)
                found.setdefault(cid, MessageLocations()).add(t, pos)
            elif op == OP_SCHEMA:
                sch = read_schema(Cursor(data, s, e))
                if sch.id != 0:
                    schemas[sch.id] = sch
            elif op == OP_CHANNEL:
                ch = read_channel(Cursor(data, s, e))
                channels[ch.id] = ch
            pos = e
    except BadRecord as err:
        return found, f"{err} at chunk offset {pos}"
    return found, None


def count(found: dict[int, MessageLocations]) -> int:
    """How many messages ``found`` locates."""
    return sum(len(loc.times) for loc in found.values())


#: Log times are u64 in the file; at or past this (2262-04-11) they do not fit the index's int64 ns.
MAX_LOG_TIME = np.iinfo(np.int64).max


def build_indexes(parts: IndexParts) -> tuple[dict[int, ChannelIndex], list[tuple[int, int]], list[tuple[int, int]]]:
    """Channel id -> ChannelIndex sorted by log time, (channel id, messages stored out of order) and
    (channel id, messages dropped for a log time past :data:`MAX_LOG_TIME`, which only damage makes).

    ``parts`` is emptied as it goes. Ties in log time keep file order (chunk, then offset). The second list
    names every channel whose messages are not stored in log-time order, with
    how many steps go back in time.
    """
    index: dict[int, ChannelIndex] = {}
    out_of_order: list[tuple[int, int]] = []
    bad_times: list[tuple[int, int]] = []
    for cid in list(parts):
        channel_parts = parts.pop(cid)  # let go of each channel's parts once its index is built
        if not channel_parts:
            continue
        times = np.concatenate([np.asarray(p[0], np.uint64) for p in channel_parts])
        chunks = np.concatenate([np.full(len(p[0]), p[1], np.int32) for p in channel_parts])
        offs = np.concatenate([p[2] for p in channel_parts])
        del channel_parts
        ok = times < np.uint64(MAX_LOG_TIME)
        if not ok.all():
            bad_times.append((cid, int((~ok).sum())))
            times, chunks, offs = times[ok], chunks[ok], offs[ok]
        times = times.astype(np.int64)
        order = np.lexsort((offs, chunks, times))
        index[cid] = ChannelIndex(times[order], chunks[order], offs[order])
        stored = times[np.lexsort((offs, chunks))]  # in file order
        n_back = int(np.sum(np.diff(stored) < 0))
        if n_back:
            out_of_order.append((cid, n_back))
    return index, out_of_order, bad_times


def time_span(index: dict[int, ChannelIndex]) -> tuple[int, int] | None:
    """(first, last) log time (ns) over all channels, or None without messages."""
    spans = [(int(ix.log_time.min()), int(ix.log_time.max())) for ix in index.values() if len(ix.log_time)]
    if not spans:
        return None
    return min(s[0] for s in spans), max(s[1] for s in spans)
