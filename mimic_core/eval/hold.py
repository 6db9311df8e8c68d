"""Which sample's prediction a viewer shows at a time: the hold rule every viewer draws by.

A sample (a prediction, a catalog row, a closed-loop step) is shown from its
time until the next sample, for at most :data:`HOLD_S`: at time ``t`` the
latest sample at or before ``t``, when it is no more than ``HOLD_S`` older
(``t - t_sample <= HOLD_S``), else none. So a stale prediction is not drawn
where the robot no longer is, after a gap where curation dropped samples.

:func:`shown_at` is the rule; :func:`hold_rows` writes it as rows for a
viewer that draws an entity's latest row at or before the time (Rerun's
latest-at). The Rerun recordings, the web UI and the Foxglove companion use
both, so they show the same sample at the same time.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

#: how long a sample stays shown when no next sample follows sooner, s (inclusive: shown at exactly HOLD_S)
HOLD_S = 0.5


def hold_ns(hold_s: float | None = HOLD_S) -> int:
    """``hold_s`` in integer nanoseconds (the largest int64 for None: held until the next sample)."""
    return np.iinfo(np.int64).max if hold_s is None else int(round(float(hold_s) * 1e9))


def shown_at(sample_t_ns: npt.ArrayLike, t_ns: npt.ArrayLike, hold_s: float | None = HOLD_S) -> np.ndarray:
    """(F,) int64: the index of the sample shown at each of the times ``t_ns`` (F,), -1 where none.

    ``sample_t_ns``: (S,) sorted sample times. The latest sample at or before each time, no more than
    ``hold_s`` earlier (None: however much earlier)."""
    sample_t = np.asarray(sample_t_ns, np.int64)
    t = np.atleast_1d(np.asarray(t_ns, np.int64))
    if not len(sample_t):
        return np.full(len(t), -1, np.int64)
    j = np.searchsorted(sample_t, t, "right") - 1
    ok = j >= 0
    if hold_s is not None:
        ok &= t - sample_t[np.clip(j, 0, None)] <= hold_ns(hold_s)
    return np.where(ok, j, -1).astype(np.int64)


def shown_one(sample_t_ns: npt.ArrayLike, t_ns: int, hold_s: float | None = HOLD_S) -> int | None:
    """:func:`shown_at` of one time: the sample's index, or None."""
    j = int(shown_at(sample_t_ns, np.array([int(t_ns)], np.int64), hold_s)[0])
    return None if j < 0 else j


def hold_rows(sample_t_ns: npt.ArrayLike, end_ns: int, hold_s: float = HOLD_S) -> tuple[np.ndarray, np.ndarray]:
    """:func:`shown_at` as the rows of a latest-at entity: (times (R,) int64, sample index (R,) int64, -1 for an
    empty row that clears it).

    ``sample_t_ns``: (S,) sorted sample times; ``end_ns``: the end of the range drawn (exclusive). After a
    sample comes an empty row at the first instant past its hold (t + hold + 1 ns) when no next sample
    comes sooner and that instant is before ``end_ns``.
    """
    t = np.asarray(sample_t_ns, np.int64)
    clear_t = t + hold_ns(hold_s) + 1
    nxt = np.r_[t[1:], np.iinfo(np.int64).max]
    clear = (nxt > clear_t) & (clear_t < int(end_ns))
    times = np.r_[t, clear_t[clear]]
    which = np.r_[np.arange(len(t)), np.full(int(clear.sum()), -1)]
    order = np.argsort(times, kind="stable")
    return times[order], which[order]


__all__ = ["HOLD_S", "hold_ns", "hold_rows", "shown_at", "shown_one"]
