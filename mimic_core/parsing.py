"""Values written as text, as command-line options give them: comma-separated lists and WIDTHxHEIGHT sizes.

One parser per shape, so every option of that shape reads and fails the same
way: ``--frames 1,2,3``, ``--alpha -0.5,0.5``, ``--layers image,pose``,
``--relight none,dusk``, ``--size 480x270``. A bad value is a
:class:`~mimic_core.errors.ConfigError` that quotes it and names the option
(``what``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import TypeVar

from mimic_core.errors import ConfigError

T = TypeVar("T")

_KIND = {int: "integers", float: "numbers"}


def parse_list(
    spec: str | Iterable[str] | None, item: Callable[[str], T] = str, *, what: str = "the list"
) -> tuple[T, ...]:
    """``"1, 2,3"`` -> ``(1, 2, 3)`` with ``item=int``.

    spec: one string, or several (a repeated option), each split on commas;
    blanks around items and empty items are dropped; None gives ``()``.
    item: converts each piece (``str``, ``int``, ``float`` or any callable raising ValueError).
    """
    if spec is None:
        return ()
    texts = [spec] if isinstance(spec, str) else [str(s) for s in spec]
    pieces = [p.strip() for t in texts for p in t.split(",")]
    try:
        return tuple(item(p) for p in pieces if p)
    except ValueError:
        shown = spec if isinstance(spec, str) else ",".join(texts)
        raise ConfigError(f"{what} must be comma-separated {_KIND.get(item, 'values')}, got {shown!r}") from None


def parse_size(text: str, *, what: str = "size") -> tuple[int, int]:
    """``"480x270"`` -> ``(480, 270)`` (width, height in pixels, both >= 1)."""
    try:
        w, h = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise ConfigError(f"{what} must look like 480x270, got {text!r}") from None
    if w < 1 or h < 1:
        raise ConfigError(f"{what} must be at least 1x1 pixels, got {text!r}")
    return w, h


__all__ = ["parse_list", "parse_size"]
