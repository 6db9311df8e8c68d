"""The goal what-if of `mimic serve`: the goal dragged in 3-D, the policy asked again with it (no browser)."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from mimic_core.eval.probe import ProbeError, ProbeFrameError, frame_inputs, run_goals
from mimic_viz import style
from mimic_viz.web import ServeOptions, WebApp

FRAME = 100  # 5 s into drive/log_000.mcap (20 Hz): a catalog sample with history to spare


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture
def goal_app(web_root, web_catalog, tiny_checkpoint):
    with WebApp(web_root, ServeOptions(catalog=web_catalog, checkpoint=tiny_checkpoint, port=0)) as a:
        a.set_frame(FRAME)
        yield a


def _beside(app, metres: float, side: float) -> np.ndarray:
    """A point ``metres`` to the robot's left (side=+1) or right (side=-1), local frame."""
    p = app.scene.pose(app.frame)
    return np.array([p.x - side * metres * math.sin(p.yaw), p.y + side * metres * math.cos(p.yaw)])


def test_a_dragged_goal_is_the_model_input_and_its_modes_are_drawn(goal_app):
    app = goal_app
    left = app.what_if_goal(*_beside(app, 6.0, +1))
    assert app.last_goal_whatif is left and left.frame == app.scene.frame_number(FRAME)
    assert left.distance_m == pytest.approx(6.0, abs=1e-3)
    assert left.bearing_deg == pytest.approx(90.0, abs=2.0)  # + = left, in the model's ego frame
    m = left.modes
    assert m.paths.shape[1:] == (41, 2) and left.ego_modes.shape == (len(m.scores), 40, 3)
    pose = app.scene.pose(FRAME)
    assert np.allclose(m.paths[:, 0], [pose.x, pose.y], atol=1e-6)  # drawn from the robot
    assert m.best == int(np.argmax(m.scores))
    # drawn: the best mode in green over the gizmo's goal, the status line says what was asked
    panel = app.whatif_panel
    assert panel.goal_shown() and panel.drag_goal.value
    best = panel._goal_nodes["best"]
    assert np.allclose(best.points[0, 0, :2], m.paths[m.best][0])
    assert tuple(np.asarray(best.colors).reshape(-1, 3)[0]) == style.BEST_MODE.rgb
    assert np.allclose(panel._gizmo.position[:2], left.goal_xy)
    assert "goal 6.0 m at bearing +90" in panel.goal_status.content

    # the same answer as the probe's on the frame's recorded inputs with that goal
    runner = app.runner
    inputs = frame_inputs(
        app.log.path,
        left.frame,
        history=runner.history,
        image_size=runner.config.image_size,
        catalog_rows=app.scene.excerpt.catalog,
    )
    trajs, scores = run_goals(runner.policy, inputs, left.goal[None])
    np.testing.assert_allclose(left.ego_modes, trajs[0], atol=1e-5)
    np.testing.assert_allclose(left.modes.scores, scores[0], atol=1e-6)

    right = app.what_if_goal(*_beside(app, 6.0, -1))
    assert right.bearing_deg == pytest.approx(-90.0, abs=2.0)
    assert np.abs(right.ego_modes - left.ego_modes).max() > 1e-6  # the goal reaches the modes

    app.set_frame(FRAME + 1)  # a new frame: the old answer is not drawn over it, the gizmo waits at its goal
    assert not panel.goal_shown() and app.last_goal_whatif is None
    assert np.allclose(panel._gizmo.position[:2], app.scene.goal(FRAME + 1))


def test_the_gizmo_starts_on_the_catalog_goal_and_a_drop_asks_the_policy(goal_app):
    app = goal_app
    panel = app.whatif_panel
    panel.drag_goal.value = True  # the checkbox (its callback runs at once): the gizmo, and the policy asked
    goal = app.scene.goal(FRAME)
    assert goal is not None and np.allclose(panel._gizmo.position[:2], goal)
    assert app.last_goal_whatif is not None and np.allclose(app.last_goal_whatif.goal_xy, goal)
    # a drag ends: the gizmo's callback asks with where it was dropped
    dropped = _beside(app, 4.0, +1)
    event = SimpleNamespace(phase="end", target=SimpleNamespace(position=np.array([*dropped, 0.2])))
    for cb in panel._gizmo._impl_aux.update_cb:
        cb(event)
    assert np.allclose(app.last_goal_whatif.goal_xy, dropped) and panel.goal_shown()
    # while dragging nothing is asked (only at the drop)
    before = app.last_goal_whatif
    for cb in panel._gizmo._impl_aux.update_cb:
        cb(SimpleNamespace(phase="update", target=SimpleNamespace(position=np.zeros(3))))
    assert app.last_goal_whatif is before
    panel.drag_goal.value = False
    assert panel._gizmo is None and not panel.goal_shown() and panel.goal_status.content == ""


def test_a_new_log_brings_the_gizmo_back(goal_app):
    app = goal_app
    app.whatif_panel.drag_goal.value = True
    app.open_log("short/log_001.mcap")
    assert app.whatif_panel._gizmo is not None and not app.whatif_panel.goal_shown()
    app.set_frame(40)
    assert app.what_if_goal(*_beside(app, 5.0, +1)).modes is not None


def test_problems_are_said_in_the_status_line(web_root, goal_app):
    app = goal_app
    app.set_frame(3)  # 0.15 s into the log: less history than the model's 0.6 s
    with pytest.raises(ProbeFrameError, match="frame 3 has 0.15 s of history"):
        app.what_if_goal(1.0, 0.0)
    assert app.whatif_panel.ask_goal(1.0, 0.0) is None
    assert "of history" in app.whatif_panel.goal_status.content and not app.whatif_panel.goal_shown()
    with WebApp(web_root, ServeOptions(port=0)) as bare:  # no --checkpoint
        bare.set_frame(FRAME)
        with pytest.raises(ProbeError, match="--checkpoint"):
            bare.what_if_goal(1.0, 0.0)
        bare.whatif_panel.drag_goal.value = True
        assert "--checkpoint" in bare.whatif_panel.goal_status.content and bare.whatif_panel._gizmo is None
