"""Errors of the training package (messages name the file and the problem, one line)."""

from __future__ import annotations

from mimic_core.errors import MimicError


class TrainError(MimicError):
    """Training, its data or its outputs cannot be used as asked."""


class CacheError(TrainError):
    """A frame cache cannot be built or read."""


class DataError(TrainError):
    """The catalog, its logs or the expansion outputs do not give usable samples."""
