"""PREDICTIONS.parquet / SAMPLES.parquet: the exact contract (columns, dtypes, lengths, metadata) and the values."""

from __future__ import annotations

import hashlib
import warnings

import numpy as np
import polars as pl
import pytest
import torch

from mimic_core.eval.contract import PREDICTIONS_SCHEMA, SAMPLES_OPTIONAL_SCHEMA, SAMPLES_SCHEMA, read_metadata
from mimic_core.model import load_checkpoint
from mimic_core.train.data import DataConfig, PolicyDataset, collate
from mimic_core.train.errors import TrainError
from mimic_core.train.loop import TrainConfig, train
from mimic_core.train.predict import predict

TRAJ = pl.List(pl.Array(pl.Float32, 3))


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


@pytest.fixture(scope="module")
def run_dir(sim_catalog, tmp_path_factory):
    out = tmp_path_factory.mktemp("pred") / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        train(
            TrainConfig(
                catalog=str(sim_catalog),
                out=str(out),
                preset="tiny",
                max_steps=3,
                batch_size=4,
                eval_interval=3,
                eval_samples=4,
                ckpt_interval=3,
                workers=0,
                threads=1,
            )
        )
    return out


def test_contract(sim_catalog, run_dir, tmp_path):
    res = predict(run_dir, sim_catalog, tmp_path / "PREDICTIONS.parquet", split="test", recovery=True, alpha=0.3)
    assert res.samples == tmp_path / "SAMPLES.parquet"
    pred, samples = pl.read_parquet(res.predictions), pl.read_parquet(res.samples)
    assert pred.schema == PREDICTIONS_SCHEMA
    assert dict(pred.schema) == {
        "sample_id": pl.Utf8,
        "log": pl.Utf8,
        "t_ns": pl.Int64,
        "head": pl.Utf8,
        "mode": pl.Int32,
        "anchor": pl.Int32,
        "score": pl.Float32,
        "traj": TRAJ,
    }
    assert samples.schema == pl.Schema({**SAMPLES_SCHEMA, **SAMPLES_OPTIONAL_SCHEMA})
    assert dict(samples.schema) == {
        "sample_id": pl.Utf8,
        "log": pl.Utf8,
        "t_ns": pl.Int64,
        "frame": pl.Int64,
        "split": pl.Utf8,
        "subset": pl.Utf8,
        "behavior": pl.Utf8,
        "gt": TRAJ,
        "valid": pl.List(pl.Boolean),
        **{c: pl.Float64 for c in ("v", "w", "goal_d", "goal_cos", "goal_sin")},
    }
    policy, anchors, _ = load_checkpoint(res.checkpoint)
    K, M = anchors.k, policy.config.final_modes
    # per sample: K modes of each head, one QF, M final modes; each head at its own length
    assert samples.height == res.n_samples and res.n_recovery > 0
    assert set(samples["subset"]) == {"regular", "recovery"} and set(samples["split"]) == {"test"}
    assert samples["sample_id"].n_unique() == samples.height and set(pred["sample_id"]) == set(samples["sample_id"])
    counts = pred.group_by("sample_id", "head").len()
    want = {"I": K, "S": K, "M": K, "L": K, "QF": 1, "final": M}
    assert all(want[h] == n for h, n in counts.select("head", "len").iter_rows())
    assert counts.height == 6 * samples.height
    lengths = pred.group_by("head").agg(pl.col("traj").list.len().unique())
    assert {h: list(v) for h, v in lengths.iter_rows()} == {
        "I": [5],
        "S": [10],
        "M": [20],
        "L": [40],
        "QF": [10],
        "final": [40],
    }
    assert (pred.filter(pl.col("head").is_in(["QF", "final"]))["anchor"] == -1).all()
    heads = pred.filter(pl.col("head").is_in(["I", "S", "M", "L"]))
    assert heads.group_by("sample_id", "head").agg(pl.col("anchor").sort())["anchor"].to_list()[0] == list(range(K))
    ranked = pred.group_by("sample_id", "head", maintain_order=True).agg("mode", "score")
    for head, modes, scores in ranked.select("head", "mode", "score").iter_rows():
        assert modes == list(range(len(modes)))
        if head != "final":  # final modes are in NMS order (survivors by score, then the best suppressed)
            assert scores == sorted(scores, reverse=True)
    assert samples["gt"].list.len().unique().to_list() == [40] and samples["valid"].list.len().unique().to_list() == [
        40
    ]
    # file-level metadata
    digest = hashlib.sha256(sim_catalog.read_bytes()).hexdigest()[:16]
    for path in (res.predictions, res.samples):
        meta = read_metadata(path)
        assert meta["config_hash"] == policy.config.config_hash() and meta["catalog_hash"] == digest
        assert meta["split"] == "test" and meta["split_scheme"] == "time_blocks"
    # the baselines' inputs: the current speed and yaw rate and the goal, as the batch held them
    assert samples.select("v", "w", "goal_d", "goal_cos", "goal_sin").null_count().sum_horizontal().item() == 0
    assert (samples["goal_cos"] ** 2 + samples["goal_sin"] ** 2 - 1).abs().max() < 1e-5


def test_values_are_the_models_outputs(sim_catalog, run_dir, tmp_path):
    res = predict(run_dir, sim_catalog, tmp_path / "P.parquet", split="val")
    pred, samples = pl.read_parquet(res.predictions), pl.read_parquet(res.samples)
    policy, _, _ = load_checkpoint(res.checkpoint)
    ds = PolicyDataset(sim_catalog, "val", DataConfig.for_model(policy.config.history, policy.config.image_size))
    assert samples["sample_id"].to_list() == [m["sample_id"] for m in ds.meta]
    i = len(ds) // 2
    batch, meta = collate([ds[i]])
    with torch.no_grad():
        out = policy(batch, mask_tokens=False)
        modes, scores, _ = policy.final_modes(out)
    final = pred.filter((pl.col("sample_id") == meta[0]["sample_id"]) & (pl.col("head") == "final")).sort("mode")
    np.testing.assert_allclose(np.stack(final["traj"].to_numpy()), modes[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(final["score"].to_numpy(), scores[0].numpy(), atol=1e-6)
    qf = pred.filter((pl.col("sample_id") == meta[0]["sample_id"]) & (pl.col("head") == "QF"))
    np.testing.assert_allclose(qf["traj"].to_numpy()[0], out.last.qf[0].numpy(), atol=1e-6)
    row = samples.row(i, named=True)
    np.testing.assert_allclose(np.array(row["gt"]), ds.future[i], atol=1e-6)
    assert row["valid"] == ds.valid[i].tolist() and row["t_ns"] == meta[0]["t_ns"]


def test_bad_inputs(sim_catalog, run_dir, tmp_path):
    with pytest.raises(TrainError, match=r"out\.csv: the predictions file must end in \.parquet"):
        predict(run_dir, sim_catalog, tmp_path / "out.csv")
    with pytest.raises(TrainError, match="no such run directory or checkpoint"):
        predict(tmp_path / "nope", sim_catalog, tmp_path / "P.parquet")
    with pytest.raises(TrainError, match="cannot be named SAMPLES.parquet"):
        predict(run_dir, sim_catalog, tmp_path / "SAMPLES.parquet", split="val")


@pytest.fixture(scope="module")
def frozen_run(sim_catalog, tmp_path_factory):
    out = tmp_path_factory.mktemp("pred_frozen") / "run"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        train(
            TrainConfig(
                catalog=str(sim_catalog),
                out=str(out),
                preset="tiny",
                model={"freeze_backbone": True},
                max_steps=2,
                batch_size=4,
                eval_interval=2,
                eval_samples=4,
                ckpt_interval=2,
                workers=0,
                threads=1,
            )
        )
    return out


def _sorted(path):
    return pl.read_parquet(path).sort("sample_id", "head", "mode")


def test_recovery_set_is_made_once_and_gives_the_fresh_samples(sim_catalog, frozen_run, tmp_path):
    """The recovery samples are rendered once per data and model shape; read back they are the items
    rendered afresh, and a second predict (another policy of that shape) reuses them."""
    from mimic_core.train.predict import ensure_recovery_set, recovery_items, resolve_checkpoint

    policy, _, _ = load_checkpoint(resolve_checkpoint(frozen_run))
    cfg = DataConfig.for_model(policy.config.history, policy.config.image_size)
    ds = PolicyDataset(sim_catalog, "test", cfg)
    folder, made = ensure_recovery_set(ds, 0.3, tmp_path / "cache")
    assert made and (folder / "index.parquet").is_file()
    assert ensure_recovery_set(ds, 0.3, tmp_path / "cache") == (folder, False)
    assert ensure_recovery_set(ds, 0.4, tmp_path / "cache")[0] != folder  # another alpha, another set
    fresh = {it["meta"]["sample_id"]: it for it in recovery_items(ds, 0.3)}
    back = PolicyDataset(sim_catalog, "test", cfg, expansions=folder)
    assert back.n_corrective == len(fresh) > 0
    ds.attach_expansions(folder)  # the same samples, attached to the dataset already open
    assert ds.corrective.equals(back.corrective) and ds.n_corrective == back.n_corrective
    for j in range(back.n_corrective):
        it = back[back.n_regular + j]
        want = fresh[it["meta"]["sample_id"]]
        for k in ("images", "ego", "frame_dt", "goal", "future", "valid"):
            np.testing.assert_array_equal(it[k], want[k])
        assert it["meta"] == want["meta"]


def test_cached_features_give_the_same_predictions(sim_catalog, frozen_run, tmp_path):
    fast = predict(frozen_run, sim_catalog, tmp_path / "a" / "P.parquet", split="test", recovery=True, alpha=0.3)
    slow = predict(
        frozen_run,
        sim_catalog,
        tmp_path / "b" / "P.parquet",
        split="test",
        recovery=True,
        alpha=0.3,
        cached_features=False,
    )
    assert fast.n_recovery == slow.n_recovery > 0
    a, b = _sorted(fast.predictions), _sorted(slow.predictions)
    assert a.select("sample_id", "head", "mode").equals(b.select("sample_id", "head", "mode"))
    flat = [np.concatenate([np.asarray(t) for t in df["traj"].to_list()]) for df in (a, b)]
    np.testing.assert_allclose(flat[0], flat[1], atol=1e-5)
    np.testing.assert_allclose(a["score"].to_numpy(), b["score"].to_numpy(), atol=1e-5)
    assert pl.read_parquet(fast.samples).sort("sample_id").equals(pl.read_parquet(slow.samples).sort("sample_id"))
