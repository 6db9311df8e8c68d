"""Errors of the expansion package (all :class:`~mimic_core.errors.MimicError`, one-line messages)."""

from __future__ import annotations

from mimic_core.errors import MimicError


class ExpansionError(MimicError):
    """Base class of the expansion package's errors."""


class DepthError(ExpansionError):
    """No depth can be had as asked (no depth topic, unusable checkpoint, ...)."""


class WindowSkipped(ExpansionError):
    """A window is not expanded by rule (parked, corrupt heading, incomplete); ``reason`` is a short tag."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        super().__init__(f"window skipped ({reason}): {detail}")
