"""`mimic simulate`: help, a bad output folder, logs written and skipped when complete."""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run

from mimic_core.io import open_log


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "simulate")


def test_an_output_folder_that_is_a_file_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "taken"
    path.write_text("a file, not a folder")
    rc, _out, err = run(capsys, "simulate", path, "--seconds", "0.5")
    assert rc == 1
    assert_one_line_error(err, path)
    assert path.read_text() == "a file, not a folder"


def test_a_bad_setting_is_one_error_line_quoting_it(capsys, tmp_path):
    rc, _out, err = run(capsys, "simulate", tmp_path / "x", "--seconds", "0.5", "--lighting", "foggy")
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "'foggy'" in lines[0], err
    assert not (tmp_path / "x" / "log_000.mcap").exists()


def test_writes_logs_then_skips_them_when_complete(capsys, tmp_path):
    out = tmp_path / "sim"
    args = ("simulate", out, "--logs", "2", "--seconds", "0.5", "--size", "48x27", "--seed", "3", "--json")
    rc, stdout, err = run(capsys, *args)
    assert rc == 0, err
    made = json.loads(stdout)["logs"]
    assert [m["path"] for m in made] == [str(out / "log_000.mcap"), str(out / "log_001.mcap")]
    assert all(m["frames"] == 10 and m["skipped"] is False for m in made)
    for m in made:
        with open_log(m["path"]) as log:
            assert log.camera.width == 48 and log.camera.height == 27
            assert len(log.frames) == 10 and log.frames.image(0).shape == (27, 48, 3)
            assert {"camera", "calibration", "depth", "semantic", "odometry", "gps"} <= set(log.roles)
            assert {"/sim/truth", "/sim/scene"} <= {c.topic for c in log.channels}
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("*.mcap")}
    assert not list(out.glob("*.tmp"))

    rc, stdout, err = run(capsys, *args)
    assert rc == 0, err
    assert all(m["skipped"] is True for m in json.loads(stdout)["logs"])
    assert {p: p.stat().st_mtime_ns for p in out.glob("*.mcap")} == stamps  # not rewritten

    # the human output says the same, one line per log
    rc, stdout, _err = run(capsys, *args[:-1])
    assert rc == 0 and stdout.strip().splitlines()[-2:] == [
        f"{out / 'log_000.mcap'}: already complete, skipped",
        f"{out / 'log_001.mcap'}: already complete, skipped",
    ]


def test_ros2_encoding_without_depth(capsys, tmp_path):
    rc, stdout, err = run(
        capsys, "simulate", tmp_path, "--seconds", "0.5", "--size", "32x18", "--encoding", "ros2", "--no-depth"
    )
    assert rc == 0, err
    assert stdout.strip().endswith(f"{tmp_path / 'log_000.mcap'}: 10 frames written")
    with open_log(tmp_path / "log_000.mcap") as log:
        assert log.roles["camera"] == "/camera/front/image/compressed" and log.roles["odometry"] == "/odom"
        assert "depth" not in log.roles and "semantic" not in log.roles


def test_cameras_writes_each_camera(capsys, tmp_path):
    args = ["simulate", tmp_path, "--seconds", "0.5", "--size", "32x18", "--no-depth", "--camera-hz", "5"]
    rc, _out, err = run(capsys, *args, "--cameras", "front,rear,left")
    assert rc == 0, err
    with open_log(tmp_path / "log_000.mcap") as log:
        assert [c.name for c in log.cameras] == ["front", "left", "rear"]
        assert [len(log.frames_of(c.name)) for c in log.cameras] == [3, 3, 3]
        assert log.roles["camera"] == "/camera/front/image" and log.roles["camera:rear"] == "/camera/rear/image"
    rc, _out, err = run(capsys, *args, "--cameras", "left,right")
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: cameras: ") and "'left,right'" in lines[0], err
