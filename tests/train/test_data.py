"""The dataset: the batch contract, values against the log, corrective mixing, augmentation, determinism."""

from __future__ import annotations

import math
import warnings

import numpy as np
import polars as pl
import pytest
import torch
from torch.utils.data import DataLoader

from mimic_core.curation.motion import estimate_motion
from mimic_core.errors import ConfigError
from mimic_core.geometry import SE2
from mimic_core.io import open_log
from mimic_core.train.data import DataConfig, PolicyDataset, StepSampler, camera_vector, collate
from mimic_core.train.errors import DataError

CFG = DataConfig.for_model(history=4, image_size=32)


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@pytest.fixture(scope="module")
def train_ds(sim_catalog):
    return PolicyDataset(sim_catalog, "train", CFG)


def test_batch_contract(train_ds):
    items = [train_ds[i] for i in range(3)]
    batch, meta = collate(items)
    B, Th, S, T = 3, 4, 32, 40
    want = {
        "images": ((B, Th, 3, S, S), torch.uint8),
        "frame_dt": ((B, Th), torch.float32),
        "ego": ((B, Th, 4), torch.float32),
        "goal": ((B, 3), torch.float32),
        "camera": ((B, 16), torch.float32),
        "future": ((B, T, 3), torch.float32),
        "valid": ((B, T), torch.bool),
        "weight": ((B,), torch.float32),
    }
    assert set(batch) == set(want)
    for k, (shape, dtype) in want.items():
        assert tuple(batch[k].shape) == shape and batch[k].dtype == dtype, k
    assert [set(m) for m in meta] == [{"sample_id", "log", "t_ns", "frame", "split", "subset", "behavior"}] * 3
    assert all(m["split"] == "train" and m["subset"] == "regular" for m in meta)
    assert torch.all(batch["frame_dt"][:, -1] == 0) and torch.all(batch["frame_dt"][:, :-1] < 0)
    assert torch.allclose(batch["frame_dt"][:, 0], torch.full((B,), -0.6), atol=0.03)
    assert torch.all(batch["ego"][:, -1, 2:] == 0)
    assert torch.all(batch["weight"] > 0)


def test_values_match_the_log(sim_catalog, train_ds):
    cat = pl.read_parquet(sim_catalog)
    i = len(train_ds) // 2
    it = train_ds[i]
    m = it["meta"]
    row = cat.filter((pl.col("log") == m["log"]) & (pl.col("t_ns") == m["t_ns"])).row(0, named=True)
    with open_log(sim_catalog.parent / "logs" / m["log"]) as log:
        traj = log.trajectory
        motion = estimate_motion(traj)
        t = m["t_ns"] + np.arange(1, 41) * 200_000_000
        st = traj.states_at(np.concatenate([[m["t_ns"]], t]))
        yaw = np.interp((np.concatenate([[m["t_ns"]], t]) - traj.t_ns[0]) / 1e9, motion.t_s, motion.yaw)
        poses = SE2(st["x"], st["y"], yaw)
        rel = SE2(st["x"][1:], st["y"][1:], yaw[1:]).relative_to(SE2(st["x"][0], st["y"][0], yaw[0])).as_array()
        # future in the current ego frame, from the trajectory
        np.testing.assert_allclose(it["future"], rel, atol=1e-4)
        assert poses.x.shape == (41,)
        # camera vector from the calibration and mount
        cam = log.camera
        c = it["camera"]
        np.testing.assert_allclose(
            c[:4], [cam.fx / cam.width, cam.fy / cam.height, cam.cx / cam.width, cam.cy / cam.height], rtol=1e-6
        )
        np.testing.assert_allclose(c[4:8], [cam.k1, cam.k2, cam.k3, cam.k4], rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(c[8:14], [0.3, 0.0, 0.456, 0.0, math.radians(3.0), 0.0], atol=1e-6)
        assert c[14] == 1.0 and c[15] == 0.0
        # the current image is the catalog row's frame, resized
        import cv2

        want = cv2.resize(log.frames.image(int(row["frame"])), (32, 32), interpolation=cv2.INTER_AREA)
        assert np.array_equal(it["images"][-1].transpose(1, 2, 0), want)
        # ego state of the current frame: odometry speed and yaw rate
        s0 = traj.states_at(np.array([m["t_ns"]]))
        np.testing.assert_allclose(it["ego"][-1, :2], [s0["v"][0], s0["w"][0]], atol=1e-5)
    np.testing.assert_allclose(it["goal"], [row["goal_d"], row["goal_cos"], row["goal_sin"]], rtol=1e-5)
    assert it["valid"].all()


def test_validity_mask_at_the_log_end(sim_catalog):
    # the last 30 test rows of the last log, kept or not: their futures run past the log's end
    ds = PolicyDataset(sim_catalog, "test", CFG, keep_only=False, rows=lambda df: df.tail(30))
    assert {m["log"] for m in ds.meta} == {"log_001.mcap"}
    with open_log(sim_catalog.parent / "logs" / "log_001.mcap") as log:
        end = log.trajectory.t_ns[-1]
    for i in range(len(ds)):
        it = ds[i]
        t = it["meta"]["t_ns"] + np.arange(1, 41) * 200_000_000
        np.testing.assert_array_equal(it["valid"], t <= end)
    assert ds.valid[0].sum() > ds.valid[-1].sum() and not ds.valid[-1].any()


def test_splits_are_disjoint_and_recorded(sim_catalog, train_ds):
    val = PolicyDataset(sim_catalog, "val", CFG)
    assert len(val) > 0 and len(train_ds) > len(val)
    assert not {m["sample_id"] for m in val.meta} & {m["sample_id"] for m in train_ds.meta}
    d = val.describe()
    assert d["split_info"]["scheme"] == "time_blocks" and d["catalog_hash"] and d["regular"] == len(val)


def test_corrective_samples_and_mixing_ratio(sim_catalog, sim_expansions):
    ds = PolicyDataset(sim_catalog, "train", CFG, expansions=sim_expansions)
    assert ds.n_corrective > 0
    idx = pl.read_parquet(sim_expansions / "index.parquet")
    it = ds[ds.n_regular]
    m = it["meta"]
    assert m["subset"] == "recovery" and m["split"] == "train"
    r = idx.filter(pl.col("id") == m["sample_id"]).row(0, named=True)
    z = np.load(sim_expansions / r["path"])
    np.testing.assert_allclose(it["future"], z["future"], atol=1e-6)
    assert it["images"].shape == (4, 3, 32, 32)
    # the views are read back from the sample's JPEG frames
    import cv2

    from mimic_core.expansion.dataset import load_sample

    assert "images_jpeg" in z.files
    views = load_sample(sim_expansions / r["path"])["images"][-4:]
    want = np.stack([cv2.resize(v, (32, 32), interpolation=cv2.INTER_AREA) for v in views]).transpose(0, 3, 1, 2)
    np.testing.assert_array_equal(it["images"], want)
    np.testing.assert_allclose(it["ego"][:-1, 2:], z["history"][-4:-1, :2], atol=1e-6)
    assert it["ego"][-1, 2:].tolist() == [0.0, 0.0]
    sampler = StepSampler(ds.n_regular, ds.n_corrective, 8, corrective_ratio=0.25, seed=1, steps=20)
    for b in sampler:
        assert sum(i >= ds.n_regular for i, _ in b) == 2 and len(b) == 8
    none = StepSampler(ds.n_regular, ds.n_corrective, 8, corrective_ratio=0.0, seed=1, steps=5)
    assert all(i < ds.n_regular for b in none for i, _ in b)
    # only expansion samples of this split are used
    val = PolicyDataset(sim_catalog, "val", CFG, expansions=sim_expansions)
    assert not {val.corrective["id"].to_list()[0] if val.n_corrective else None} & set(ds.corrective["id"])


def test_relight_augmentation(sim_catalog):
    plain = PolicyDataset(sim_catalog, "train", CFG, rows=lambda df: df.head(4))
    lit = PolicyDataset(
        sim_catalog, "train", DataConfig.for_model(4, 32, relight=True, relight_p=1.0), rows=lambda df: df.head(4)
    )
    a, b, b2 = plain[(0, 7)], lit[(0, 7)], lit[(0, 7)]
    assert not np.array_equal(a["images"], b["images"])
    assert np.array_equal(b["images"], b2["images"])  # the draw comes from the seed
    assert np.array_equal(lit[0]["images"], a["images"])  # no seed: no augmentation (validation)
    assert np.array_equal(a["future"], b["future"])


def test_loader_is_deterministic_whatever_the_workers(sim_catalog):
    ds = PolicyDataset(sim_catalog, "train", DataConfig.for_model(4, 32, relight=True), rows=lambda df: df.head(20))

    def batches(workers, seed):
        s = StepSampler(ds.n_regular, 0, 4, seed=seed, start_step=3, steps=3)
        dl = DataLoader(ds, batch_sampler=s, collate_fn=collate, num_workers=workers)
        return [b for b, _ in dl]

    a, b, c = batches(0, 5), batches(2, 5), batches(0, 6)
    for x, y in zip(a, b):
        for k in x:
            assert torch.equal(x[k], y[k]), k
    assert not all(torch.equal(x["images"], y["images"]) for x, y in zip(a, c))
    s = StepSampler(ds.n_regular, 0, 4, seed=5)
    assert s.batch(4) == StepSampler(ds.n_regular, 0, 4, seed=5, start_step=4).batch(4)


def test_uniform_sample_weights(sim_catalog, train_ds):
    uni = PolicyDataset(sim_catalog, "train", DataConfig.for_model(4, 32, sample_weights="uniform"))
    np.testing.assert_allclose(train_ds.weight, train_ds.selected["weight"].to_numpy(), rtol=1e-6)
    assert np.all(uni.weight == 1.0) and not np.all(train_ds.weight == 1.0)
    np.testing.assert_array_equal(uni.future, train_ds.future)
    with pytest.raises(ConfigError, match="sample_weights must be catalog or uniform, got 'equal'"):
        DataConfig(sample_weights="equal")


def test_errors_name_the_problem(sim_catalog, tmp_path):
    with pytest.raises(DataError, match="split must be"):
        PolicyDataset(sim_catalog, "dev", CFG)
    bad = tmp_path / "cat.parquet"
    pl.DataFrame({"log": ["a"], "t_ns": [1]}).write_parquet(bad)
    with pytest.raises(DataError, match=r"cat\.parquet: not a curation catalog"):
        PolicyDataset(bad, "train", CFG)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "elsewhere" / "other.mcap").write_bytes(b"")  # a folder of logs, but not the catalog's
    with pytest.raises(DataError, match="log_000.mcap: log of the catalog not found"):
        PolicyDataset(sim_catalog, "train", CFG, logs=[tmp_path / "elsewhere"])
    with pytest.raises(DataError, match="no expansion index"):
        PolicyDataset(sim_catalog, "train", CFG, expansions=tmp_path)


def test_camera_vector_of_a_pinhole():
    from mimic_core.geometry import CameraMount, coco_rectified_pinhole

    cam = coco_rectified_pinhole(480, 270)
    v = camera_vector(cam, CameraMount(x=0.1, y=-0.2, z=0.5, roll=0.01, pitch=0.02, yaw=0.03))
    assert v.shape == (16,) and v.dtype == np.float32
    np.testing.assert_allclose(v[:4], [cam.fx / 480, cam.fy / 270, 0.5, 0.5], rtol=1e-6)
    np.testing.assert_allclose(v[8:], [0.1, -0.2, 0.5, 0.03, 0.02, 0.01, 0.0, 0.0], rtol=1e-6)


def test_items_are_built_by_one_builder(sim_catalog, sim_expansions):
    from mimic_core.train.data import BATCH_DTYPES, VIEW_KEYS, make_item

    ds = PolicyDataset(sim_catalog, "train", CFG, expansions=sim_expansions)
    views = {k for g in VIEW_KEYS for k in g}
    for it in (ds[0], ds[ds.n_regular]):  # a regular and a corrective item carry the same keys and dtypes
        assert set(it) == (set(BATCH_DTYPES) - views) | {"images", "meta"}
        for k, v in it.items():
            if k != "meta":
                assert np.asarray(v).dtype == np.dtype(BATCH_DTYPES[k]), k
    assert isinstance(ds[0]["weight"], np.float32)
    arrays = {k: v for k, v in ds[0].items() if k != "meta"}
    with pytest.raises(KeyError, match="goal"):
        make_item({k: v for k, v in arrays.items() if k != "goal"}, {})
    with pytest.raises(KeyError, match="not in BATCH_DTYPES"):
        make_item({**arrays, "extra": np.zeros(1)}, {})
    with pytest.raises(KeyError, match="one whole view"):
        make_item({**arrays, "backbone_global": np.zeros(1)}, {})
