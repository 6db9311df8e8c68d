"""Outputs written atomically: to a temporary file beside the target, renamed onto it when complete.

An interrupted or failing write never leaves a half-written file under the
target's name: the temporary file is removed on failure, and the rename
(:func:`os.replace`) is atomic on one filesystem. Temporary files are hidden
(``.tmp-<random>-<name>``), keep the target's suffix (so writers that pick
the format from it, such as matplotlib or OpenCV, still do), and are never
mistaken for logs by :func:`~mimic_core.io.discover.find_logs`.

Usage::

    with atomic_write(out) as tmp:      # tmp: a Path that does not exist yet
        df.write_parquet(tmp)           # on a clean exit tmp becomes out

A writer that stays open across calls (:class:`~mimic_core.io.writer.LogWriter`)
holds an :class:`AtomicPath` and calls :meth:`~AtomicPath.commit` or
:meth:`~AtomicPath.discard` itself.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path

TEMP_PREFIX = ".tmp-"


def temp_path_for(path: str | os.PathLike) -> Path:
    """A fresh hidden temporary name in ``path``'s folder, ending in ``path``'s name."""
    path = Path(path)
    return path.with_name(f"{TEMP_PREFIX}{secrets.token_hex(4)}-{path.name}")


def is_temp_path(path: str | os.PathLike) -> bool:
    """Whether ``path`` is one of this module's temporary files (an interrupted write leaves one)."""
    return Path(path).name.startswith(TEMP_PREFIX)


class AtomicPath:
    """The temporary file of one atomic write of ``path``; a context manager yielding :attr:`tmp`.

    The target's folder is created. ``commit()`` moves ``tmp`` onto ``path``;
    ``discard()`` removes ``tmp``; leaving the ``with`` block commits on a
    clean exit and discards on an exception (which propagates).
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.tmp = temp_path_for(self.path)
        self._done = False

    def commit(self) -> Path:
        """Move the finished temporary file onto the target; returns the target."""
        if not self._done:
            self._done = True
            os.replace(self.tmp, self.path)
        return self.path

    def discard(self) -> None:
        """Remove the temporary file (if the writer made it)."""
        if not self._done:
            self._done = True
            self.tmp.unlink(missing_ok=True)

    def __enter__(self) -> Path:
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()


def atomic_write(path: str | os.PathLike) -> AtomicPath:
    """``with atomic_write(out) as tmp: <write tmp>``: ``out`` appears complete or not at all."""
    return AtomicPath(path)


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; returns the path."""
    with atomic_write(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


__all__ = ["TEMP_PREFIX", "AtomicPath", "atomic_write", "atomic_write_text", "is_temp_path", "temp_path_for"]
