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
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from mimic_core.errors import NO_SUCH_FILE, LogError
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


__all__ = ["COMPANION_SUFFIX", "LOG_SUFFIX", "find_logs", "logs_in_folder"]
