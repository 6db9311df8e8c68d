"""Closed-loop drives in the viewers: the failures of a run (figure and recording per failed route), the Rerun
layer ``mimic view`` adds for a saved drive, the web UI's modes, goal, route and outcome, and the commands
(``mimic closed-loop --failures``, ``mimic failures CLOSED_LOOP_DIR``).

Two small runs, shared: ``straight`` on the first two short routes of seed 0 (route 0, a crossing, is reached;
route 1, a turn, is not: it drives on into the grass), through the command with ``--failures`` and without
``--save-logs``; and an untrained tiny checkpoint on route 0 with people (six final modes per step, it leaves
the walkable ground). Both render at 64x36.
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch
from rrd import rrd_rows, rrd_summary

from mimic_core.errors import LogError
from mimic_viz import style
from mimic_viz.cli import main

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")

SIZE = "64x36"


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def straight_run(tmp_path_factory):
    """``mimic closed-loop straight --routes 2 --failures``: OUT (results, logs of failures) and the JSON printed."""
    import contextlib
    import io

    out = tmp_path_factory.mktemp("cl_straight") / "cl"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(
            [
                "closed-loop",
                "straight",
                "--routes",
                "2",
                "--seed",
                "0",
                "--size",
                SIZE,
                "--out",
                str(out),
                "--failures",
                str(out / "failures"),
                "--json",
            ]
        )
    assert rc == 0
    return out, json.loads(buf.getvalue())


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """An untrained tiny checkpoint on route 0 of seed 0, with people, its log saved: OUT."""
    from mimic_core.eval.closed_loop import evaluate
    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    d = tmp_path_factory.mktemp("cl_tiny")
    cfg = PRESETS["tiny"]
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        torch.manual_seed(0)
        policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400), load_pretrained=False).eval()
        ckpt = save_checkpoint(d / "ckpt" / "step_000001", policy, extra={"step": 1})
        doc = evaluate(ckpt, d / "cl", routes=1, seed=0, pedestrians=True, save_logs=True, size=(64, 36), threads=1)
    finally:
        torch.set_num_threads(before)
    assert doc["routes"][0]["outcome"] != "reached", doc["routes"][0]  # an untrained policy: a failure to draw
    return d / "cl"


def _png(path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, path
    return img[:, :, ::-1]


def _pixels_near(rgb: np.ndarray, color, tol: int = 40) -> int:
    return int((np.abs(rgb.astype(int) - np.array(color.rgb)) <= tol).all(axis=-1).sum())


# -- a run's failures ----------------------------------------------------------------------------------


def test_failures_are_a_figure_and_a_recording_per_failed_route_only(straight_run):
    out, printed = straight_run
    doc = json.loads((out / "results.json").read_text())
    assert [r["outcome"] for r in doc["routes"]][0] == "reached" and doc["routes"][1]["outcome"] != "reached"
    assert sorted(p.name for p in (out / "failures").iterdir()) == ["route_001.png", "route_001.rrd"]
    # --failures without --save-logs keeps the failed routes' logs only
    assert sorted(p.name for p in (out / "logs").iterdir()) == ["route_001.mcap"]
    (f,) = printed["failures"]
    assert f["route"] == 1 and f["kind"] == "turn" and f["outcome"] == doc["routes"][1]["outcome"]
    assert f["detail"].startswith(f"{f['outcome']}") and f["detail"].endswith(f"at {doc['routes'][1]['time_s']:.1f} s")
    assert f["figure"].endswith("failures/route_001.png") and f["log"].endswith("logs/route_001.mcap")


def test_the_figure_draws_the_world_the_drive_and_the_end(straight_run):
    out, _ = straight_run
    rgb = _png(out / "failures" / "route_001.png")
    h, w, _ = rgb.shape
    assert w > 800 and h > 600 and rgb.std() > 30  # not blank
    assert _pixels_near(rgb, style.BEST_MODE) > 200  # the mode followed (straight ahead, past the corner)
    assert _pixels_near(rgb, style.OUTCOME_FAILED, 25) > 100  # the outcome's marker and label
    assert _pixels_near(rgb, style.GOAL, 30) > 20  # the goal
    assert _pixels_near(rgb, style.SAFE_PATH, 30) > 50  # the safe path round the corner


def test_the_failure_recording_has_every_step_its_modes_goal_and_outcome(straight_run):
    out, _ = straight_run
    from mimic_viz.closed_loop import read_drive

    drive = read_drive(out / "logs" / "route_001.mcap")
    s = rrd_summary(out / "failures" / "route_001.rrd")
    steps = len(drive)
    assert s["/camera/image"]["rows"] == steps and s["/world/ego"]["rows"] > steps  # the frames, the 20 Hz pose
    for entity in ("/world/closed_loop/modes", "/camera/image/closed_loop/modes", "/world/closed_loop/goal"):
        assert s[entity]["rows"] == steps, entity
    assert s["/world/closed_loop/route"]["static"] and s["/world/closed_loop/safe_path"]["static"]
    ((frame, text),) = rrd_rows(out / "failures" / "route_001.rrd", "/text/closed_loop", "TextLog:text")
    assert frame == steps - 1 and text[0].startswith(f"route 001 (turn): {drive.outcome_text()}")
    labels = rrd_rows(out / "failures" / "route_001.rrd", "/world/closed_loop/modes", "LineStrips3D:labels")
    assert all(v == ["followed mode 0: 1"] for _, v in labels)  # one mode, the one followed


def test_a_trained_policys_modes_every_step_the_followed_one_distinct(tiny_run, tmp_path):
    from mimic_viz.closed_loop import read_drive
    from mimic_viz.failures import closed_loop_failures

    drive = read_drive(tiny_run / "logs" / "route_000.mcap")
    assert drive.modes[0].shape == (6, 40, 3) and drive.scene.pedestrians
    assert np.array_equal(drive.chosen, [int(np.argmax(sc)) for sc in drive.scores])
    (files,) = closed_loop_failures(tiny_run, tmp_path / "f")
    assert files.figure.name == "route_000.png" and files.recording.name == "route_000.rrd"
    rrd = files.recording
    strips = rrd_rows(rrd, "/world/closed_loop/modes", "LineStrips3D:strips")
    colors = rrd_rows(rrd, "/world/closed_loop/modes", "LineStrips3D:colors")
    labels = rrd_rows(rrd, "/world/closed_loop/modes", "LineStrips3D:labels")
    assert len(strips) == len(drive) and all(len(v) == 6 for _, v in strips)
    green = np.array(style.BEST_MODE.rgb)
    for k, ((_, c), (_, lab)) in enumerate(zip(colors, labels)):
        rgba = np.array([[(v >> 24) & 255, (v >> 16) & 255, (v >> 8) & 255] for v in c])
        assert (rgba == green).all(axis=1).sum() == 1 and (rgba[-1] == green).all()  # followed: last, on top
        assert lab[-1] == f"followed mode {drive.chosen[k]}: {drive.scores[k][drive.chosen[k]]:.3g}"
        # from the robot, in the world frame: the followed strip is the chosen mode moved by the step's pose
        first = np.asarray(strips[k][1][-1])
        assert np.allclose(first[0, :2], drive.pose[k, :2], atol=1e-4)
        assert np.allclose(first[1:, :2], drive.modes_world(k)[drive.chosen[k], 1:], atol=1e-3)
    s = rrd_summary(rrd)
    assert s["/world/closed_loop/people"]["rows"] == len(drive)
    rgb = _png(files.figure)
    assert _pixels_near(rgb, style.BEST_MODE) > 100 and _pixels_near(rgb, style.OTHER_MODES, 20) > 100


def test_failures_need_the_saved_logs(tmp_path):
    from mimic_core.eval.closed_loop import evaluate
    from mimic_viz.closed_loop import failed_routes
    from mimic_viz.failures import closed_loop_failures

    evaluate("stationary", tmp_path / "cl", routes=1, seed=0)  # stalls; no logs saved
    (f,) = failed_routes(tmp_path / "cl")
    assert f["outcome"] == "stalled" and f["log"] is None and f["text"] == "stalled at 10.0 s"
    with pytest.raises(LogError, match="no saved log of this failed route"):
        closed_loop_failures(tmp_path / "cl", tmp_path / "f")
    assert not (tmp_path / "f").exists()


# -- mimic view and mimic serve on a saved drive -----------------------------------------------------


def test_mimic_view_adds_the_closed_loop_layer(tiny_run, sim_log, tmp_path):
    from mimic_viz.rerun import Output, view_logs

    (res,) = view_logs([tiny_run / "logs" / "route_000.mcap"], Output(save=tmp_path / "cl.rrd"))
    steps = json.loads((tiny_run / "results.json").read_text())["routes"][0]["steps"]
    assert res.rows["closed_loop"] == steps and res.rows["image"] == steps
    (other,) = view_logs([sim_log], Output(save=tmp_path / "sim.rrd"))
    assert other.skipped["closed_loop"].startswith("the log is not a closed-loop drive")


def test_the_web_ui_shows_the_steps_modes_goal_route_and_outcome(tiny_run):
    from mimic_viz.closed_loop import read_drive
    from mimic_viz.web import ServeOptions, WebApp

    log = tiny_run / "logs" / "route_000.mcap"
    drive = read_drive(log)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        app = WebApp(log, ServeOptions(port=0))
    with app:
        sc = app.scene
        assert sc.closed_loop is not None and len(sc) == len(drive)
        app.set_frame(5)
        k = sc.closed_loop_step(5)
        assert k == 5
        best, others = app.layers.nodes["modes/best"], app.layers.nodes["modes/others"]
        assert app.layers.shown("modes/best") and app.layers.shown("modes/others")
        modes = sc.modes(5)
        assert modes.best == drive.chosen[k] and len(modes.scores) == 6
        assert np.allclose(best.points[:, 0, :2], sc.local(drive.modes_world(k)[drive.chosen[k]])[:-1], atol=1e-4)
        assert others.points.shape[0] == 5 * 40  # five other modes of 40 segments
        assert (others.colors != np.array(style.BEST_MODE.rgb)).any(axis=-1).all()
        goal = app.layers.nodes["goal"]
        assert app.layers.shown("goal") and np.allclose(goal.position[:2], sc.local(drive.goal_xy[k]), atol=1e-4)
        assert app.layers.shown("route") and app.layers.shown("waypoints") and app.layers.shown("end")
        info = app.panel.info.content
        assert "closed loop: route 000 (crossing" in info and drive.outcome_text() in info
        assert f"step 6 / {len(drive)}: mode {drive.chosen[k]} of 6 followed" in info and "ended here" not in info
        assert "mode followed" in app.panel.legend.content
        app.set_frame(len(sc) - 1)
        assert f"ended here: {drive.outcome_text()}" in app.panel.info.content
        app.set_layer("route", False)
        assert not app.layers.shown("route") and not app.layers.shown("end")
        panel = sc.panel_image(5)  # the camera panel draws the modes too
        assert _pixels_near(panel, style.BEST_MODE, 30) > 20


def test_the_web_ui_of_another_log_has_no_closed_loop_nodes(sim_log):
    from mimic_viz.web import ServeOptions, WebApp

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        app = WebApp(sim_log, ServeOptions(port=0))
    with app:
        assert app.scene.closed_loop is None and app.scene.route is None
        assert "route" not in app.layers.nodes and "closed loop" not in app.panel.info.content


# -- mimic failures CLOSED_LOOP_DIR --------------------------------------------------------------------


def test_mimic_failures_on_a_closed_loop_folder(capsys, straight_run, tmp_path):
    out, _ = straight_run
    rc, stdout, err = run(capsys, "failures", out)
    assert rc == 0, err
    assert "1 of 2 routes not reached" in stdout and "route_001.mcap" in stdout and not (tmp_path / "f").exists()
    rc, stdout, err = run(capsys, "failures", out, "--out", tmp_path / "f", "--json")
    assert rc == 0, err
    (row,) = json.loads(stdout)
    assert row["route"] == 1 and row["figure"].endswith("route_001.png") and row["recording"].endswith(".rrd")
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["route_001.png", "route_001.rrd"]
    rc, _out, err = run(capsys, "failures", tmp_path, "--out", tmp_path / "g")
    assert rc == 1 and err.strip().splitlines() == [
        f"error: {tmp_path}: no results.json (not a mimic closed-loop folder)"
    ]
