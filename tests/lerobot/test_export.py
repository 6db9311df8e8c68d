"""The LeRobot export's files, read with pyarrow, polars and PyAV (no LeRobot): info.json, the episodes'
boundaries and videos, the frame rows against the catalog and the policy's own dataset, the corrective
episodes against their samples, the stats, the tasks, and the errors on bad input."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lrhelpers import IMAGE_TOLERANCE, data_rows, episodes, log_images, mean_abs_diff, policy_futures, resized

from mimic_core.errors import ConfigError, MimicError
from mimic_core.lerobot import export_lerobot
from mimic_core.lerobot.format import STATE_NAMES, TASKS, action_names
from mimic_core.lerobot.video import decode_video

KEY = "observation.images.front"


def test_info_json_is_what_lerobot_reads(small_export):
    res, _catalog, _exp = small_export
    info = json.loads((res.path / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 5
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    assert info["video_path"] == "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
    assert info["chunks_size"] == 1000 and info["data_files_size_in_mb"] == 100
    assert info["total_episodes"] == 3 == res.episodes and res.corrective_episodes == 2
    assert info["total_frames"] == res.frames == 80 + 2 * 16
    ft = info["features"]
    assert ft[KEY]["dtype"] == "video" and ft[KEY]["shape"] == [36, 64, 3]
    assert ft[KEY]["names"] == ["height", "width", "channels"]
    v = ft[KEY]["info"]
    assert (v["video.codec"], v["video.pix_fmt"], v["video.fps"], v["video.width"], v["video.height"]) == (
        "h264",
        "yuv420p",
        5,
        64,
        36,
    )
    assert ft["observation.state"] == {"dtype": "float32", "shape": [5], "names": list(STATE_NAMES)}
    assert ft["action"]["shape"] == [120] and ft["action"]["names"][:3] == ["x_m@+0.2s", "y_m@+0.2s", "yaw_rad@+0.2s"]
    assert ft["action"]["names"] == action_names(40, 0.2) and ft["action"]["names"][-1] == "yaw_rad@+8s"
    assert ft["observation.goal"]["shape"] == [3] and ft["action_valid"]["dtype"] == "bool"
    for k in ("timestamp", "frame_index", "episode_index", "index", "task_index"):
        assert ft[k]["shape"] == [1]
    # every episode is in one split range, in order
    covered = []
    for rng in info["splits"].values():
        lo, hi = map(int, rng.split(":"))
        covered += range(lo, hi)
    assert sorted(covered) == list(range(3))
    # the parquet schema has every non-video feature, fixed-size lists for vectors
    schema = pq.read_schema(res.path / "data/chunk-000/file-000.parquet")
    assert set(schema.names) == {k for k, f in ft.items() if f["dtype"] != "video"}
    t = schema.field("observation.state").type
    assert pa.types.is_fixed_size_list(t) and t.list_size == 5 and t.value_type == pa.float32()


def test_episode_boundaries_and_videos(small_export):
    res, _catalog, _exp = small_export
    eps = episodes(res.path).sort("episode_index")
    rows = data_rows(res.path)
    assert eps["episode_index"].to_list() == [0, 1, 2]
    assert eps["source"].to_list() == ["log", "corrective", "corrective"]
    assert eps["is_corrective"].to_list() == [False, True, True]
    assert eps["length"].to_list() == [80, 16, 16]
    assert eps["dataset_from_index"].to_list() == [0, 80, 96] and eps["dataset_to_index"].to_list() == [80, 96, 112]
    assert rows["index"].to_list() == list(range(112))
    for e in eps.iter_rows(named=True):
        r = rows.filter(pl.col("episode_index") == e["episode_index"])
        assert r["index"].to_list() == list(range(e["dataset_from_index"], e["dataset_to_index"]))
        assert r["frame_index"].to_list() == list(range(e["length"]))
        np.testing.assert_allclose(r["timestamp"].to_numpy(), np.arange(e["length"]) / 5, atol=1e-6)
        assert r["is_corrective"].to_list() == [e["is_corrective"]] * e["length"]
        assert e[f"videos/{KEY}/from_timestamp"] == 0.0 and e[f"videos/{KEY}/to_timestamp"] == e["length"] / 5
        video = (
            res.path
            / f"videos/{KEY}/chunk-{e[f'videos/{KEY}/chunk_index']:03d}/file-{e[f'videos/{KEY}/file_index']:03d}.mp4"
        )
        times = [t for t, _ in decode_video(video)]
        np.testing.assert_allclose(times, np.arange(e["length"]) / 5, atol=1e-6)
        assert sorted(e["tasks"]) == sorted({TASKS[b] for b in r["behavior"].to_list()})
        assert e["stats/observation.state/count"] == [e["length"]]


def test_log_episode_matches_the_catalog_and_the_policy_dataset(small_export):
    res, catalog, _exp = small_export
    rows = data_rows(res.path).filter(pl.col("episode_index") == 0)
    cat = pl.read_parquet(catalog).sort("t_ns")
    # at 5 fps the frames are the catalog's rows
    assert rows["t_ns"].to_list() == cat["t_ns"].to_list() and rows["log_frame"].to_list() == cat["frame"].to_list()
    state = np.stack(rows["observation.state"].to_list())
    np.testing.assert_allclose(state, cat.select("v", "w", "x", "y", "yaw").to_numpy(), atol=1e-5)
    for c in ("behavior", "split", "keep"):
        assert rows[c].to_list() == cat[c].to_list()
    np.testing.assert_allclose(rows["weight"].to_numpy(), cat["weight"].to_numpy(), rtol=1e-6)
    expect = policy_futures(catalog)
    action = np.stack(rows["action"].to_list()).reshape(-1, 40, 3)
    valid = np.stack(rows["action_valid"].to_list())
    goal = np.stack(rows["observation.goal"].to_list())
    for i, t in enumerate(rows["t_ns"].to_list()):
        f, v, g = expect[t]
        assert (valid[i] == v).all(), t
        np.testing.assert_allclose(action[i][v], f[v], atol=1e-5)
        assert (action[i][~v] == 0).all()
        np.testing.assert_allclose(goal[i], g, atol=1e-5)
    assert not valid[-1].any() and valid[0].all()  # the last row's future runs past the log's end
    # the video against the log's frames
    video = [im for _t, im in decode_video(res.path / f"videos/{KEY}/chunk-000/file-000.mp4")]
    truth = log_images(catalog.parent / "log_000.mcap", cat["frame"].to_numpy())
    diff = mean_abs_diff(np.stack(video), truth)
    assert diff.max() < IMAGE_TOLERANCE, diff.max()
    # the tolerance tells frames apart: each decoded frame is nearer its own than the frames a step away
    assert (mean_abs_diff(np.stack(video)[1:], truth[:-1]) > diff[1:]).all()


def test_corrective_episodes_match_their_samples(small_export):
    from mimic_core.expansion.dataset import load_sample

    res, catalog, exp = small_export
    eps = episodes(res.path).filter(pl.col("is_corrective")).sort("episode_index")
    idx = pl.read_parquet(exp / "index.parquet").filter(pl.col("status") == "ok").sort("t_ns")
    assert eps["sample_id"].to_list() == idx["id"].to_list()
    rows = data_rows(res.path)
    for e in eps.iter_rows(named=True):
        s = load_sample(exp / idx.filter(pl.col("id") == e["sample_id"])["path"][0])
        r = rows.filter(pl.col("episode_index") == e["episode_index"])
        state = np.stack(r["observation.state"].to_list())
        np.testing.assert_allclose(state[:, 2:], s["poses"][:16], atol=1e-4)
        last = np.stack(r["action"].to_list())[-1].reshape(40, 3)
        np.testing.assert_allclose(last, s["future"], atol=1e-4)  # the sample's label
        np.testing.assert_allclose(np.stack(r["observation.goal"].to_list())[-1], s["goal"], atol=1e-4)
        assert r["keep"].to_list() == [False] * 15 + [True]
        assert r["t_ns"][-1] == e["sample_t_ns"] and r["log_frame"].to_list() == s["frames"].tolist()
        video = res.path / f"videos/{KEY}/chunk-000/file-{e['episode_index']:03d}.mp4"
        frames = np.stack([im for _t, im in decode_video(video)])
        diff = mean_abs_diff(frames, resized(s["images"], 64, 36))
        assert diff.max() < IMAGE_TOLERANCE, diff.max()


def test_stats_and_tasks(small_export):
    res, _catalog, _exp = small_export
    stats = json.loads((res.path / "meta/stats.json").read_text())
    rows = data_rows(res.path)
    state = np.stack(rows["observation.state"].to_list()).astype(np.float64)
    s = stats["observation.state"]
    assert set(s) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}
    np.testing.assert_allclose(s["mean"], state.mean(0), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(s["std"], state.std(0), rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(s["min"], state.min(0), atol=1e-6)
    np.testing.assert_allclose(s["max"], state.max(0), atol=1e-6)
    assert s["count"] == [112]
    img = stats[KEY]
    assert np.asarray(img["mean"]).shape == (3, 1, 1) and 0 <= np.min(img["min"]) <= np.max(img["max"]) <= 1
    assert "behavior" not in stats and "split" not in stats  # strings have none, as in LeRobot
    tasks = pl.read_parquet(res.path / "meta/tasks.parquet")
    assert tasks["task_index"].to_list() == list(range(tasks.height)) == sorted(set(rows["task_index"].to_list()))
    text = dict(zip(tasks["task_index"].to_list(), tasks["task"].to_list(), strict=True))
    assert [text[i] for i in rows["task_index"].to_list()] == [TASKS[b] for b in rows["behavior"].to_list()]
    meta = json.loads(pq.read_schema(res.path / "meta/tasks.parquet").metadata[b"pandas"])
    assert meta["index_columns"] == ["task"]  # pandas.read_parquet (LeRobot's load_tasks) indexes by the text


def test_other_fps_camera_and_size(small_catalog, tmp_path):
    res = export_lerobot(small_catalog, tmp_path / "d", fps=10, camera="front", size=(32, 18), future=5)
    info = json.loads((res.path / "meta/info.json").read_text())
    assert info["fps"] == 10 and info["total_episodes"] == 1
    assert info["features"]["observation.images.front"]["shape"] == [18, 32, 3]
    assert res.video_keys == ["observation.images.front"] and "cameras" not in info["mimic"]
    assert info["features"]["action"]["names"][-1] == "yaw_rad@+1s"
    rows = data_rows(res.path)
    assert rows.height == 159  # 15.8 s of catalog rows at 10 fps
    t = rows["t_ns"].to_numpy()
    assert np.all(np.abs(np.diff(t) - 100_000_000) <= 50_000_000)  # the camera frame nearest each 0.1 s


def test_episodes_are_ordered_by_split_then_log(two_log_catalog, tmp_path):
    res = export_lerobot(two_log_catalog, tmp_path / "d", size=(32, 18), future=3)
    info = json.loads((res.path / "meta/info.json").read_text())
    eps = episodes(res.path).sort("episode_index")
    cat = pl.read_parquet(two_log_catalog)
    major = {r["log"]: r["split"] for r in cat.group_by("log").agg(pl.col("split").mode().first()).to_dicts()}
    rank = {"train": 0, "val": 1, "test": 2}
    assert eps["log"].to_list() == sorted(major, key=lambda n: (rank[major[n]], n))
    assert eps["split"].to_list() == [major[n] for n in eps["log"].to_list()]
    for sp, rng in info["splits"].items():
        lo, hi = map(int, rng.split(":"))
        assert eps["split"].to_list()[lo:hi] == [sp] * (hi - lo)
    rows = data_rows(res.path)  # each frame keeps its own catalog row's split
    assert sorted(rows["split"].to_list()) == sorted(cat["split"].to_list())


@pytest.mark.parametrize(
    ("kwargs", "problem"),
    [
        ({"fps": 0}, "--fps 0"),
        ({"size": (33, 18)}, "--size 33x18"),
        ({"camera": "a/b"}, "--camera 'a/b'"),
        ({"fps": 10, "expansions": "x"}, "--fps 10: corrective samples"),
    ],
)
def test_bad_arguments_are_one_line_errors(small_catalog, tmp_path, kwargs, problem):
    with pytest.raises(ConfigError) as e:
        export_lerobot(small_catalog, tmp_path / "d", **kwargs)
    assert str(e.value).startswith(problem) and "\n" not in str(e.value)
    assert not (tmp_path / "d").exists()


def test_bad_inputs_name_the_file(small_catalog, tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    with pytest.raises(ConfigError, match=f"^{tmp_path / 'full'}: exists and is not an empty folder"):
        export_lerobot(small_catalog, tmp_path / "full")
    with pytest.raises(MimicError, match=f"^{tmp_path / 'none.parquet'}: "):
        export_lerobot(tmp_path / "none.parquet", tmp_path / "d")
    with pytest.raises(ConfigError, match=f"^{tmp_path / 'index.parquet'}: no expansion index"):
        export_lerobot(small_catalog, tmp_path / "d", expansions=tmp_path)
    moved = tmp_path / "moved.parquet"
    pl.read_parquet(small_catalog).with_columns(pl.lit(None, pl.String).alias("log_root")).write_parquet(moved)
    with pytest.raises(MimicError, match=f"^{tmp_path}: no .mcap logs"):  # the logs are not beside it
        export_lerobot(moved, tmp_path / "d")
    (tmp_path / "other.mcap").write_bytes((small_catalog.parent / "log_000.mcap").read_bytes())
    with pytest.raises(ConfigError, match=f"^{moved}: log log_000.mcap not found under"):
        export_lerobot(moved, tmp_path / "d")
    assert not (tmp_path / "d").exists() and not list(tmp_path.glob(".tmp-*"))
