"""The policy in the web UI: modes and anchors in the scene, the failure browser, "what if" with a checkpoint."""

from __future__ import annotations

import numpy as np
import pytest
from webhelpers import SPIKE

from mimic_core.expansion.errors import WindowSkipped
from mimic_viz import style
from mimic_viz.web import ServeOptions, WebApp
from mimic_viz.web.failures import FailureTable


@pytest.fixture
def policy_app(web_root, web_catalog, web_policy):
    with WebApp(web_root, ServeOptions(catalog=web_catalog, policy=web_policy, port=0)) as a:
        yield a


def test_modes_and_anchors_at_the_current_pose(policy_app):
    app = policy_app
    app.set_frame(40)  # a sample (every 4th frame)
    best = app.layers.nodes["modes/best"]
    others = app.layers.nodes["modes/others"]
    assert best.visible and others.visible
    modes = app.scene.modes(40)
    assert np.allclose(best.points[0, 0, :2], modes.paths[modes.best][0])  # from the robot ...
    assert np.allclose(modes.paths[modes.best][0], [app.scene.pose(40).x, app.scene.pose(40).y], atol=1e-6)
    assert (others.colors != np.array(style.BEST_MODE.rgb)).any(axis=-1).all()  # ... the others not green
    assert "sample log_000:40" in app.panel.info.content and "minFDE_1s" in app.panel.info.content
    app.set_frame(43)  # 0.15 s after the sample: still held
    assert app.layers.shown("modes/best")
    assert not app.layers.shown("anchors/L")  # anchors are off by default ...
    app.set_layer("anchors_L", True)
    anchors = app.layers.nodes["anchors/L"]
    assert anchors.visible and anchors.points.shape == (8 * 40, 2, 3)  # 8 anchors of 40 steps, from the robot
    assert np.allclose(anchors.points[0, 0, :2], 0.0)  # ... in the ego frame, carried by the robot's pose


def test_failure_table_sorts_and_filters(web_policy, web_root):
    from mimic_core.eval.per_sample import read_per_sample

    table = FailureTable(read_per_sample(web_policy.per_sample), ["drive/log_000.mcap"])
    worst = table.select("minFDE_1s")
    assert worst["rank"][0] == 1 and worst["frame"][0] == 120 and worst["served_log"][0] == "drive/log_000.mcap"
    values = worst["minFDE_1s"].to_numpy()
    assert (np.diff(values) <= 0).all()
    best = table.select("L2_8s", worst_first=False)
    assert (np.diff(best["L2_8s"].to_numpy()) >= 0).all()
    recovery = table.select("minFDE_1s", subset="recovery")
    assert 0 < recovery.height < worst.height and set(recovery["subset"]) == {"recovery"}
    assert table.options("subset") == ["all", "recovery", "regular"]
    assert table.select("minADE_1s", split="train").height == 0


def test_a_failure_row_jumps_to_its_frame(policy_app):
    app = policy_app
    app.open_log("short/log_001.mcap")
    browser = app.failures
    assert browser is not None and browser.buttons[0].visible
    assert browser.buttons[0].label.startswith("#1  log_000 · frame 120")
    ranked = browser.table.select("minFDE_1s").height  # the samples with a 1 s ground truth
    assert f"{ranked} of {browser.table.table.height} samples match" in browser.summary.content
    browser.open_row(0)
    assert app.log_name == "drive/log_000.mcap" and app.scene.frame_number(app.frame) == 120
    assert app.scene.sample_row(app.frame) == SPIKE
    browser.filters["subset"].value = "recovery"  # a filter change refreshes the page
    assert all("recovery" not in b.label for b in browser.buttons if b.visible)  # labels name log and frame
    assert browser.rows and {r["subset"] for r in browser.rows} == {"recovery"}


def test_what_if_shifts_the_window_and_labels_the_recovery(web_root, web_catalog):
    with WebApp(web_root, ServeOptions(catalog=web_catalog, port=0)) as app:
        app.set_frame(0)
        with pytest.raises(WindowSkipped, match="incomplete"):
            app.what_if(0.5)  # no 3 s of history before the first frame
        app.set_frame(100)
        res = app.what_if(0.5)
        pose = app.scene.pose(100)
        # the shifted current pose is left of the recorded one (alpha * the profile there), the label starts there
        shift = res.history_xy[-1] - np.array([pose.x, pose.y])
        left = np.array([-np.sin(pose.yaw), np.cos(pose.yaw)])
        assert 0.2 < float(shift @ left) < 0.5 and abs(float(shift @ [np.cos(pose.yaw), np.sin(pose.yaw)])) < 0.1
        assert np.allclose(res.label_xy[0], res.history_xy[-1])
        assert np.linalg.norm(res.label_xy[-1] - res.recorded_xy[-1]) < 0.05  # ... and leads back onto the path
        assert res.original.shape == res.perturbed.shape and res.views_rendered == 1 and res.modes is None
        assert np.abs(res.original.astype(int) - res.perturbed.astype(int)).mean() > 5  # a different view
        assert app.layers.shown("whatif/label") and app.layers.shown("whatif/history")
        assert app.whatif_panel.perturbed.visible and "--checkpoint" in app.whatif_panel.status.content
        right = app.what_if(-0.5, "raised_cosine")
        assert float((right.history_xy[-1] - np.array([pose.x, pose.y])) @ left) < -0.2
        app.set_frame(101)  # a new frame: the old window is not shown over it
        assert not app.layers.shown("whatif/label") and not app.whatif_panel.perturbed.visible


def test_what_if_runs_the_policy_on_the_shifted_history(web_root, tiny_checkpoint):
    with WebApp(web_root, ServeOptions(checkpoint=tiny_checkpoint, port=0)) as app:
        assert app.layers.nodes["anchors/L"].points.shape[0] > 0  # the checkpoint's anchors
        app.set_frame(100)
        res = app.what_if(0.4)
        assert res.views_rendered == 4  # the tiny model's history
        assert res.modes is not None and res.modes.paths.shape[1:] == (41, 2) and len(res.modes.scores) >= 1
        assert np.allclose(res.modes.paths[:, 0], res.history_xy[-1])  # drawn from the shifted pose
        assert app.layers.shown("whatif/modes")
        assert (
            "policy (" in app.whatif_panel.status.content
            and "from the recovery label" in app.whatif_panel.status.content
        )
