"""`mimic info` and `mimic view` of a LeRobot dataset folder (read without LeRobot), and their one-line errors."""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from mimic_core.errors import LogError
from mimic_core.lerobot import open_lerobot
from mimic_viz.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "viz"))
from rrd import rrd_summary  # noqa: E402 - tests/viz's reader of .rrd files

KEY = "observation.images.front"


def run(capsys, *argv) -> tuple[int, str, str]:
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def one_line(err: str, path) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: ") and "Traceback" not in err, err


def test_the_reader_gives_the_rows_and_frames(small_export):
    res, _catalog, _exp = small_export
    ds = open_lerobot(res.path)
    assert ds.fps == 5 and ds.video_keys == [KEY] and ds.episodes.height == 3
    rows = ds.rows(1)
    assert rows.height == 16 and rows["frame_index"].to_list() == list(range(16))
    frames = list(ds.images(1, KEY))
    assert [round(t, 3) for t, _ in frames] == [round(k / 5, 3) for k in range(16)]
    assert frames[0][1].shape == (36, 64, 3) and frames[0][1].dtype == np.uint8
    assert ds.tasks and all(isinstance(t, str) for t in ds.tasks)


def test_info_prints_fps_features_videos_and_episodes(capsys, small_export):
    res, _catalog, _exp = small_export
    rc, out, err = run(capsys, "info", res.path, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["format"] == "lerobot" and d["fps"] == 5 and d["total_episodes"] == 3 and d["total_frames"] == 112
    assert {f["name"] for f in d["features"]} >= {KEY, "observation.state", "action", "observation.goal"}
    assert d["videos"] == [
        {"key": KEY, "codec": "h264", "pix_fmt": "yuv420p", "width": 64, "height": 36, "fps": 5, "files": 3}
    ]
    assert [(e["index"], e["length"], e["duration_s"], e["source"]) for e in d["episodes"]] == [
        (0, 80, 16.0, "log"),
        (1, 16, 3.2, "corrective"),
        (2, 16, 3.2, "corrective"),
    ]
    rc, out, err = run(capsys, "info", res.path)
    assert rc == 0, err
    assert "3 episodes, 112 frames at 5 fps" in out and "h264 yuv420p 64x36" in out and "corrective" in out


def test_view_records_an_episode(capsys, small_export, tmp_path):
    res, _catalog, _exp = small_export
    rrd = tmp_path / "ep0.rrd"
    rc, out, err = run(capsys, "view", res.path, "--episode", "0", "--save", rrd, "--json")
    assert rc == 0, err
    (r,) = json.loads(out)
    assert r["rows"] == {KEY: 80, "state": 80, "pose": 80, "future": 80} and r["path"] == str(rrd)
    s = {k.lstrip("/"): v for k, v in rrd_summary(rrd).items()}
    assert s["camera/image"]["rows"] == 80 and s["world/ego"]["rows"] == 80 and s["world/ego/future"]["rows"] == 80
    assert s["series/state/v_mps"]["rows"] == 80 and s["world/path/odometry"]["static"]
    assert {"frame", "log_time"} <= s["camera/image"]["timelines"]
    rc, out, err = run(capsys, "view", res.path, "--save", tmp_path / "all", "--json")
    assert rc == 0, err
    assert [Path(r["path"]).name for r in json.loads(out)] == [f"episode_{e:06d}.rrd" for e in range(3)]


def test_bad_dataset_folders_are_one_line_errors(capsys, small_export, tmp_path):
    res, catalog, _exp = small_export
    empty = tmp_path / "empty"
    empty.mkdir()
    rc, _out, err = run(capsys, "info", empty)
    assert rc == 1
    one_line(err, empty)
    assert "no meta/info.json" in err

    old = tmp_path / "old"
    shutil.copytree(res.path, old)
    info = json.loads((old / "meta/info.json").read_text())
    (old / "meta/info.json").write_text(json.dumps({**info, "codebase_version": "v2.1"}))
    rc, _out, err = run(capsys, "info", old)
    assert rc == 1
    one_line(err, old / "meta/info.json")
    assert "codebase_version v2.1" in err
    (old / "meta/info.json").write_text("{not json")
    with pytest.raises(LogError, match="not JSON"):
        open_lerobot(old)

    novideo = tmp_path / "novideo"
    shutil.copytree(res.path, novideo)
    gone = novideo / f"videos/{KEY}/chunk-000/file-001.mp4"
    gone.unlink()
    for argv in (("info", novideo), ("view", novideo, "--episode", "1", "--save", tmp_path / "x.rrd")):
        rc, _out, err = run(capsys, *argv)
        assert rc == 1
        one_line(err, gone)
    rc, _out, err = run(capsys, "view", res.path, "--episode", "9", "--save", tmp_path / "y.rrd")
    assert rc == 1
    one_line(err, res.path)
    rc, _out, err = run(capsys, "view", res.path, res.path, "--save", tmp_path / "z")
    assert rc == 1
    one_line(err, res.path)
    log = catalog.parent / "log_000.mcap"
    rc, _out, err = run(capsys, "view", log, "--episode", "0", "--save", tmp_path / "w.rrd")
    assert rc == 1 and err.strip().startswith("error: --episode picks an episode of a LeRobot dataset"), err
