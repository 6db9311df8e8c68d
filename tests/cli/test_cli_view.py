"""`mimic view`: help, a missing log, nowhere to send the recording, a saved recording."""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run, viz_helpers
from rerun.chunk import RrdReader


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "view")


def test_a_missing_log_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, out, err = run(capsys, "view", path, "--save", tmp_path / "x.rrd")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert not (tmp_path / "x.rrd").exists()


def test_no_output_is_one_error_line(capsys, cli_log):
    rc, _out, err = run(capsys, "view", cli_log)
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "--save" in lines[0], err


def test_saves_a_recording_of_the_layers_asked_for(capsys, tmp_path, cli_log, cli_catalog):
    rrd = tmp_path / "rec" / "log_000.rrd"
    rc, out, err = run(
        capsys,
        "view",
        cli_log,
        "--catalog",
        cli_catalog,
        "--layers",
        "image,pose,labels",
        "--start",
        "2",
        "--end",
        "4",
        "--save",
        rrd,
        "--json",
    )
    assert rc == 0, err
    (res,) = json.loads(out)
    assert res["log"] == "log_000.mcap" and res["path"] == str(rrd)
    assert set(res["rows"]) == {"image", "pose", "labels"}
    assert res["rows"]["image"] in (40, 41)  # 2 s at 20 Hz
    entities = {ch.entity_path for ch in RrdReader(str(rrd)).stream().collect().stream()}
    assert any("image" in e for e in entities), entities
    assert not any("depth" in e for e in entities), entities  # not asked for
    assert not list(rrd.parent.glob("*.tmp"))


def test_text_output_says_how_to_open_it(capsys, tmp_path, cli_log):
    rrd = tmp_path / "x.rrd"
    rc, out, err = run(capsys, "view", cli_log, "--layers", "pose", "--save", rrd)
    assert rc == 0, err
    assert out.strip() == f"open with: rerun {rrd}"
    assert err.startswith("log_000.mcap: pose ") and rrd.is_file()


def test_the_expansion_layer_on_request(capsys, tmp_path, cli_log):
    rrd = tmp_path / "x.rrd"
    rc, out, err = run(capsys, "view", cli_log, "--layers", "pose,expansion", "--save", rrd, "--json")
    assert rc == 0, err
    (res,) = json.loads(out)
    assert res["skipped"] == {} and res["rows"]["expansion"] >= 1  # a window fits the 16 s log
    rows = {}
    for ch in RrdReader(str(rrd)).stream().collect().stream():
        if "expansion" in ch.entity_path and not ch.is_static:
            rows[ch.entity_path] = rows.get(ch.entity_path, 0) + ch.num_rows
    assert len(rows) >= 4 and min(rows.values()) == res["rows"]["expansion"], rows  # paths and views per window


def test_predictions_without_samples_is_one_error_line(capsys, tmp_path, cli_log):
    preds = tmp_path / "PREDICTIONS.parquet"
    rc, out, err = run(capsys, "view", cli_log, "--predictions", preds, "--save", tmp_path / "x.rrd")
    assert rc == 1 and out == ""
    assert_one_line_error(err, preds)
    assert "--samples" in err and not (tmp_path / "x.rrd").exists()


def test_the_policy_layers_with_predictions(capsys, tmp_path, cli_log):
    policy, frames = viz_helpers().write_policy_files(cli_log, tmp_path / "policy")
    rrd = tmp_path / "policy.rrd"
    rc, out, err = run(
        capsys,
        "view",
        cli_log,
        "--predictions",
        policy.predictions[0],
        "--samples",
        policy.samples[0],
        "--anchors",
        policy.anchors.parent,
        "--start",
        "2",
        "--end",
        "4",
        "--save",
        rrd,
        "--json",
    )
    assert rc == 0, err
    (res,) = json.loads(out)
    # on by default with their inputs: the final modes (2 s of 5 Hz samples), the errors, the anchors; not the heads
    assert res["rows"]["modes"] == 10 and res["rows"]["errors"] > 0 and res["rows"]["anchors"] > 0
    assert "heads" not in res["rows"] and "heads" not in res["skipped"]
    entities = {ch.entity_path for ch in RrdReader(str(rrd)).stream().collect().stream()}
    assert {"/world/modes", "/camera/image/modes", "/series/errors/minADE_1s", "/world/anchors/S"} <= entities


def test_recording_the_camera_pose_and_gps_loads_no_tables_or_image_decoders(tmp_path, cli_log):
    # The command's start-up is most of its time on a short log: it loads what these layers use, not polars
    # (catalogs, policy files) or OpenCV (decoding frames), which other layers and commands import when needed.
    import subprocess
    import sys

    # The JPEGs passed through (--video jpeg) decode nothing; H.264 decodes each frame (OpenCV) to encode it.
    for video, decoders in (("jpeg", []), ("h264", ["cv2"])):
        out = tmp_path / f"{video}.rrd"
        code = (
            "import sys; from mimic_viz.cli import main; "
            f"rc = main(['view', {str(cli_log)!r}, '--save', {str(out)!r}, '--layers', 'image,pose,gps', "
            f"'--video', {video!r}]); "
            "print(rc, sorted({'polars', 'cv2', 'torch', 'scipy', 'matplotlib'} & set(sys.modules)))"
        )
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert r.stdout.split("\n")[-2] == f"0 {decoders}", r.stdout + r.stderr
        assert out.stat().st_size > 0


def test_every_camera_of_another_writers_log_is_recorded(capsys, tmp_path, ros2_two_camera_log):
    from clihelpers import _viz_module

    rrd = tmp_path / "cameras.rrd"
    rc, out, err = run(capsys, "view", ros2_two_camera_log, "--save", rrd, "--video", "jpeg", "--json")
    assert rc == 0, err
    (res,) = json.loads(out)
    assert res["rows"]["image"] == 20 and res["rows"]["cameras"] == 20  # the front's frames, the left's
    summary = _viz_module("rrd").rrd_summary(rrd)
    assert summary["/camera/image"]["rows"] == 20
    left = summary["/world/ego/cameras/left"]
    assert left["static"] and any("Pinhole" in c for c in left["columns"]), left
    assert any("Transform3D" in c for c in left["columns"]), left
    assert summary["/world/ego/cameras/left/image"]["rows"] == 20
    assert summary["/world/ego/camera"]["static"]  # the selected camera's frustum, as before
    # --camera left: the left camera is the log's camera, the front one the other
    rrd = tmp_path / "left.rrd"
    rc, out, err = run(capsys, "view", ros2_two_camera_log, "--camera", "left", "--save", rrd, "--json")
    assert rc == 0, err
    summary = _viz_module("rrd").rrd_summary(rrd)
    assert "/world/ego/cameras/front/image" in summary and "/world/ego/cameras/left" not in summary
    rc, out, err = run(capsys, "view", ros2_two_camera_log, "--camera", "rear", "--save", tmp_path / "x.rrd")
    assert rc == 1
    assert_one_line_error(err, ros2_two_camera_log)
    assert "(cameras: front, left)" in err


def test_a_single_camera_log_has_no_cameras_layer(capsys, tmp_path, cli_log):
    rc, out, err = run(capsys, "view", cli_log, "--layers", "image,cameras", "--save", tmp_path / "x.rrd", "--json")
    assert rc == 0, err
    (res,) = json.loads(out)
    assert set(res["rows"]) == {"image"} and res["skipped"]["cameras"] == "the log has one camera"
