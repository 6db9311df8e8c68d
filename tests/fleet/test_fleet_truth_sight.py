"""The audit's truth counts a person as seen only where the camera's pixel shows them, not a wall a hand's
breadth in front of them."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from mimic_core.fleet.audit import _unoccluded
from mimic_core.fleet.measure import PERSON_IDS
from mimic_core.semantics import CocoClass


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
    # one probe (P = 1) of one person in one frame: pixel, camera z 2 m, in the image
    probes = (np.array([[[[3.0, 2.0]]]]), np.array([[[2.0]]]), np.array([[[True]]]))
    out = _unoccluded(_log(depth, semantic), np.array([0], np.int64), probes, np.array([[True]]), cam)
    assert out.tolist() == [[seen]]


def test_one_unhidden_probe_of_many_shows_the_person():
    """A sliver at the image's edge: of three probes, one is out of the image, one on a wall, one on the
    person."""
    depth = np.full((4, 6), 1.9, np.float32)
    semantic = np.full((4, 6), int(CocoClass.STATIC_STRUCTURE), np.uint8)
    semantic[:, 0] = PERSON_IDS[0]
    cam = SimpleNamespace(width=6, height=4)
    uv = np.array([[[[-1.0, 2.0]]], [[[3.0, 2.0]]], [[[0.4, 1.0]]]])  # (P=3, F=1, K=1, 2)
    z = np.full((3, 1, 1), 2.0)
    ok = np.array([[[False]], [[True]], [[True]]])
    log, t, seen = _log(depth, semantic), np.array([0], np.int64), np.array([[True]])
    assert _unoccluded(log, t, (uv, z, ok), seen, cam).tolist() == [[True]]
    assert _unoccluded(log, t, (uv[:2], z[:2], ok[:2]), seen, cam).tolist() == [[False]]


def test_the_probes_lie_inside_the_simulated_body():
    from mimic_core.fleet.audit import BODY_PROBES

    for o, zf in BODY_PROBES:
        torso = 0.47 <= zf <= 0.83 and abs(o) < 0.19
        head = zf > 0.83 and abs(o) < 0.11
        legs = zf < 0.47 and abs(abs(o) - 0.1) < 0.075
        assert torso or head or legs, (o, zf)
