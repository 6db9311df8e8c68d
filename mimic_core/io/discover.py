"""Which logs a list of paths names: the one rule every command taking LOG_OR_DIR follows.

- A file named directly is taken as it is, whatever its suffix (opening it
  reports a file that is not MCAP).
- A folder gives the ``.mcap`` files in it and, with ``recursive`` (the
  default), in every folder below it, sorted by path.
- Hidden entries are skipped: names starting with ``.``, which covers the
  temporaries of unfinished atomic writes (:mod:`mimic_core.io.atomic`) and
  anything inside a hidden folder.
- Companion files (names ending in ``.companion.mcap``, what
  ``mimic export-foxglove`` writes beside a log) are not logs and are skipped
  in folders too.
- A path named twice (or reached twice, e.g. a file and its folder) is kept once,
  at its first place.
- A missing path, or a folder without logs, is a :class:`~mimic_core.errors.LogError`
  naming it; so is an empty list.

Every file that names logs (a catalog, an index, samples, errors) names each
by its **key**: its path relative to the root it was found under, with ``/``
(:func:`find_logs_keyed`). A log named directly as a file is keyed by its file
name; a fleet's ``robot1/2026-05-01/log_000.mcap`` found under the fleet's
folder keeps its folders, so same-named logs of two robots stay apart. A key
finds its log again under any root the tree was moved to
(:func:`resolve_log_keys`); the bare file names of older catalogs are keys too.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import numpy as np

from mimic_core.errors import NO_SUCH_FILE, ConfigError, LogError
from mimic_core.io.atomic import is_temp_path

LOG_SUFFIX = ".mcap"
#: a Foxglove companion of a log (mimic_core.foxglove), which a folder's logs leave out
COMPANION_SUFFIX = ".companion.mcap"


def _hidden(path: Path, root: Path) -> bool:
    rel = path.relative_to(root).parts
    return any(part.startswith(".") for part in rel) or is_temp_path(path) or path.name.endswith(COMPANION_SUFFIX)


def logs_in_folder(folder: str | os.PathLike, *, recursive: bool = True) -> list[Path]:
    """The ``.mcap`` files of one folder (and below it, with ``recursive``), sorted, hidden ones left out."""
    folder = Path(folder)
    found = folder.rglob(f"*{LOG_SUFFIX}") if recursive else folder.glob(f"*{LOG_SUFFIX}")
    return sorted(p for p in found if p.is_file() and not _hidden(p, folder))


def find_logs(paths: str | os.PathLike | Iterable[str | os.PathLike], *, recursive: bool = True) -> list[Path]:
    """The logs that ``paths`` (files and folders, or one of them) name, by the rules of the module docstring."""
    given = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else paths)]
    if not given:
        raise LogError("(no paths)", "no logs given")
    out: list[Path] = []
    seen: set[Path] = set()
    for p in given:
        if p.is_dir():
            found = logs_in_folder(p, recursive=recursive)
            if not found:
                where = "in this folder or below it" if recursive else "in this folder"
                raise LogError(p, f"no {LOG_SUFFIX} logs {where}")
        elif p.exists():
            found = [p]
        else:
            raise LogError(p, NO_SUCH_FILE)
        for q in found:
            r = q.resolve()
            if r not in seen:
                seen.add(r)
                out.append(q)
    return out


@dataclass(frozen=True)
class FoundLog:
    """A log found by :func:`find_logs_keyed`: its ``path`` (as found), ``key`` (posix path relative to
    ``root``) and ``root`` (the absolute folder it was found under)."""

    path: Path
    key: str
    root: Path


def find_logs_keyed(
    paths: str | os.PathLike | Iterable[str | os.PathLike], *, recursive: bool = True
) -> list[FoundLog]:
    """The logs of :func:`find_logs`, each with its key and root (module docstring).

    Two logs with one key (``a/log.mcap`` and ``b/log.mcap`` named as files, or two folders with the same
    relative paths) are a :class:`~mimic_core.errors.ConfigError` naming both: name their common folder.
    """
    given = [Path(p) for p in ([paths] if isinstance(paths, (str, os.PathLike)) else paths)]
    out: list[FoundLog] = []
    seen_key: dict[str, Path] = {}
    seen: set[Path] = set()
    for g in given:
        for p in find_logs([g], recursive=recursive):
            r = p.resolve()
            if r in seen:
                continue
            seen.add(r)
            # the key from the path as found under the folder (not the resolved one: a linked log keeps
            # the name it has in the folder)
            root = g.resolve() if g.is_dir() else p.absolute().parent
            key = p.relative_to(g).as_posix() if g.is_dir() else p.name
            if key in seen_key:
                raise ConfigError(
                    f"two logs have the key {key} ({seen_key[key]} and {p}); logs are keyed by their path "
                    "under the folder they were found in, so name the folder that holds both"
                )
            seen_key[key] = p
            out.append(FoundLog(p, key, root))
    return out


def key_matches(path: str | os.PathLike, key: str) -> bool:
    """Whether the log at ``path`` is the one keyed ``key``: the path ends with the key's parts."""
    want = PurePosixPath(str(key).replace("\\", "/")).parts
    have = Path(path).parts
    return len(want) <= len(have) and tuple(have[len(have) - len(want) :]) == want


def naming_log(values: Iterable[object], log: str | os.PathLike) -> np.ndarray:
    """(N,) bool: which ``log`` values of a table (keys; an older file's bare file names or stems) name the log
    at path ``log``.

    A value names it when the path ends with the value's parts (:func:`key_matches`) or the value is the
    path's stem. Give the log's whole path: with a bare file name, a fleet's keys of same-named logs
    (``robot1/d/log_000.mcap``, ``robot2/d/log_000.mcap``) all name it.
    """
    p = Path(log)
    vals = [str(v).replace("\\", "/") for v in values]
    if len(p.parts) <= 1:  # only a name known: match by file name, as before logs had keys
        return np.array([v.rsplit("/", 1)[-1] in (p.name, p.stem) for v in vals], bool)
    return np.array([key_matches(p, v) or v == p.stem for v in vals], bool)


def key_slug(key: str) -> str:
    """A log key as one file-name part without the suffix (``robot1/d/log_000.mcap`` -> ``robot1__d__log_000``;
    a file name's slug is its stem): what per-log files (caches, manifests) are named by."""
    parts = PurePosixPath(str(key).replace("\\", "/")).parts
    return "__".join([*parts[:-1], PurePosixPath(parts[-1]).stem]) if parts else ""


def resolve_log_keys(keys: Iterable[str], roots: Iterable[str | os.PathLike]) -> dict[str, Path]:
    """Log keys -> paths, under ``roots`` (folders or log files).

    A key is looked for as ``root/key`` first (the tree where it was indexed or moved whole), then among the
    logs the roots hold (:func:`find_logs`) as the longest path that ends with the key (a tree moved one
    level down, or an old catalog's bare file name). Keys not found are left out.
    """
    want = list(dict.fromkeys(str(k) for k in keys))
    root_list = [Path(r) for r in roots]
    found: dict[str, Path] = {}
    for k in want:
        for r in root_list:
            p = r / k
            if r.is_dir() and p.is_file():
                found[k] = p
                break
    rest = [k for k in want if k not in found]
    if rest:
        existing = [r for r in root_list if r.exists()]
        logs = find_logs(existing) if existing else []
        for k in rest:
            hits = [p for p in logs if key_matches(p, k)]
            if hits:
                found[k] = min(hits, key=lambda p: (len(p.parts), str(p)))
    return found


__all__ = [
    "COMPANION_SUFFIX",
    "LOG_SUFFIX",
    "FoundLog",
    "find_logs",
    "find_logs_keyed",
    "key_matches",
    "key_slug",
    "logs_in_folder",
    "naming_log",
    "resolve_log_keys",
]
