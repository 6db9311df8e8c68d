"""`mimic export-lerobot`: help and example, a dataset written (JSON summary, the files), one-line errors.

The files themselves, and LeRobot reading them back, are tested in tests/lerobot/.
"""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run


def test_help_and_example(capsys):
    check_help_and_example(capsys, "export-lerobot")


def test_writes_a_dataset(capsys, tmp_path, cli_catalog):
    out = tmp_path / "lerobot"
    rc, stdout, err = run(capsys, "export-lerobot", cli_catalog, "--out", out, "--json")
    assert rc == 0, err
    d = json.loads(stdout)
    assert d["dataset"] == str(out) and d["episodes"] == 1 and d["corrective_episodes"] == 0
    assert d["frames"] == 80 and d["fps"] == 5 and d["video_key"] == "observation.images.front"
    assert (d["width"], d["height"]) == (64, 36) and d["bytes"] > 0
    for f in ("meta/info.json", "meta/stats.json", "meta/tasks.parquet", "meta/episodes/chunk-000/file-000.parquet"):
        assert (out / f).is_file(), f
    assert (out / "data/chunk-000/file-000.parquet").is_file()
    assert (out / "videos/observation.images.front/chunk-000/file-000.mp4").is_file()
    info = json.loads((out / "meta/info.json").read_text())
    assert info["total_frames"] == 80 and info["codebase_version"] == "v3.0"

    rc, stdout, err = run(capsys, "export-lerobot", cli_catalog, "--out", tmp_path / "b", "--camera", "front")
    assert rc == 0, err
    assert stdout.startswith(f"wrote {tmp_path / 'b'}: 1 episodes, 80 frames at 5 fps, observation.images.front")


def test_errors_are_one_line(capsys, tmp_path, cli_catalog):
    rc, _out, err = run(capsys, "export-lerobot", tmp_path / "none.parquet", "--out", tmp_path / "d")
    assert rc == 1
    assert_one_line_error(err, tmp_path / "none.parquet")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    rc, _out, err = run(capsys, "export-lerobot", cli_catalog, "--out", tmp_path / "full")
    assert rc == 1
    assert_one_line_error(err, tmp_path / "full")
    rc, _out, err = run(capsys, "export-lerobot", cli_catalog, "--out", tmp_path / "d", "--size", "big")
    assert rc == 1 and err.strip() == "error: --size big: give WIDTHxHEIGHT, e.g. 480x270", err
    rc, _out, err = run(capsys, "export-lerobot", cli_catalog, "--out", tmp_path / "d", "--expansions", tmp_path)
    assert rc == 1
    assert_one_line_error(err, tmp_path / "index.parquet")
    # --camera picks one of the log's cameras (it used to name the feature only)
    rc, _out, err = run(capsys, "export-lerobot", cli_catalog, "--out", tmp_path / "d", "--camera", "fisheye")
    assert rc == 1 and len(err.strip().splitlines()) == 1, err
    assert err.strip().endswith(": no camera 'fisheye' (cameras: front)") and ".mcap: " in err, err
    assert not (tmp_path / "d").exists()
