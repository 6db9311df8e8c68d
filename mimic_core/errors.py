"""The toolkit's exceptions and warnings.

Every error the library raises on bad input is a :class:`MimicError`; its
message is one line that names the file (or topic, offset) and the problem, so
the CLI can print it as is. Damage the library recovers from is reported as a
:class:`LogWarning` (collected on the object that met it, and also issued
through :mod:`warnings`), never silently.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy.typing as npt

#: The problem of a path that does not exist, in every message that says so (the toolkit's errors, and the OS
#: errors the command line prints: ``mimic_viz.commands._common``): one wording, the OS's own, lower-case.
NO_SUCH_FILE = "no such file or directory"


class MimicError(Exception):
    """Base class of every error the toolkit raises on bad input or use."""


class LogError(MimicError):
    """A log file cannot be read as asked. The message names the file."""

    def __init__(self, path: object, problem: str):
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class NotMcapError(LogError):
    """The file is not an MCAP file (bad magic), or is empty."""


class UnsupportedCompressionError(LogError):
    """A chunk uses a compression this reader does not know."""


class CorruptLogError(LogError):
    """The file is damaged beyond what recovery can keep."""


class NoCameraError(LogError):
    """The log has no camera image topic (or not the one asked for)."""


class FrameIndexError(MimicError, IndexError):
    """A frame number or time outside the log's camera stream."""


class ConfigError(MimicError, ValueError):
    """A configuration value is invalid; the message quotes it."""


class ShapeError(MimicError, ValueError):
    """An array has the wrong shape or dtype at a public boundary."""


class MissingDependencyError(MimicError):
    """A feature asked for needs an optional extra that is not installed; the message says which."""


class LogWarning(UserWarning):
    """Damage or oddity in a log that the reader recovered from."""


@dataclass(frozen=True)
class Issue:
    """One recovered problem, kept on the object that met it.

    ``kind`` is a short machine-readable tag (``truncated``, ``bad_chunk``,
    ``undecodable_topic``, ``default_calibration``, ``time_gap``, ...);
    ``message`` is the one-line human text.
    """

    kind: str
    message: str

    def __str__(self) -> str:  # pragma: no cover - trivial
        return self.message


def check_shape(name: str, array: object, shape: tuple[int | None, ...], dtype: npt.DTypeLike | None = None) -> None:
    """Raise :class:`ShapeError` unless ``array`` matches ``shape``.

    ``shape`` entries may be ``None`` (any size). ``dtype`` may be a numpy
    dtype kind string such as ``"f"`` (any float) or a concrete dtype.
    """
    import numpy as np

    got = tuple(getattr(array, "shape", ()))
    if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ShapeError(f"{name}: expected shape {want}, got {got}")
    if dtype is not None:
        dt = getattr(array, "dtype", None)
        if isinstance(dtype, str):
            kind = getattr(dt, "kind", None)
            if kind is None or kind not in dtype:
                raise ShapeError(f"{name}: expected dtype kind {dtype!r}, got {dt}")
        elif np.dtype(dt) != np.dtype(dtype):
            raise ShapeError(f"{name}: expected dtype {np.dtype(dtype)}, got {dt}")
