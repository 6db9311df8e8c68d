"""Content hashes of logs, cheap enough to key a catalog of thousands of logs.

For an indexed MCAP file the hash covers the file size, the summary section
and every chunk's CRC of its uncompressed records (so it changes whenever any
message changes) without reading the data; files without a usable summary or
without chunk CRCs are hashed in full.
"""

from __future__ import annotations

import hashlib
import os
import struct

from mimic_core.io.mcap_file import McapFile


def _full_hash(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return "sha256:" + h.hexdigest()


def content_hash(path: str | os.PathLike) -> str:
    """A stable hex digest of a log's content (see module docstring)."""
    f = McapFile(path, index_messages=False)  # the chunk index is enough: an hour's message index is not read
    try:
        chunks_ok = f.chunks and all(c.uncompressed_crc for c in f.chunks) and not f.recovered_by_scan
        if not chunks_ok:
            return _full_hash(path)
        h = hashlib.sha256()
        h.update(struct.pack("<Q", f.size))
        # The tail: summary section + footer (chunk indexes, statistics, schemas, channels).
        tail = min(f.size, 1 << 20)
        h.update(f.buf[f.size - tail :])
        for c in f.chunks:
            h.update(struct.pack("<QQI", c.offset, c.length, c.uncompressed_crc))
        return "mcap-summary:" + h.hexdigest()
    finally:
        f.close()
