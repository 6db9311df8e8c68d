"""The audit's "seen" mask (mimic_core.expansion.seen): which pixels of a view some recorded frame saw."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from mimic_core.expansion.audit import _truth_poses
from mimic_core.expansion.seen import SeenMask
from mimic_core.geometry import SE2, SE3
from mimic_core.io import open_log
from mimic_core.sim.scene_render import SceneRenderer
from mimic_core.sim.simulate import load_scene

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


def _unseen(log, seen, renderer, scene, truth, k: int, dyaw: float) -> float:
    x, y, z, yaw = truth[k]
    T = SE3.from_se2(SE2(x, y, yaw + dyaw), z)
    _rgb, depth, _sem = renderer.render_images(scene, T, int(log.frames.t_ns[k]))
    mask = seen.seen(T, depth, k, (48, 27))
    assert mask.shape == (27, 48) and mask.dtype == bool
    return 1.0 - float(mask.mean())


def test_the_recorded_view_is_seen_and_the_view_behind_the_start_is_not(tiny_log):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(tiny_log) as log:
            truth = _truth_poses(log)
            seen = SeenMask(log, truth)
            scene = load_scene(log)
            renderer = SceneRenderer(log.camera, log.mount)
            k = len(log.frames) // 2
            # the view the robot recorded: its neighbours within 5 s saw nearly all of it
            assert _unseen(log, seen, renderer, scene, truth, k, 0.0) < 0.05
            # looking back from the first frame: every source frame looks forward, away from it
            assert _unseen(log, seen, renderer, scene, truth, 0, math.pi) > 0.3
            assert seen.sources(0)[0] == 0 and all(np.diff(seen.sources(k)) == 2)
