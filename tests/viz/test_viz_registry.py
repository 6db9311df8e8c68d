"""The layer registry: one record per layer is all a layer needs, and the records agree with what is logged."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
from rrd import rrd_summary
from vizhelpers import make_catalog, write_policy_files

from mimic_viz.rerun import blueprint, entities, registry
from mimic_viz.rerun.registry import COLUMNS, LAYERS, VIEW_KINDS, Layer, View
from mimic_viz.rerun.timeline import time_columns

pytestmark = pytest.mark.filterwarnings("ignore::mimic_core.errors.LogWarning")


def _under(path: str, origin: str) -> bool:
    return path == origin or path.startswith(origin.rstrip("/") + "/")


def _blueprint_views(node) -> list:
    """Every view in a blueprint (or container), depth first."""
    if isinstance(node, rrb.Blueprint):
        return _blueprint_views(node.root_container)
    if isinstance(node, rrb.Container):
        return [v for child in node.contents for v in _blueprint_views(child)]
    return [node]


@pytest.fixture(scope="module")
def drive_log(tmp_path_factory):
    """16 s, 96x54, a clean drive: long enough for the expansion's windows (3 s history + 8 s future)."""
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    q = QuirkConfig.clean()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate_log(
            tmp_path_factory.mktemp("registry") / "drive.mcap",
            SimConfig(seconds=16.0, seed=2, width=96, height=54, quirks=q),
        ).path


@pytest.fixture(scope="module")
def cameras_log(tmp_path_factory):
    """2 s, 64x36, a front and a left camera at 5 Hz (the cameras layer draws only logs of several cameras)."""
    from mimic_core.sim.simulate import SimConfig, simulate_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate_log(
            tmp_path_factory.mktemp("registry_cameras") / "cameras.mcap",
            SimConfig(seconds=2.0, seed=3, width=64, height=36, camera_hz=5, cameras=("front", "left")),
        ).path


@pytest.fixture(scope="module")
def closed_loop_log(tmp_path_factory):
    """A saved closed-loop drive (the closed_loop layer draws only these): straight ahead past a turn, with people."""
    from mimic_core.eval.closed_loop import RobotCamera, make_policy, make_route, run_route
    from mimic_core.eval.closed_loop.logs import RouteLog
    from mimic_core.eval.closed_loop.pedestrians import add_pedestrians

    route = make_route(0, 1, "short")
    add_pedestrians(route, 0)
    path = tmp_path_factory.mktemp("registry_closed_loop") / "route_001.mcap"
    run_route(make_policy("straight"), route, camera=RobotCamera((64, 36)), log=RouteLog(path))
    return path


# -- the records agree with each other and with the blueprint --------------------------------------


def test_every_logger_resolves_to_its_log_function():
    for name, layer in LAYERS.items():
        fn = layer.log_function()
        assert fn.__name__ == f"log_{name}", layer.logger
        assert list(inspect.signature(fn).parameters)[:3] == ["rec", "excerpt", "opts"], layer.logger


def test_every_entity_is_shown_by_one_of_its_layers_views():
    for name, layer in LAYERS.items():
        assert layer.views and layer.entities, name
        assert len(set(layer.entities)) == len(layer.entities), name
        for path in layer.entities:
            assert any(_under(path, v.origin) for v in layer.views), f"{name}: {path} is in none of its views"


def test_views_are_placed_once_and_every_view_is_used():
    declared = {n: v for n, v in vars(registry).items() if isinstance(v, View)}
    used = {v for layer in LAYERS.values() for v in layer.views}
    assert used == set(declared.values()), "a View constant no layer names, or a view declared inline"
    places = [(v.column, v.row, v.position) for v in used]
    assert len(places) == len(set(places)), "two views in the same place"
    for v in used:
        assert v.kind in VIEW_KINDS and v.kind in blueprint.VIEW_CLASSES, v
        assert v.column in COLUMNS and v.column in blueprint.COLUMN_SHARES, v
        same_row = [w for w in used if (w.column, w.row) == (v.column, v.row)]
        assert len({w.tabs for w in same_row}) == 1, f"row {v.column}/{v.row} mixes tabs and side by side"


def test_blueprint_shows_exactly_the_views_of_its_layers():
    for name, layer in LAYERS.items():
        shown = {(type(v).__name__, v.name, str(v.origin)) for v in _blueprint_views(blueprint.make_blueprint([name]))}
        want = {(type(blueprint.make_view(v)).__name__, v.title, v.origin) for v in layer.views}
        assert shown == want, name
    everything = _blueprint_views(blueprint.make_blueprint(list(LAYERS)))
    assert len(everything) == len(registry.views_of(LAYERS))


def test_help_lists_every_layer_from_its_record():
    from mimic_viz.rerun.registry import layers_help

    text = layers_help()
    for name, layer in LAYERS.items():
        assert f"{name} ({layer.default_label}): {layer.help}" in text
    assert "modes (default with --predictions)" in text and "heads (opt-in)" in text
    assert "errors (default with --predictions or --per-sample)" in text


@pytest.mark.parametrize("argv", [["--help"], ["view", "--help"]])
def test_cli_help_does_not_import_rerun(argv):
    code = (
        "import json, sys; from mimic_viz.cli import main; rc = main(sys.argv[1:]); "
        "print(json.dumps({'rc': rc, 'modules': sorted(sys.modules)}), file=sys.stderr)"
    )
    r = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=60)
    report = json.loads(r.stderr.strip().splitlines()[-1])
    assert report["rc"] == 0, r.stderr
    rerun = [m for m in report["modules"] if m == "rerun" or m.startswith("rerun.")]
    assert not rerun, f"mimic {' '.join(argv)} imported {rerun[:5]}"
    assert "mimic_viz.rerun.registry" in report["modules"]  # the help was built from the records
    if argv[0] == "view":
        assert "expansion (opt-in)" in r.stdout.replace("\n", " ")


# -- what is logged is what is declared -----------------------------------------------------------


def test_each_layer_logs_its_declared_entities_and_no_others(drive_log, closed_loop_log, cameras_log, tmp_path):
    from mimic_viz.rerun import Output, view_logs

    catalog = make_catalog(drive_log)
    policy, _ = write_policy_files(drive_log, tmp_path / "policy")
    logged: set[str] = set()
    own = {"closed_loop": closed_loop_log, "cameras": cameras_log}  # layers that draw only such logs
    for name, layer in LAYERS.items():
        log = own.get(name, drive_log)
        (res,) = view_logs([log], Output(save=tmp_path / f"{name}.rrd"), layers=name, catalog=catalog, policy=policy)
        assert res.rows.get(name, 0) > 0, f"{name}: {res.skipped}"
        paths = {p.lstrip("/") for p in rrd_summary(res.path) if not p.startswith("/__")}
        if name == "cameras":  # one subtree per camera, named by the log: world/ego/cameras/left, .../left/image
            assert paths == {f"{entities.EGO_CAMERAS}/left", f"{entities.EGO_CAMERAS}/left/image"}, paths
            paths = {entities.EGO_CAMERAS}
        assert paths <= set(layer.entities), f"{name} logs undeclared {sorted(paths - set(layer.entities))}"
        logged |= paths
    declared = {p for layer in LAYERS.values() for p in layer.entities}
    assert logged == declared, f"declared but never logged: {sorted(declared - logged)}"


def test_a_layer_skipped_says_which_need_is_missing(tmp_path):
    from mimic_core.io import open_log
    from mimic_core.io.synthetic import write_synthetic_log
    from mimic_viz.excerpt import LogExcerpt

    path = tmp_path / "plain.mcap"
    write_synthetic_log(path, seconds=1.0, width=64, height=36)
    with open_log(path) as log:
        use, skipped = registry.available_layers(LogExcerpt(log), list(LAYERS))
    assert skipped["goal"] == "no --catalog given"
    assert skipped["labels"] == "no --catalog given and the log has no /sim/truth"
    assert set(use) | set(skipped) == set(LAYERS) and not set(use) & set(skipped)


# -- adding a layer: one record and one function -----------------------------------------------------

PROBE_PATH = "world/probe"
PROBE_VIEW = View("Probe: distance driven (m)", "time_series", "probe", "right", 4)


def log_probe(rec, excerpt, opts) -> int:
    """A layer that is not in the project: the distance driven, in 3-D and as a series."""
    tr = excerpt.trajectory
    idx = excerpt.trajectory_rows
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(tr.x[idx]), np.diff(tr.y[idx])))])
    cols = time_columns(excerpt, tr.t_ns[idx])
    rec.send_columns(
        PROBE_PATH,
        indexes=cols,
        columns=rr.Points3D.columns(positions=np.column_stack([tr.x[idx], tr.y[idx], dist * 0.01])),
    )
    rec.send_columns("probe/distance", indexes=cols, columns=rr.Scalars.columns(scalars=dist))
    return len(idx)


def test_a_new_layer_is_one_record_and_one_function(monkeypatch, sim_log, tmp_path):
    from mimic_viz.rerun import Output, parse_layers, view_logs
    from mimic_viz.rerun.registry import layers_help

    probe = Layer(
        "probe",
        "distance driven so far",
        False,
        (registry.TRAJECTORY,),
        f"{__name__}:log_probe",
        (PROBE_PATH, "probe/distance"),
        (registry.WORLD_VIEW, PROBE_VIEW),
    )
    monkeypatch.setitem(LAYERS, "probe", probe)

    assert "probe (opt-in): distance driven so far" in layers_help()
    assert "probe" in parse_layers("all") and "probe" not in parse_layers(None)
    (res,) = view_logs([sim_log], Output(save=tmp_path / "probe.rrd"), layers="pose,probe")
    assert res.rows["probe"] == res.rows["pose"] > 0
    s = rrd_summary(res.path)
    assert s[f"/{PROBE_PATH}"]["rows"] == res.rows["probe"] and s["/probe/distance"]["rows"] == res.rows["probe"]
    titles = [v.name for v in _blueprint_views(blueprint.make_blueprint(["pose", "probe"]))]
    assert titles == [registry.WORLD_VIEW.title, PROBE_VIEW.title]
    with pytest.raises(dataclasses.FrozenInstanceError):
        probe.name = "other"  # records are values: a layer is changed by editing its one record


def test_each_other_camera_gets_a_view_beside_the_selected_ones():
    layers = ["image", "pose", "cameras"]
    shown = {
        (v.name, str(v.origin)) for v in _blueprint_views(blueprint.make_blueprint(layers, cameras=["left", "rear"]))
    }
    assert {
        ("Camera (fisheye)", "camera/image"),
        ("Camera left", "world/ego/cameras/left"),
        ("Camera rear", "world/ego/cameras/rear"),
        ("Cameras on the robot", "world/ego/cameras"),
    } <= {(name, origin.lstrip("/")) for name, origin in shown}
    regions = blueprint.view_regions(layers, cameras=["left", "rear"])
    row = [regions[t] for t in ("Camera (fisheye)", "Camera left", "Camera rear")]
    assert [r[1] for r in row] == [0.0, 0.0, 0.0] and row[0][2] == row[1][0] and row[1][2] == row[2][0]
    # without the cameras layer the names add nothing
    assert len(_blueprint_views(blueprint.make_blueprint(["image"], cameras=["left"]))) == 1
    # the cameras' 3-D view has its own eye, outside the frustums (Rerun's own framing put it among them)
    (on_robot,) = [
        v
        for v in _blueprint_views(blueprint.make_blueprint(layers, cameras=["left"]))
        if v.name == "Cameras on the robot"
    ]
    eye = on_robot.properties["EyeControls3D"]
    position, target = registry.CAMERAS_VIEW.eye
    assert eye.position.as_arrow_array().to_pylist() == [pytest.approx(list(position))]
    assert eye.look_target.as_arrow_array().to_pylist() == [pytest.approx(list(target))]
    assert math.dist(position, target) > 2.0


def test_a_saved_and_spawned_recording_opens_a_viewer_on_the_finished_file(tmp_path, monkeypatch):
    """``--save`` with ``--spawn`` (mimic view of logs or of a LeRobot dataset): the .rrd is written whole
    first, then a viewer is started on it; a recording saved only starts none."""
    from mimic_viz.rerun import recording

    opened = []
    monkeypatch.setattr(recording, "_rerun_executable", lambda: "rerun")
    monkeypatch.setattr(
        recording.subprocess, "Popen", lambda args, **kw: opened.append((args, (tmp_path / args[1]).is_file()))
    )
    for name, spawn in (("shown.rrd", True), ("saved.rrd", False)):
        with recording.recording_stream(name, tmp_path / name, None, spawn) as rec:
            rec.log("x", rr.Points3D([[0.0, 0.0, 0.0]]))
        assert (tmp_path / name).stat().st_size > 0
    assert opened == [(["rerun", str(tmp_path / "shown.rrd")], True)]
