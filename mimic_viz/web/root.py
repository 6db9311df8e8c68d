"""The served root: the one folder whose logs the web UI may open.

``mimic serve LOG_OR_DIR`` serves a folder (a file serves its folder, opened
on that file). The log picker lists the ``.mcap`` files under the root
(:func:`~mimic_core.io.discover.logs_in_folder`'s rules: sorted, hidden ones
left out), and :meth:`ServedRoot.resolve` is the only way from a name a
browser sent to a file: a path that leaves the root (``..``, an absolute path
elsewhere, a symbolic link pointing out) is refused with a
:class:`RootError`, and so is anything but a log listed under it.
"""

from __future__ import annotations

import os
from pathlib import Path

from mimic_core.errors import NO_SUCH_FILE, LogError
from mimic_core.io.discover import LOG_SUFFIX, logs_in_folder


class RootError(LogError):
    """A path the web UI was asked to open is outside the served root, or not one of its logs."""


class ServedRoot:
    """The folder ``path`` (or a log file's folder) and the logs under it.

    ``initial``: the log to open first (relative name), the file given when a
    file was served, else the first log.
    """

    def __init__(self, path: str | os.PathLike):

        p = Path(path)
        if not p.exists():
            raise LogError(p, NO_SUCH_FILE)
        given_file = p.is_file()
        self.folder = (p.parent if given_file else p).resolve()
        if given_file and p.suffix != LOG_SUFFIX:
            raise LogError(p, f"not a {LOG_SUFFIX} log")
        self.logs = self.scan()
        if not self.logs:
            raise LogError(p, f"no {LOG_SUFFIX} logs in this folder or below it")
        self.initial = self.relative(p.resolve()) if given_file else self.logs[0]

    def scan(self) -> list[str]:
        """The logs under the root, as POSIX paths relative to it, sorted (read again on each call)."""
        out = []
        for f in logs_in_folder(self.folder):
            try:
                out.append(self.relative(f.resolve()))
            except RootError:
                continue  # a link inside the root that points out of it is not listed
        return out

    def relative(self, resolved: Path) -> str:
        """``resolved`` (an absolute, resolved path) relative to the root; a :class:`RootError` outside it."""
        try:
            return resolved.relative_to(self.folder).as_posix()
        except ValueError:
            raise RootError(resolved, f"outside the served folder {self.folder}") from None

    def resolve(self, name: str | os.PathLike) -> Path:
        """The file of the log ``name`` (relative to the root, or absolute inside it).

        Symbolic links are followed before the check, so a link to a file
        elsewhere is refused like ``../elsewhere.mcap``.
        """
        raw = Path(name)
        target = (raw if raw.is_absolute() else self.folder / raw).resolve()
        rel = self.relative(target)
        if rel not in self.scan():
            raise RootError(name, f"not a log under the served folder {self.folder}")
        return target


__all__ = ["RootError", "ServedRoot"]
