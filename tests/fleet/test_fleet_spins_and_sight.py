"""A spin in place that turns out and back still reads as a spin, as long as it lasted; the audit's truth
counts a person as seen only where the camera's pixel shows them, not a wall a hand's breadth in front of
them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mimic_core.curation.motion import turn_rate
from mimic_core.fleet.audit import _unoccluded
from mimic_core.fleet.measure import PERSON_IDS
from mimic_core.semantics import CocoClass


def test_a_spin_out_and_back_does_not_cancel_in_the_turn_rate():
    # the simulator's spin: the heading turns out at -0.5 rad/s for 0.3 s and back at +0.5 rad/s
    t = np.arange(0, 3, 0.05)
    seg = np.zeros(len(t), np.int64)
    w = np.where((t >= 1.0) & (t < 1.3), -0.5, 0.0) + np.where((t >= 1.3) & (t < 1.6), 0.5, 0.0)
    yaw = np.cumsum(w * 0.05)
    r = turn_rate(t, yaw, w, seg)
    mid = (t >= 1.2) & (t < 1.4)
    assert np.all(np.abs(r[mid]) > 0.4)  # a plain mean of the signed rate is about 0 here
    assert np.sum(np.abs(r) >= 0.25) * 0.05 >= 0.5  # long enough for the tag's 0.5 s
    assert np.all(np.abs(r[t < 0.7]) < 1e-9) and np.all(np.abs(r[t > 1.9]) < 1e-9)
    # a short spin keeps its length (a mean over the window would stretch it past the tag's 0.5 s) and a
    # lone spike of the rate is no spin
    short = np.where((t >= 1.0) & (t < 1.4), 0.8, 0.0)
    r = turn_rate(t, np.cumsum(short * 0.05), short, seg)
    assert abs(np.sum(np.abs(r) >= 0.25) * 0.05 - 0.4) <= 0.1 + 1e-9  # a sample either side at most
    spike = np.where(np.isclose(t, 1.0), 1.0, 0.0)
    assert np.all(np.abs(turn_rate(t, np.zeros(len(t)), spike, seg)) < 0.25)
    # the sign follows the mean turn: a spin all one way keeps it
    r = turn_rate(t, np.cumsum(np.where((t >= 1.0) & (t < 1.6), -0.5, 0.0) * 0.05), np.minimum(w, 0) * 2, seg)
    assert np.all(r[(t >= 1.2) & (t < 1.4)] < -0.4)


class _Frames:
    def __init__(self, depth: np.ndarray, semantic: np.ndarray | None):
        self.t_ns = np.array([0], np.int64)
        self._d, self._s = depth, semantic

    def depth(self, k: int) -> np.ndarray:
        return self._d

    def semantic(self, k: int) -> np.ndarray | None:
        return self._s


def _log(depth: np.ndarray, semantic: np.ndarray | None) -> SimpleNamespace:
    chans = {"depth": SimpleNamespace(decodable=True)}
    if semantic is not None:
        chans["semantic"] = SimpleNamespace(decodable=True)
    return SimpleNamespace(role_channel=chans.get, frames=_Frames(depth, semantic))


@pytest.mark.parametrize(
    ("front_m", "label", "seen"),
    [
        (1.9, PERSON_IDS[0], True),  # the pixel shows the person's own front
        (1.7, int(CocoClass.STATIC_STRUCTURE), False),  # a facade 0.3 m in front: within the depth margin
        (0.8, PERSON_IDS[0], False),  # another person well in front
        (None, PERSON_IDS[0], True),  # no semantics: the depth rule alone
    ],
)
def test_a_person_is_seen_where_the_pixel_shows_a_person(front_m, label, seen):
    depth = np.full((4, 6), 1.9 if front_m is None else front_m, np.float32)
    semantic = None if front_m is None else np.full((4, 6), label, np.uint8)
    cam = SimpleNamespace(width=6, height=4)
    probe = (np.array([[[3.0, 2.0]]]), np.array([[2.0]]), np.array([[True]]))  # pixel, camera z 2 m, in image
    out = _unoccluded(_log(depth, semantic), np.array([0], np.int64), [probe], np.array([[True]]), cam)
    assert out.tolist() == [[seen]]
