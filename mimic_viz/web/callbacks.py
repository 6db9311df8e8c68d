"""What a GUI callback does when its browser leaves: the session's closed error and the wrapper every
panel's callbacks are registered through."""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable
from typing import Any

from mimic_core.errors import MimicError


class SessionClosed(MimicError):
    """The session was closed (its client left): nothing more is shown in it."""


def when_open(callback: Callable[[Any], None]) -> Callable[[Any], None]:
    """A GUI callback that ends quietly where its session closed under it (the browser left while the
    callback ran): viser would print the :class:`SessionClosed` as a failed task on the terminal."""

    @functools.wraps(callback)
    def run(event: Any) -> None:
        with contextlib.suppress(SessionClosed):
            callback(event)

    return run


__all__ = ["SessionClosed", "when_open"]
