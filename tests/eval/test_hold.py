"""The hold rule: which sample a viewer shows at a time, and its rows for a latest-at viewer."""

import numpy as np

from mimic_core.eval.hold import HOLD_S, hold_ns, hold_rows, shown_at, shown_one

S = 1_000_000_000


def test_the_latest_sample_is_shown_for_at_most_the_hold():
    t = np.array([0, S // 5, 2 * S // 5, 2 * S])
    at = np.array([-1, 0, S // 10, S // 5, 2 * S // 5 + S // 2, 2 * S // 5 + S // 2 + 1, S, 2 * S, 3 * S])
    assert shown_at(t, at).tolist() == [-1, 0, 0, 1, 2, -1, -1, 3, -1]  # exactly HOLD_S after: still shown
    assert shown_at(t, at, hold_s=None).tolist() == [-1, 0, 0, 1, 2, 2, 2, 3, 3]  # held until the next
    assert shown_at(np.zeros(0, np.int64), at).tolist() == [-1] * len(at)
    assert shown_one(t, S // 10) == 0 and shown_one(t, 3 * S) is None and shown_one(t, 3 * S, None) == 3
    assert hold_ns() == int(HOLD_S * 1e9) == S // 2


def test_hold_rows_are_the_rule_for_a_latest_at_viewer():
    """At every time, the latest row at or before it names the sample shown_at names (-1: an empty row, none)."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        t = np.sort(rng.choice(np.arange(0, 40) * (S // 10), size=rng.integers(1, 12), replace=False)).astype(np.int64)
        end = int(t[-1] + rng.integers(1, 10) * (S // 10))
        times, which = hold_rows(t, end)
        assert (np.diff(times) > 0).all() and (times < end).all()
        q = np.r_[np.arange(0, end, S // 20), t + hold_ns(), t + hold_ns() + 1]
        q = q[q < end]
        k = np.searchsorted(times, q, "right") - 1
        latest = np.where(k >= 0, which[np.clip(k, 0, None)], -1)
        assert latest.tolist() == shown_at(t, q).tolist()


def test_hold_rows_clear_only_after_gaps():
    times, which = hold_rows(np.array([0, S // 5, 2 * S // 5, 2 * S]), end_ns=10 * S)
    assert which.tolist() == [0, 1, 2, -1, 3, -1]
    assert times.tolist() == [0, S // 5, 2 * S // 5, 2 * S // 5 + S // 2 + 1, 2 * S, 2 * S + S // 2 + 1]
    times, which = hold_rows(np.array([0]), end_ns=S // 4)  # the log ends before the modes would clear
    assert which.tolist() == [0]
    times, which = hold_rows(np.array([0, S // 2 + 1]), end_ns=S)  # the next comes just as the hold ends
    assert which.tolist() == [0, 1]
