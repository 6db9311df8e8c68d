"""Shifted poses stand on the ground under the shifted position (curbs): the audit's truth and the synthesis."""

from types import SimpleNamespace

import numpy as np

from mimic_core.expansion.audit import CONTACT_LEAD_FRAMES, shifted_contact_heights

CURB_H = 0.15


class _StepScene:
    """A sidewalk (raised CURB_H) for y < 0.25 m, the road beyond: a curb running along x."""

    def ground_height(self, x, y):
        return np.where(np.asarray(y) < 0.25, CURB_H, 0.0)


def _straight_drive(n=80, speed=1.0):
    """truth frame -> (x, y, z, yaw) along +x on the sidewalk at 20 Hz; frame times (n,) ns."""
    t = np.arange(n, dtype=np.int64) * 50_000_000
    return {k: (speed * k * 0.05, 0.0, CURB_H, 0.0) for k in range(n)}, t


def test_truth_height_is_the_ground_under_the_shifted_pose():
    truth, t = _straight_drive()
    # a window from frame 20 to 60 whose poses sit 0.5 m to the left throughout (off the curb, y = 0.5)
    wt = t[20:61:4]
    p = SimpleNamespace(t_ns=wt, lateral=np.full(len(wt), 0.5), longitudinal=np.zeros(len(wt)))
    frames = list(range(20, 61, 4))
    z = shifted_contact_heights(_StepScene(), truth, t, p, frames)
    assert sorted(z) == frames
    # the low-pass started CONTACT_LEAD_FRAMES before the first frame has settled on the road
    assert CONTACT_LEAD_FRAMES >= 10
    for k in frames:
        assert abs(z[k] - 0.0) < 1e-3


def test_truth_height_follows_the_shift_onto_and_off_the_curb():
    truth, t = _straight_drive()
    wt = t[20:61:4]
    u = np.linspace(0, 1, len(wt))
    p = SimpleNamespace(t_ns=wt, lateral=0.5 * np.sin(np.pi * u), longitudinal=np.zeros(len(wt)))
    frames = list(range(20, 61, 4))
    z = shifted_contact_heights(_StepScene(), truth, t, p, frames)
    assert abs(z[20] - CURB_H) < 1e-6  # no shift yet: the recorded height
    assert abs(z[40] - 0.0) < 1e-2  # at the peak, 0.5 m left: on the road
    lat = np.interp(t[frames], wt, p.lateral)
    ground = np.where(lat < 0.25, CURB_H, 0.0)
    # away from the ramps (the driver's low-pass), the height is the ground under the shifted centre
    settled = [i for i, k in enumerate(frames) if abs(z[k] - ground[i]) < 1e-2]
    assert len(settled) >= len(frames) - 4
