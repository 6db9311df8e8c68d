"""A fast, damage-tolerant MCAP reader with chunk-level random access.

Why not only the official reader: it seeks to whole chunks and re-parses them
for every query, and it stops at the first damaged record. Here the file is
memory-mapped, the summary's chunk and message indexes give every message's
(chunk, offset) up front, a message is sliced straight out of its decompressed
chunk, and a small LRU cache keeps recently decompressed chunks.

Damage is recovered, never raised past what is lost, and always reported:

* no summary or footer (a crash while recording), a summary that fails its
  CRC, a footer pointing outside the file, or a summary whose chunk index
  does not match an intact data section: a linear scan keeps every complete
  record before the damage (and the complete messages of an uncompressed
  chunk the end cuts through) and reports where it stopped;
* a chunk that fails its CRC (checked when the chunk is first decompressed,
  so opening costs only the summary), does not decompress or names an
  unknown compression among known ones: skipped and reported with its byte
  offset and time range, never served, the rest of the file still reads; a
  damaged record inside a chunk keeps the messages before it;
* a damaged message index (no CRC covers it): the chunk is walked instead,
  and an entry that does not point at its channel's message is looked up by
  walking the chunk;
* lengths are checked against the file size before anything is read or
  allocated, and a chunk is never decompressed into more than its frame
  holds, so an absurd declared length cannot exhaust memory.

Fatal problems (not MCAP, empty, unknown compression) raise one-line
:class:`~mimic_core.errors.LogError` subclasses naming the file.

The parts: the wire format in :mod:`~mimic_core.io.mcap_records`, the message
index in :mod:`~mimic_core.io.mcap_index`, opening through the summary in
:mod:`~mimic_core.io.mcap_summary` and the recovery scan in
:mod:`~mimic_core.io.mcap_recovery`; this module opens the file, keeps the
chunk cache and serves messages.
"""

from __future__ import annotations

import contextlib
import mmap
import os
from collections import OrderedDict
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from mimic_core.errors import NO_SUCH_FILE, Issue, LogError, NotMcapError, UnsupportedCompressionError
from mimic_core.io.mcap_index import ChannelIndex, IndexParts, add_parts, build_indexes, count, scan_chunk_records
from mimic_core.io.mcap_records import (
    KNOWN_COMPRESSIONS,
    MAGIC,
    OP_CHANNEL,
    OP_SCHEMA,
    BadRecord,
    ChannelRecord,
    ChunkInfo,
    Cursor,
    RawMessage,
    SchemaRecord,
    crc32,
    decompress,
    fmt_span,
    message_at,
    read_channel,
    read_schema,
    record_at,
)
from mimic_core.io.mcap_recovery import scan_file
from mimic_core.io.mcap_summary import read_summary
from mimic_core.memory import release_freed_memory

#: Bytes either side of a read that a page fault may map along with it: Linux maps the cached pages
#: around a fault (fault-around, and the page cache's large folios); on a 1 GB log one byte read
#: mapped up to 256 kB around it (kernel 6.x), so twice that is let go with what was read.
FAULT_AROUND = 512 << 10


def _likeliest(candidates: Iterable[int], damaged: int, indexed: set[int]) -> int | None:
    """Of the offsets where a message of the asked channel and time lies, the one a damaged index entry most
    likely meant: one no other entry of the channel gives (several messages may share a time), then one
    differing from it in a single byte (one flipped byte), then the nearest."""
    others = [c for c in candidates if c != damaged and c not in indexed] or [c for c in candidates if c != damaged]
    if not others:
        return None
    one_byte = [c for c in others if sum(((c ^ damaged) >> (8 * k)) & 0xFF != 0 for k in range(8)) == 1]
    return min(one_byte or others, key=lambda c: abs(c - damaged))


class McapFile:
    """An open MCAP file: schemas, channels, metadata, and indexed messages.

    ``issues`` lists what was recovered from (truncation, bad chunks); ``index_messages=False`` opens
    it for its summary alone.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        chunk_cache: int = 8,
        on_issue: Callable[[Issue], None] | None = None,
        index_messages: bool = True,
    ) -> None:
        self.path = Path(path)
        #: False: opened for its summary alone (chunks, channels, metadata); where the summary is usable the
        #: message indexes are not read, and no message can be looked up (``content_hash``)
        self.index_messages = index_messages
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
        self.has_footer = False  # the file ends with a footer record and the magic
        self._index: dict[int, ChannelIndex] = {}
        self._opened_index: dict[int, ChannelIndex] = {}  # as opening built it, before chunks read bad dropped out
        self._cache: OrderedDict[int, bytes] = OrderedDict()
        self._bad_messages: set[tuple[int, int]] = set()  # (chunk, offset) already reported
        self._walked: dict[int, dict[tuple[int, int], list[int]]] = {}  # chunk -> (channel, log time) -> offsets
        self._cache_size = max(1, int(chunk_cache))
        self._open()

    def report_issue(self, issue: Issue) -> None:
        """Record what was recovered from (and pass it to ``on_issue``)."""
        self.issues.append(issue)
        if self._on_issue is not None:
            self._on_issue(issue)

    # -- opening ------------------------------------------------------------
    def _open(self) -> None:
        try:
            self._fh = open(self.path, "rb")  # noqa: SIM115 - held open for the log's life; close() closes it
        except FileNotFoundError:
            raise LogError(self.path, NO_SUCH_FILE) from None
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
            if not read_summary(self):
                scan_file(self)
        except LogError:
            self.close()
            raise
        self.release_pages(0, self.size)  # the summary and the message indexes are read into arrays
        release_freed_memory()  # the index was assembled from many small per-chunk arrays, now freed

    def close(self) -> None:
        buf = getattr(self, "buf", None)
        if buf is not None:
            with contextlib.suppress(BufferError):  # a message view is still alive; the GC closes it
                buf.close()
        if getattr(self, "_fh", None) is not None:
            self._fh.close()
        self._cache.clear()
        # Nothing can be read from a closed file: its message index (some 20 bytes a message, 8 MB for an
        # hour-long log) goes too, even while the object lives on (a log's results are often built after
        # its ``with`` block, the name still bound).
        self._index, self._opened_index, self._walked = {}, {}, {}

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_definition(self, op: int, c: Cursor) -> bool:
        """Register the schema or channel record ``op`` at cursor ``c``; False for any other record."""
        if op == OP_SCHEMA:
            sch = read_schema(c)
            if sch.id != 0:  # schema id 0 means "no schema"
                self.schemas[sch.id] = sch
        elif op == OP_CHANNEL:
            ch = read_channel(c)
            self.channels[ch.id] = ch
        else:
            return False
        return True

    def index_chunk_by_scan(self, i: int, parts: IndexParts) -> None:
        """Index chunk ``i`` by walking its records (no usable message index); damage is reported."""
        data = self.chunk_data(i)
        if data is None:
            return
        found, problem = scan_chunk_records(data, self.schemas, self.channels)
        add_parts(parts, found, i)
        if problem:
            self.report_damaged_chunk_records(self.chunks[i], problem, count(found))

    def record_at(self, pos: int, limit: int | None = None) -> tuple[int, int, int] | None:
        """(opcode, content start, content end) of the file's record at ``pos``, or None if it is cut off."""
        return record_at(self.buf, pos, self.size if limit is None else limit)

    def set_index(self, parts: IndexParts) -> None:
        """Replace the message index by one built from ``parts``; report channels stored out of order."""
        self._index, out_of_order, bad_times = build_indexes(parts)
        self._opened_index = dict(self._index)
        for cid, n in bad_times:
            many = "messages have" if n > 1 else "message has"
            self.report_issue(
                Issue(
                    "bad_time",
                    f"{self.path}: {n} {many} on {self._topic(cid)} a log time past the year 2262 (damaged); skipped",
                )
            )
        for cid, n_back in out_of_order:
            self.report_issue(
                Issue(
                    "out_of_order",
                    f"{self.path}: {n_back} messages on {self._topic(cid)} are stored "
                    "out of log-time order; they are read sorted by log time",
                )
            )

    def _topic(self, channel_id: int) -> str:
        ch = self.channels.get(channel_id)
        return ch.topic if ch else f"channel {channel_id}"

    @property
    def channel_indexes(self) -> dict[int, ChannelIndex]:
        """Channel id -> its message index (channels without messages are absent)."""
        return self._index

    def attachment(self, name: str) -> bytes | None:
        """The bytes of the first attachment called ``name``, or None."""
        for n, _media, start, size in self.attachments:
            if n == name:
                return bytes(self.buf[start : start + size])
        return None

    # -- chunk access -------------------------------------------------------------
    def check_compressions(self) -> None:
        """Chunks in a compression this reader does not know (call before indexing their messages).

        When no chunk uses a known one the file was written so: UnsupportedCompressionError. Else
        the odd ones are damage (a flipped byte in the name): each is marked bad and reported.
        """
        unknown = [ch for ch in self.chunks if ch.compression not in KNOWN_COMPRESSIONS]
        if unknown and len(unknown) == len(self.chunks):
            raise UnsupportedCompressionError(
                self.path,
                f"chunk at byte {unknown[0].offset} uses unknown compression {unknown[0].compression!r}"
                f" (known: zstd, lz4, none)",
            )
        for ch in unknown:
            if ch.bad is None:
                ch.bad = f"uses unknown compression {ch.compression!r} (known: zstd, lz4, none)"
                self.report_bad_chunk(ch)

    def report_bad_chunk(self, ch: ChunkInfo) -> None:
        self.report_issue(
            Issue(
                "bad_chunk",
                f"{self.path}: skipped the chunk at byte {ch.offset} ({fmt_span(ch.start_ns, ch.end_ns)}): {ch.bad}",
            )
        )

    def report_damaged_chunk_records(self, ch: ChunkInfo, problem: str, kept: int) -> None:
        """A chunk walked record by record stopped at a damaged record: the messages before it are kept."""
        self.report_issue(
            Issue(
                "bad_record",
                f"{self.path}: the chunk at byte {ch.offset} ({fmt_span(ch.start_ns, ch.end_ns)}) is damaged "
                f"({problem}); kept the {kept} messages before it",
            )
        )

    def chunk_data(self, i: int) -> bytes | None:
        """Decompressed records of chunk ``i`` (cached), or None if the chunk is bad.

        The chunk's CRC is checked the first time it is decompressed (not again when it is decompressed
        after leaving the cache): a chunk that fails it is reported, dropped from the index and never served.
        Opening a file checks nothing, so it costs the summary alone; :meth:`verify` checks every chunk.
        """
        data = self._cache.get(i)
        ch = self.chunks[i]
        if data is not None:
            self._cache.move_to_end(i)
            return data
        if ch.bad:
            return None
        # A view, not a copy: zstd/lz4 read the mapped bytes directly.
        raw = memoryview(self.buf)[ch.records_offset : ch.records_offset + ch.records_size]
        try:
            data = decompress(raw, ch.compression, ch.uncompressed_size)
        except BadRecord as e:
            ch.bad = str(e)
        except Exception as e:  # zstd/lz4 raise their own types on corrupt input
            ch.bad = f"does not decompress ({type(e).__name__}: {e})"
        finally:
            raw.release()
            self.release_pages(ch.records_offset, ch.records_size)
        if data is not None and not ch.bad and not ch.verified:
            if ch.uncompressed_crc and crc32(data) != ch.uncompressed_crc:
                ch.bad = "fails its CRC"
            else:
                ch.verified = True
        if ch.bad or data is None:  # data is None only when decompressing failed (then ch.bad says why)
            self._cache.pop(i, None)
            self.report_bad_chunk(ch)
            self._drop_chunk_from_index(i)
            return None
        self._cache[i] = data
        self._cache.move_to_end(i)
        while len(self._cache) > self._cache_size:
            self._cache.popitem(last=False)
        return data

    def release_pages(self, start: int, size: int) -> None:
        """Take the mapped pages of bytes ``[start, start + size)`` out of this process's resident memory.

        Read through the mapping, a file's pages stay resident in the process (they count in its RSS)
        until it unmaps the file, so one pass over an hour-long log would hold all of it. A chunk's
        compressed bytes are needed only while it is decompressed (the result is a copy), so they are
        let go then; the kernel's page cache keeps them, and reading them again maps them back.
        """
        advice = getattr(mmap, "MADV_DONTNEED", None)
        if advice is None or size <= 0:  # pragma: no cover - not on Linux / macOS
            return
        # A page fault also maps cached pages around it (see FAULT_AROUND): those go too.
        lo = max(0, start - FAULT_AROUND)
        lo -= lo % mmap.PAGESIZE
        hi = min(self.size, start + size + FAULT_AROUND)
        with contextlib.suppress(OSError, ValueError):
            self.buf.madvise(advice, lo, hi - lo)

    def _drop_chunk_from_index(self, i: int) -> None:
        for cid, ix in list(self._index.items()):
            keep = ix.chunk != i
            if not keep.all():
                self._index[cid] = ChannelIndex(ix.log_time[keep], ix.chunk[keep], ix.offset[keep])

    def verify(self, channel_ids: Iterable[int] | None = None) -> None:
        """Decompress and CRC-check every chunk not read yet (that holds one of ``channel_ids``); bad ones are
        reported and dropped (``mimic info --check``)."""
        want: set[int] | None = None
        if channel_ids is not None:
            want = set()
            for cid in channel_ids:
                ix = self._index.get(cid)
                if ix is not None:
                    want.update(np.unique(ix.chunk).tolist())
        for i, ch in enumerate(self.chunks):
            if ch.bad or ch.verified or (want is not None and i not in want):
                continue
            self.chunk_data(i)

    # -- messages -------------------------------------------------------------------
    def channel_index(self, channel_id: int) -> ChannelIndex:
        ix = self._index.get(channel_id)
        if ix is None:
            empty = np.zeros(0, np.int64)
            return ChannelIndex(empty, np.zeros(0, np.int32), empty)
        return ix

    def opened_channel_index(self, channel_id: int) -> ChannelIndex:
        """A channel's index as the file was opened with it: the same whichever chunks were read (and found
        bad) since, so positions in it are stable. Reading a message in a chunk found bad gives None."""
        ix = self._opened_index.get(channel_id)
        return ix if ix is not None else self.channel_index(channel_id)

    def message_count(self, channel_id: int) -> int:
        return len(self.channel_index(channel_id).log_time)

    def read_message(self, channel_id: int, k: int) -> RawMessage | None:
        """The k-th message of a channel (by log time), or None if its chunk is bad."""
        ix = self.channel_index(channel_id)
        return self.read_at(int(ix.chunk[k]), int(ix.offset[k]), channel_id=channel_id, log_time=int(ix.log_time[k]))

    def read_at(
        self, chunk: int, offset: int, channel_id: int | None = None, log_time: int | None = None, view: bool = False
    ) -> RawMessage | None:
        """The message record at ``offset`` of chunk ``chunk`` (-1: of the file), or None if it is damaged.

        ``channel_id``, ``log_time``: what the index says is there. No CRC covers a message index:
        when the record there is not a message of that channel, the chunk is walked for the message
        of that channel and time, which is served if found (and the damaged index reported).
        ``view``: the payload as a memoryview into the chunk (no copy).
        """
        if chunk < 0:
            m = message_at(self.buf, offset, self.size, view)
        else:
            data = self.chunk_data(chunk)
            if data is None:
                return None
            m = message_at(data, offset, len(data), view)
            if channel_id is not None and log_time is not None and (m is None or m.channel_id != channel_id):
                found = _likeliest(
                    self._walk(chunk, data).get((channel_id, log_time), ()),
                    offset,
                    self._indexed_offsets(chunk, channel_id),
                )
                if found is not None:
                    self._report_bad_message(
                        chunk,
                        offset,
                        "bad_index",
                        lambda where: (
                            f"the message index of {self._topic(channel_id)} is damaged ({where} is not its message "
                            "at that time); found the message by walking the chunk"
                        ),
                    )
                    return message_at(data, found, len(data), view)
        if m is None:
            self._report_bad_message(
                chunk,
                offset,
                "bad_record",
                lambda where: f"the message record at {where} is damaged (bad opcode or length); skipped",
            )
        elif channel_id is not None and m.channel_id != channel_id:
            self._report_bad_message(
                chunk,
                offset,
                "bad_index",
                lambda where: (
                    f"the index of {self._topic(channel_id)} points at a message of {self._topic(m.channel_id)} "
                    f"({where}): its message index is damaged; skipped"
                ),
            )
            return None
        return m

    def _walk(self, chunk: int, data: bytes) -> dict[tuple[int, int], list[int]]:
        """(channel, log time) -> offsets of such messages in a chunk, by walking its records (cached)."""
        walked = self._walked.get(chunk)
        if walked is None:
            found, _stop = scan_chunk_records(data, {}, {})  # as far as the records parse
            walked = {}
            for cid, loc in found.items():
                for t, off in zip(loc.times, loc.offsets):
                    walked.setdefault((cid, t), []).append(off)
            self._walked[chunk] = walked
        return walked

    def _indexed_offsets(self, chunk: int, channel_id: int) -> set[int]:
        ix = self.channel_index(channel_id)
        return set(ix.offset[ix.chunk == chunk].tolist())

    def _report_bad_message(self, chunk: int, offset: int, kind: str, text: Callable[[str], str]) -> None:
        """Report a record once, however often it is asked for; ``text(where)`` says what is wrong there."""
        if (chunk, offset) in self._bad_messages:
            return
        self._bad_messages.add((chunk, offset))
        where = f"byte {offset}" if chunk < 0 else f"offset {offset} of the chunk at byte {self.chunks[chunk].offset}"
        self.report_issue(Issue(kind, f"{self.path}: {text(where)}"))

    def payload_spans(
        self, channel_ids: Iterable[int], start_ns: int | None = None, end_ns: int | None = None
    ) -> Iterator[tuple]:
        """The message payloads of ``channel_ids`` logged in [start_ns, end_ns), one chunk at a time, found
        with numpy (no per-message Python): tuples ``(channel id, chunk records, log times (M,), starts (M,),
        ends (M,), leftovers)``, message ``i``'s payload being ``records[starts[i]:ends[i]]``, in log-time
        order within a channel.

        A message whose record is not where and what the index says (damage) is read through
        :meth:`read_at`, which recovers and reports, and comes as a RawMessage in ``leftovers``; so do
        messages outside chunks. Chunk by chunk: a channel's spans come in log-time order where its
        chunks do. For bulk decoding (:mod:`~mimic_core.io.pbcolumns`)."""
        runs = []  # (chunk, channel, lo, hi): each channel's messages in one chunk
        for cid in channel_ids:
            ix = self.channel_index(cid)
            first = 0 if start_ns is None else int(np.searchsorted(ix.log_time, start_ns, "left"))
            last = len(ix.log_time) if end_ns is None else int(np.searchsorted(ix.log_time, end_ns, "left"))
            cuts = np.flatnonzero(np.diff(ix.chunk[first:last])) + 1 + first
            for lo, hi in zip(np.r_[first, cuts].tolist(), np.r_[cuts, last].tolist()):
                if hi > lo:
                    runs.append((int(ix.chunk[lo]), cid, lo, hi, ix))
        runs.sort(key=lambda r: r[0])  # the channels sharing a chunk one after the other: one decompression
        for c, cid, lo, hi, ix in runs:
            t = ix.log_time[lo:hi]
            off = ix.offset[lo:hi]
            data = self.chunk_data(c) if c >= 0 else None
            if data is None:
                if c >= 0 and self.chunks[c].bad:
                    continue  # reported when it was read
                left = [self.read_at(c, int(o), channel_id=cid, log_time=int(tt)) for o, tt in zip(off, t)]
                yield cid, b"", t[:0], off[:0], off[:0], [m for m in left if m is not None]
                continue
            arr = np.frombuffer(data, np.uint8)
            n = len(data)
            ok = (off >= 0) & (off + 9 + 22 <= n)
            safe = np.where(ok, off, 0)
            head = arr[safe[:, None] + np.arange(11)]  # opcode, record length, channel id
            length = head[:, 1:9].copy().view("<u8")[:, 0].astype(np.int64)
            stamp = arr[safe[:, None] + 15 + np.arange(8)].copy().view("<u8")[:, 0].astype(np.int64)
            ok &= (head[:, 0] == 0x05) & (length >= 22) & (safe + 9 + length <= n)
            ok &= (head[:, 9].astype(np.int64) | (head[:, 10].astype(np.int64) << 8)) == cid
            ok &= stamp == t
            leftovers = []
            for i in np.flatnonzero(~ok).tolist():
                m = self.read_at(c, int(off[i]), channel_id=cid, log_time=int(t[i]))
                if m is not None:
                    leftovers.append(m)
            yield cid, data, t[ok], (off + 31)[ok], (off + 9 + length)[ok], leftovers

    def iter_messages(
        self, channel_ids: Iterable[int], start_ns: int | None = None, end_ns: int | None = None, view: bool = False
    ) -> Iterator[RawMessage]:
        """Yield RawMessages of ``channel_ids`` in log-time order within [start_ns, end_ns).

        ``view``: payloads as memoryviews into the decompressed chunks (no copy; they keep a chunk alive)."""
        parts = []
        for cid in channel_ids:
            ix = self.channel_index(cid)
            lo = 0 if start_ns is None else int(np.searchsorted(ix.log_time, start_ns, "left"))
            hi = len(ix.log_time) if end_ns is None else int(np.searchsorted(ix.log_time, end_ns, "left"))
            if hi > lo:
                parts.append((ix.log_time[lo:hi], ix.chunk[lo:hi], ix.offset[lo:hi], cid))
        if not parts:
            return
        # Locations, not positions in the index: a chunk that fails its CRC while this runs is
        # dropped from the index, which would shift every later position.
        t = np.concatenate([p[0] for p in parts])
        chunks = np.concatenate([p[1] for p in parts])
        offsets = np.concatenate([p[2] for p in parts])
        owners = np.concatenate([np.full(len(p[0]), p[3]) for p in parts])
        order = np.argsort(t, kind="stable")
        # Python ints, and each chunk's records fetched once for the run of messages in it: the per-message
        # work is one record parse. Anything unexpected (a bad chunk, a record that is not the indexed
        # channel's message) goes through read_at, which recovers and reports.
        cur, data = None, None
        for c, off, cid, lt in zip(
            chunks[order].tolist(), offsets[order].tolist(), owners[order].tolist(), t[order].tolist()
        ):
            if c != cur:
                cur, data = c, (self.chunk_data(c) if c >= 0 else None)
            m = message_at(data, off, len(data), view) if data is not None else None
            if m is None or m.channel_id != cid:
                if c >= 0 and data is None and self.chunks[c].bad:
                    continue  # a bad chunk: reported once when it was read, its messages are gone
                m = self.read_at(c, off, channel_id=cid, log_time=lt, view=view)
            if m is not None:
                yield m
