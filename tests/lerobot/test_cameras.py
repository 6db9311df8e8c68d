"""Several cameras in a LeRobot export (``--camera``, ``--cameras``): the 4-camera simulated log exported with
every camera, each camera's video against its own log frames and not the others', the extra per-camera
columns, the frames of a camera with no frame near (repeated and counted), a camera the log lacks as one line,
``mimic info`` / ``mimic view`` of the export, and a two-camera export read back with LeRobot 0.4.4 itself."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import polars as pl
import pytest
from lrhelpers import IMAGE_TOLERANCE, data_rows, episodes, mean_abs_diff

from mimic_core.errors import ConfigError
from mimic_core.lerobot import export_lerobot, open_lerobot
from mimic_core.lerobot.video import decode_video
from mimic_viz.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "viz"))
from rrd import rrd_summary  # noqa: E402 - tests/viz's reader of .rrd files

CAMERAS = ["front", "left", "right", "rear"]
READER = os.path.join(os.path.dirname(__file__), "read_with_lerobot.py")


def key(c: str) -> str:
    return f"observation.images.{c}"


@pytest.fixture(scope="module")
def cameras_catalog(sim_cameras_log, tmp_path_factory):
    """The 4-camera log curated (20 rows at 5 Hz, none kept: 4 s is shorter than a window)."""
    from mimic_core.curation import curate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate([sim_cameras_log], tmp_path_factory.mktemp("lerobot_cameras") / "catalog.parquet")
    assert res.rows == 20 and not res.failed, res
    return res.catalog


@pytest.fixture(scope="module")
def all_cameras(cameras_catalog):
    res = export_lerobot(cameras_catalog, cameras_catalog.parent / "all", cameras="all")
    return res, cameras_catalog


def log_frames(log_path: Path, camera: str, frames) -> np.ndarray:
    from mimic_core.io import open_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(log_path) as log:
            fr = log.frames_of(camera)
            return np.stack([fr.image(int(k)) for k in frames])


def video(root: Path, camera: str, episode: int = 0) -> np.ndarray:
    return np.stack([im for _t, im in decode_video(root / f"videos/{key(camera)}/chunk-000/file-{episode:03d}.mp4")])


def test_every_camera_is_a_video_feature(all_cameras):
    res, _catalog = all_cameras
    assert res.video_keys == [key(c) for c in CAMERAS] and res.video_key == key("front")
    assert res.far_frames == {"left": 0, "right": 0, "rear": 0}
    info = json.loads((res.path / "meta/info.json").read_text())
    ft = info["features"]
    assert [k for k, f in ft.items() if f["dtype"] == "video"] == [key(c) for c in CAMERAS]
    for c in CAMERAS:
        assert ft[key(c)]["shape"] == [36, 64, 3]
        v = ft[key(c)]["info"]
        assert (v["video.codec"], v["video.pix_fmt"], v["video.fps"], v["video.width"]) == ("h264", "yuv420p", 5, 64)
    for c in CAMERAS[1:]:
        assert ft[f"log_frame.{c}"]["dtype"] == "int64" and ft[f"camera_dt_ms.{c}"]["dtype"] == "float32"
    assert info["mimic"]["cameras"]["selected"] == "front" and info["mimic"]["cameras"]["others"] == CAMERAS[1:]
    stats = json.loads((res.path / "meta/stats.json").read_text())
    for c in CAMERAS:
        assert np.asarray(stats[key(c)]["mean"]).shape == (3, 1, 1) and stats[key(c)]["count"] == [20]
    ep = episodes(res.path).row(0, named=True)
    for c in CAMERAS:
        assert (ep[f"videos/{key(c)}/from_timestamp"], ep[f"videos/{key(c)}/to_timestamp"]) == (0.0, 4.0)
    assert ep["unshifted_cameras"] == []
    # the cameras' image stats differ (each is its own camera's)
    means = {c: tuple(np.asarray(stats[key(c)]["mean"]).ravel()) for c in CAMERAS}
    assert len(set(means.values())) == 4


def test_each_camera_is_its_own_log_frames(all_cameras, sim_cameras_log):
    res, _catalog = all_cameras
    rows = data_rows(res.path)
    assert rows.height == 20
    decoded = {c: video(res.path, c) for c in CAMERAS}
    assert {c: len(v) for c, v in decoded.items()} == dict.fromkeys(CAMERAS, 20)
    frames = {"front": rows["log_frame"].to_numpy(), **{c: rows[f"log_frame.{c}"].to_numpy() for c in CAMERAS[1:]}}
    for c in CAMERAS[1:]:
        assert (rows[f"camera_dt_ms.{c}"].to_numpy() == 0).all()  # the simulator's cameras share their times
    truth = {c: log_frames(sim_cameras_log, c, frames[c]) for c in CAMERAS}
    for c in CAMERAS:
        diff = mean_abs_diff(decoded[c], truth[c])
        assert diff.max() < IMAGE_TOLERANCE, (c, diff.max())
        for other in CAMERAS:
            if other != c:  # and not another camera's
                assert (mean_abs_diff(decoded[c], truth[other]) > diff).all(), (c, other)


def test_the_default_is_one_camera_and_camera_selects_it(all_cameras, tmp_path, sim_cameras_log):
    _res, catalog = all_cameras
    one = export_lerobot(catalog, tmp_path / "one")
    info = json.loads((one.path / "meta/info.json").read_text())
    assert one.video_keys == [key("front")] and "cameras" not in info["mimic"]
    assert not [k for k in info["features"] if k.startswith(("log_frame.", "camera_dt_ms."))]
    assert "unshifted_cameras" not in episodes(one.path).columns

    left = export_lerobot(catalog, tmp_path / "left", camera="left", cameras=["rear", "left"])
    assert left.video_keys == [key("left"), key("rear")]
    rows = data_rows(left.path)
    assert set(rows.columns) >= {"log_frame.rear", "camera_dt_ms.rear"} and "log_frame.left" not in rows.columns
    diff = mean_abs_diff(video(left.path, "left"), log_frames(sim_cameras_log, "left", rows["log_frame"].to_numpy()))
    assert diff.max() < IMAGE_TOLERANCE


def test_a_camera_without_a_frame_near_repeats_its_nearest(all_cameras, tmp_path, monkeypatch, sim_cameras_log):
    from mimic_core.lerobot import export as ex

    _res, catalog = all_cameras
    opened = ex._open_log

    def one_rear_frame(*args, **kwargs):  # as if the rear camera had recorded its first frame only
        lg = opened(*args, **kwargs)
        lg.other_t_ns["rear"] = lg.other_t_ns["rear"][:1]
        return lg

    monkeypatch.setattr(ex, "_open_log", one_rear_frame)
    res = export_lerobot(catalog, tmp_path / "d", cameras="rear")
    rows = data_rows(res.path)
    assert rows["log_frame.rear"].to_list() == [0] * 20
    dt = rows["camera_dt_ms.rear"].to_numpy()
    np.testing.assert_allclose(dt, -200.0 * np.arange(20), atol=1e-3)
    assert res.far_frames == {"rear": 19}
    assert json.loads((res.path / "meta/info.json").read_text())["mimic"]["cameras"]["far_frames"] == {"rear": 19}
    rear = video(res.path, "rear")
    assert len(rear) == 20 and mean_abs_diff(rear, log_frames(sim_cameras_log, "rear", [0] * 20)).max() < 6


@pytest.mark.parametrize("kwargs", [{"camera": "side"}, {"cameras": "front,side"}, {"cameras": ["side"]}])
def test_an_unknown_camera_names_the_log_and_its_cameras(all_cameras, sim_cameras_log, tmp_path, kwargs):
    _res, catalog = all_cameras
    with pytest.raises(ConfigError) as e:
        export_lerobot(catalog, tmp_path / "d", **kwargs)
    assert str(e.value) == f"{sim_cameras_log}: no camera 'side' (cameras: front, left, right, rear)"
    assert not (tmp_path / "d").exists()


def test_the_command_takes_cameras(all_cameras, capsys, tmp_path, sim_cameras_log):
    _res, catalog = all_cameras
    rc = main(["export-lerobot", str(catalog), "--out", str(tmp_path / "d"), "--cameras", "left,right", "--json"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    d = json.loads(out)
    assert d["video_keys"] == [key("front"), key("left"), key("right")] and d["far_frames"] == {"left": 0, "right": 0}
    rc = main(["export-lerobot", str(catalog), "--out", str(tmp_path / "e"), "--camera", "side"])
    out, err = capsys.readouterr()
    assert rc == 1 and err.strip().splitlines() == [
        f"error: {sim_cameras_log}: no camera 'side' (cameras: front, left, right, rear)"
    ], err
    rc = main(["export-lerobot", str(catalog), "--out", str(tmp_path / "f"), "--cameras", "left,,x/y"])
    out, err = capsys.readouterr()
    assert rc == 1 and len(err.strip().splitlines()) == 1 and "--cameras" in err and "Traceback" not in err


def test_info_and_view_show_every_camera(all_cameras, capsys, tmp_path):
    res, _catalog = all_cameras
    ds = open_lerobot(res.path)
    assert ds.video_keys == [key(c) for c in CAMERAS]
    assert rc_out(capsys, "info", res.path, "--json")["cameras"] == CAMERAS
    d = rc_out(capsys, "info", res.path, "--json")
    assert [v["key"] for v in d["videos"]] == [key(c) for c in CAMERAS] and all(v["files"] == 1 for v in d["videos"])
    assert main(["info", str(res.path)]) == 0
    out = capsys.readouterr().out
    assert "Cameras (4): front, left, right, rear" in out
    assert all(f"Video {key(c)}: h264 yuv420p 64x36" in out for c in CAMERAS)
    rrd = tmp_path / "ep0.rrd"
    (r,) = rc_out(capsys, "view", res.path, "--episode", "0", "--save", rrd, "--json")
    assert r["rows"] == {**{key(c): 20 for c in CAMERAS}, "state": 20, "pose": 20, "future": 20}
    s = {k.lstrip("/"): v for k, v in rrd_summary(rrd).items()}
    assert s["camera/image"]["rows"] == 20
    for c in CAMERAS[1:]:
        assert s[f"cameras/{c}/image"]["rows"] == 20 and {"frame", "log_time"} <= s[f"cameras/{c}/image"]["timelines"]


def rc_out(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert rc == 0, err
    return json.loads(out)


def test_lerobot_reads_two_cameras(lerobot, all_cameras, tmp_path, sim_cameras_log):
    """A two-camera export (front and left, 20 frames at 32x18) read back with LeRobot's LeRobotDataset."""
    _res, catalog = all_cameras
    res = export_lerobot(catalog, tmp_path / "two", cameras="left", size=(32, 18), future=5)
    dump = tmp_path / "dump.npz"
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(tmp_path / "hf")}
    env.pop("PYTHONPATH", None)
    p = subprocess.run([str(lerobot), READER, str(res.path), str(dump)], capture_output=True, text=True, env=env)
    assert p.returncode == 0, p.stderr[-3000:]
    with np.load(dump) as z:
        got = {k: z[k] for k in z.files}
    summary = json.loads(str(got["summary"]))
    assert summary["video_keys"] == [key("front"), key("left")] and summary["num_frames"] == 20
    assert {key("front"), key("left"), "log_frame.left", "camera_dt_ms.left"} <= set(summary["stats_keys"])
    rows = data_rows(res.path)
    np.testing.assert_array_equal(got["t_ns"].reshape(-1), rows["t_ns"].to_numpy())
    served = {"front": got["images"], "left": got[f"images:{key('left')}"]}
    frames = {"front": rows["log_frame"].to_numpy(), "left": rows["log_frame.left"].to_numpy()}
    import cv2

    truth = {
        c: np.stack(
            [cv2.resize(im, (32, 18), interpolation=cv2.INTER_AREA) for im in log_frames(sim_cameras_log, c, f)]
        )
        for c, f in frames.items()
    }
    for c, other in (("front", "left"), ("left", "front")):
        assert served[c].shape == (20, 18, 32, 3)
        diff = mean_abs_diff(served[c], truth[c])
        assert diff.max() < IMAGE_TOLERANCE, (c, diff.max())
        assert (mean_abs_diff(served[c], truth[other]) > diff).all(), c
    assert pl.Series(got["episode_index"].reshape(-1)).unique().to_list() == [0]


def test_a_catalog_curated_from_another_camera_selects_it(sim_cameras_log, tmp_path):
    from mimic_core.curation import curate
    from mimic_core.curation.config import CurationConfig

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cat = curate([sim_cameras_log], tmp_path / "catalog.parquet", CurationConfig(camera="left")).catalog
    assert export_lerobot(cat, tmp_path / "one").video_keys == [key("left")]
    res = export_lerobot(cat, tmp_path / "all", cameras="all")
    assert res.video_keys == [key(c) for c in ("left", "front", "right", "rear")]
    rows = data_rows(res.path)
    truth = log_frames(sim_cameras_log, "left", rows["log_frame"].to_numpy())
    assert mean_abs_diff(video(res.path, "left"), truth).max() < IMAGE_TOLERANCE


@pytest.fixture(scope="module")
def two_camera_expansions(tmp_path_factory):
    """A 12 s log of two cameras (front, left) with the quirks off, curated, and one corrective sample of it."""
    from mimic_core.curation import curate
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig, simulate_log

    quiet = QuirkConfig.clean()
    d = tmp_path_factory.mktemp("lerobot_two_cameras")
    cfg = SimConfig(seconds=12.0, seed=0, width=64, height=36, quirks=quiet, cameras=("front", "left"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = simulate_log(d / "log.mcap", cfg).path
        cat = curate([log], d / "catalog.parquet").catalog
    argv = ["expand", cat, "--out", d / "exp", "--size", "32x32", "--no-fuse", "--alpha", "0.2", "--limit", "1"]
    assert main([str(a) for a in argv]) == 0
    return log, cat, d / "exp"


def test_corrective_episodes_fill_the_other_cameras_from_the_log(two_camera_expansions, tmp_path):
    from lrhelpers import resized

    from mimic_core.expansion.dataset import load_sample

    log, cat, exp = two_camera_expansions
    res = export_lerobot(cat, tmp_path / "d", expansions=exp, cameras="all")
    assert res.video_keys == [key("front"), key("left")] and res.corrective_episodes == 1
    eps = episodes(res.path).sort("episode_index")
    assert eps["unshifted_cameras"].to_list() == [[], ["left"]]
    (path,) = pl.read_parquet(exp / "index.parquet").filter(pl.col("status") == "ok")["path"].to_list()
    s = load_sample(exp / path)
    rows = data_rows(res.path).filter(pl.col("episode_index") == 1)
    front, left = video(res.path, "front", 1), video(res.path, "left", 1)
    assert len(front) == len(left) == rows.height == 16
    # the selected camera: the sample's re-rendered views; the other: the log's frames at the views' times
    assert mean_abs_diff(front, resized(s["images"], 64, 36)).max() < IMAGE_TOLERANCE
    assert (rows["camera_dt_ms.left"].to_numpy() == 0).all()
    assert rows["log_frame.left"].to_list() == s["frames"].tolist()  # the cameras share their frame times
    assert mean_abs_diff(left, log_frames(log, "left", rows["log_frame.left"].to_numpy())).max() < IMAGE_TOLERANCE
    # the samples show the front camera: another --camera with them is one line
    with pytest.raises(ConfigError, match=r"corrective samples show camera front, not --camera left") as e:
        export_lerobot(cat, tmp_path / "e", expansions=exp, camera="left")
    assert str(e.value).startswith(f"{log}: ") and "\n" not in str(e.value)


def test_cameras_of_other_sizes_keep_theirs(ros2_two_camera_log, ros2_cameras, tmp_path):
    """The ROS 2 log of two cameras of other sizes (64x48 front, 80x60 left): each feature at its own size,
    unless --size gives one for all."""
    from mimic_core.curation import curate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cat = curate([ros2_two_camera_log], tmp_path / "catalog.parquet").catalog
    res = export_lerobot(cat, tmp_path / "own", cameras="all")
    ft = json.loads((res.path / "meta/info.json").read_text())["features"]
    for c, (_image, _info, (w, h)) in ros2_cameras.items():
        assert ft[key(c)]["shape"] == [h, w, 3] and (
            ft[key(c)]["info"]["video.width"],
            ft[key(c)]["info"]["video.height"],
        ) == (w, h)
        assert video(res.path, c).shape[1:] == (h, w, 3)
    rows = data_rows(res.path)
    truth = log_frames(ros2_two_camera_log, "left", rows["log_frame.left"].to_numpy())
    assert mean_abs_diff(video(res.path, "left"), truth).max() < IMAGE_TOLERANCE
    same = export_lerobot(cat, tmp_path / "same", cameras="all", size=(32, 24))
    ft = json.loads((same.path / "meta/info.json").read_text())["features"]
    assert [ft[key(c)]["shape"] for c in ros2_cameras] == [[24, 32, 3]] * 2


def test_every_log_must_have_the_cameras(sim_cameras_log, tmp_path):
    """A catalog over the 4-camera log and a log of one camera: --cameras all is one line naming the log
    that lacks them; without --cameras both export."""
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import SimConfig, simulate_log

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = simulate_log(tmp_path / "one.mcap", SimConfig(seconds=4.0, seed=3, width=64, height=36, camera_hz=5))
        cat = curate([sim_cameras_log, one.path], tmp_path / "catalog.parquet").catalog
    with pytest.raises(ConfigError) as e:
        export_lerobot(cat, tmp_path / "all", cameras="all")
    msg = str(e.value)
    assert "\n" not in msg and msg.endswith(
        "(cameras: front); give --camera and --cameras NAME,NAME that every log has"
    )
    assert msg.startswith(f"{one.path}: exports cameras front where cameras.mcap exports front, left, right, rear")
    with pytest.raises(ConfigError, match=rf"^{one.path}: no camera 'left' \(cameras: front\)$"):
        export_lerobot(cat, tmp_path / "left", cameras="left")
    assert export_lerobot(cat, tmp_path / "front").episodes == 2
    assert not (tmp_path / "all").exists() and not (tmp_path / "left").exists()
