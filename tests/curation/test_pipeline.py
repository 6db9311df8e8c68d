"""Curation on crafted state logs: each quirk and each class, exactly where it was put."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl
import pytest

from mimic_core.curation import CurationConfig, curate, curate_log, scan_catalog
from mimic_core.curation.audit import audit_labels
from mimic_core.curation.smoothing import sample_window, smooth_window
from mimic_core.curation.stats import catalog_stats
from mimic_core.errors import ConfigError
from mimic_core.io import open_log
from mimic_core.io.synthetic import T0_NS, write_state_log

HZ = 20
DT = 1.0 / HZ


def _integrate(v, w, yaw0=0.0):
    yaw = yaw0 + np.concatenate([[0.0], np.cumsum(w[:-1] * DT)])
    x = np.concatenate([[0.0], np.cumsum(v[:-1] * np.cos(yaw[:-1]) * DT)])
    y = np.concatenate([[0.0], np.cumsum(v[:-1] * np.sin(yaw[:-1]) * DT)])
    return x, y, yaw


def _log(tmp_path, name, v, w, *, yaw_rec=None, gps_offset=None, w_rec=None, yaw0=0.0, seed=0):
    n = len(v)
    t = T0_NS + np.arange(n, dtype=np.int64) * (10**9 // HZ)
    x, y, yaw = _integrate(np.asarray(v, float), np.asarray(w, float), yaw0)
    rng = np.random.default_rng(seed)
    gi = np.arange(0, n, 4)
    gps = np.stack([x[gi], y[gi]], 1) + rng.normal(0, 0.3, (len(gi), 2))
    if gps_offset is not None:
        gps += gps_offset[gi]
    path = tmp_path / name
    write_state_log(
        path, t, x, y, yaw if yaw_rec is None else yaw_rec, v, w if w_rec is None else w_rec, gps_t_ns=t[gi], gps_en=gps
    )
    return path, t, x, y, yaw


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def _at(df, t_ns):
    return df.filter(pl.col("t_ns") == int(df["t_ns"][int(np.argmin(np.abs(df["t_ns"].to_numpy() - t_ns)))]))


def test_classes_straight_turn_stop_reverse(tmp_path):
    n = 60 * HZ
    v = np.full(n, 1.2)
    w = np.zeros(n)
    w[10 * HZ : 14 * HZ] = 0.5  # ~115 deg left turn over 4 s
    w[25 * HZ : 29 * HZ] = -0.5  # right turn
    v[38 * HZ : 46 * HZ] = 0.0  # stop 8 s
    v[50 * HZ : 55 * HZ] = -0.8  # reverse 5 s
    path, t, *_ = _log(tmp_path, "classes.mcap", v, w)
    df = curate_log(path)
    assert df.height == pytest.approx(60 * 5, abs=2)
    assert _at(df, t[2 * HZ])["behavior"][0] == "straight"
    assert _at(df, t[9 * HZ])["behavior"][0] == "turn_left"
    assert _at(df, t[24 * HZ])["behavior"][0] == "turn_right"
    assert _at(df, t[40 * HZ])["behavior"][0] == "stopped"
    assert _at(df, t[50 * HZ])["behavior"][0] == "reversing"
    # reversing is also flagged abnormal, and never kept for training
    r = _at(df, t[52 * HZ])
    assert r["abnormal"][0] and r["abnormal_kind"][0] == "reversing" and not r["keep"][0]


def test_heading_flip_does_not_flip_the_class_and_is_flagged(tmp_path):
    n = 40 * HZ
    v = np.full(n, 1.3)
    w = np.zeros(n)
    x, y, yaw = _integrate(v, w, yaw0=np.pi - 0.05)
    yaw_rec = yaw.copy()
    yaw_rec[10 * HZ : 10 * HZ + 12] += np.pi  # 0.6 s flipped
    path, t, *_ = _log(tmp_path, "flip.mcap", v, w, yaw_rec=yaw_rec, yaw0=np.pi - 0.05)
    df = curate_log(path)
    near = df.filter((pl.col("t_ns") > t[8 * HZ]) & (pl.col("t_ns") < t[12 * HZ]))
    assert (near["behavior"] == "straight").all()
    flagged = df.filter(pl.col("abnormal_kind") == "heading_flip")["t_ns"].to_numpy()
    assert len(flagged) > 0
    assert flagged.min() >= t[10 * HZ] - 0.6e9 and flagged.max() <= t[10 * HZ + 12] + 0.6e9
    assert not df.filter(pl.col("t_ns") < t[8 * HZ])["abnormal"].any()


def test_spin_while_stationary_is_flagged_and_not_a_turn(tmp_path):
    n = 40 * HZ
    v = np.full(n, 1.2)
    v[15 * HZ : 25 * HZ] = 0.0
    w = np.zeros(n)
    x, y, yaw = _integrate(v, w)
    yaw_rec, w_rec = yaw.copy(), w.copy()
    k = np.arange(3 * HZ)
    tri = 1.0 * DT * np.where(k < 1.5 * HZ, k, 3 * HZ - k)  # up 1.5 s, back down
    yaw_rec[17 * HZ : 20 * HZ] += tri
    w_rec[17 * HZ : 20 * HZ] = np.where(k < 1.5 * HZ, 1.0, -1.0)
    path, t, *_ = _log(tmp_path, "spin.mcap", v, w, yaw_rec=yaw_rec, w_rec=w_rec)
    df = curate_log(path)
    spin = df.filter(pl.col("abnormal_kind") == "spin_in_place")["t_ns"].to_numpy()
    assert len(spin) >= 10
    assert spin.min() >= t[17 * HZ] - 0.6e9 and spin.max() <= t[20 * HZ] + 0.6e9
    assert (
        not df.filter((pl.col("t_ns") > t[11 * HZ]) & (pl.col("t_ns") < t[13 * HZ]))["behavior"]
        .is_in(["turn_left", "turn_right"])
        .any()
    )


def test_gps_jump_flagged_and_noise_is_not(tmp_path):
    n = 60 * HZ
    v = np.full(n, 1.2)
    w = np.zeros(n)
    off = np.zeros((n, 2))
    off[30 * HZ : 33 * HZ] = (6.0, -4.0)
    path, t, *_ = _log(tmp_path, "gps.mcap", v, w, gps_offset=off)
    df = curate_log(path)
    jump = df.filter(pl.col("abnormal_kind") == "gps_jump")["t_ns"].to_numpy()
    assert len(jump) >= 12  # 3 s at 5 Hz, plus the margin
    assert jump.min() >= t[30 * HZ] - 0.6e9 and jump.max() <= t[33 * HZ] + 0.6e9
    assert df.filter(pl.col("abnormal"))["abnormal_kind"].unique().to_list() == ["gps_jump"]


def test_goals_balancing_weights_and_catalog(tmp_path):
    n = 60 * HZ
    v = np.full(n, 1.2)
    w = np.where((np.arange(n) // (8 * HZ)) % 2 == 1, 0.3, 0.0)
    p1, *_ = _log(tmp_path, "a.mcap", v, w)
    p2, *_ = _log(tmp_path, "b.mcap", v, -w, seed=1)
    cat = tmp_path / "cat.parquet"
    cfg = CurationConfig(straight_keep=0.3)
    res = curate([tmp_path], cat, cfg)
    assert sorted(res.processed) == ["a.mcap", "b.mcap"] and not res.failed  # keys: paths under the folder
    df = pl.read_parquet(cat)
    # goals: ego-frame unit direction, distance consistent with (x, y)
    assert np.allclose(df["goal_cos"] ** 2 + df["goal_sin"] ** 2, 1.0)
    d = np.hypot(df["goal_x"] - df["x"], df["goal_y"] - df["y"])
    assert np.allclose(d, df["goal_d"], atol=1e-6)
    ahead = df.filter(pl.col("goal_strategy") == "ahead")
    assert ahead.height > 0 and df.filter(pl.col("goal_strategy") == "segment").height > 0
    assert (ahead.filter(pl.col("full_window"))["goal_d"] >= 5 * 0.2 * 1.2 - 0.05).all()
    # balancing: straight downsampled, others kept; weights inverse to class frequency among kept
    full = df.filter(pl.col("full_window") & ~pl.col("abnormal"))
    straight = full.filter(pl.col("behavior") == "straight")
    assert 0.15 < straight["keep"].mean() < 0.45
    assert full.filter(pl.col("behavior") != "straight")["keep"].all()
    kept = df.filter(pl.col("keep"))
    per_class = kept.group_by("behavior").agg(pl.col("weight").sum())
    assert np.allclose(per_class["weight"].to_numpy(), per_class["weight"][0], rtol=1e-6)
    assert (df.filter(~pl.col("keep"))["weight"] == 0).all()
    assert set(df["split"].unique()) <= {"train", "val", "test"}
    assert df.group_by("log").agg(pl.col("split").n_unique())["split"].max() == 1
    # re-running skips both logs; a changed log is redone
    res2 = curate([tmp_path], cat, cfg)
    assert res2.processed == [] and sorted(res2.skipped) == ["a.mcap", "b.mcap"]
    _log(tmp_path, "b.mcap", v * 1.1, -w, seed=1)
    res3 = curate([tmp_path], cat, cfg)
    assert [p.rsplit("/", 1)[-1] for p in res3.processed] == ["b.mcap"] and res3.skipped == ["a.mcap"]
    assert pl.read_parquet(cat).height == df.height
    stats = catalog_stats(scan_catalog(cat))
    assert stats["logs"] == 2 and stats["hours"] == pytest.approx(2 * 59.95 / 3600, rel=1e-3)
    assert sum(stats["classes_after_balancing"].values()) == stats["kept"]


def test_a_log_curated_under_older_rules_is_curated_again(tmp_path):
    # A change to curation's rules (not its settings) reaches a catalog already there: rows of another rules
    # version, or of a catalog from before the column, are redone; the experiment names its data the old
    # way for such a catalog, so runs named after it keep their names.
    from mimic_core.curation.catalog import RULES_VERSION
    from mimic_core.experiment.run import catalog_content

    n = 20 * HZ
    _log(tmp_path, "a.mcap", np.full(n, 1.0), np.zeros(n))
    _log(tmp_path, "b.mcap", np.full(n, 0.8), np.full(n, 0.1), seed=1)
    cat = tmp_path / "cat.parquet"
    curate([tmp_path], cat)
    df = pl.read_parquet(cat)
    assert (df["rules_version"] == RULES_VERSION).all()
    assert [len(r) for r in catalog_content(cat)] == [4, 4]
    older = df.with_columns(
        pl.when(pl.col("log") == "a.mcap").then(pl.lit("0")).otherwise("rules_version").alias("rules_version")
    )
    older.write_parquet(cat)
    res = curate([tmp_path], cat)
    assert res.processed == ["a.mcap"] and res.skipped == ["b.mcap"]
    assert (pl.read_parquet(cat)["rules_version"] == RULES_VERSION).all()
    df.drop("rules_version").write_parquet(cat)  # a catalog written before the column
    assert [len(r) for r in catalog_content(cat)] == [3, 3]
    res = curate([tmp_path], cat)
    assert sorted(res.processed) == ["a.mcap", "b.mcap"] and not res.skipped
    after = pl.read_parquet(cat)
    assert after.columns == df.columns and after.height == df.height
    assert after.drop("rules_version").equals(df.drop("rules_version"))  # the same rules, the same rows


@pytest.mark.parametrize("workers", [1, 2])
def test_bad_log_is_reported_and_others_processed(tmp_path, workers):
    n = 20 * HZ
    _log(tmp_path, "good.mcap", np.full(n, 1.0), np.zeros(n))
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file at all")
    from mimic_core.io.writer import LogWriter

    with LogWriter(tmp_path / "nocam.mcap") as w:  # a valid log that fails in the worker
        for k in range(5):
            w.write_odometry(k * 50_000_000, 0.1 * k, 0.0, 0.0, 1.0, 0.0)
    res = curate([tmp_path], tmp_path / "cat.parquet", workers=workers)
    assert [p.rsplit("/", 1)[-1] for p in res.processed] == ["good.mcap"]
    failed = dict(res.failed)
    assert sorted(failed) == ["bad.mcap", "nocam.mcap"] and "not an MCAP file" in failed["bad.mcap"]
    assert "no camera" in failed["nocam.mcap"] and failed["nocam.mcap"].startswith(str(tmp_path / "nocam.mcap"))


def test_a_run_where_no_log_curates_writes_nothing_and_keeps_the_catalog(tmp_path):
    # No empty catalog that stats would report as all zeros; an earlier catalog is not touched, not even the
    # rows of a log that now fails to read.
    from mimic_core.curation.catalog import CATALOG_SCHEMA

    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file at all")
    cat = tmp_path / "cat.parquet"
    res = curate([tmp_path / "bad.mcap"], cat)
    assert res.rows == 0 and len(res.failed) == 1 and res.nothing_curated and not res.written
    assert not cat.exists()
    ref_log = _log(tmp_path, "ref.mcap", np.full(20 * HZ, 1.0), np.zeros(20 * HZ))[0]
    ref = curate_log(ref_log)
    assert pl.DataFrame(schema=CATALOG_SCHEMA).schema == ref.schema  # what a catalog without rows holds
    res = curate([ref_log], cat)
    assert res.written and res.rows == ref.height and catalog_stats(scan_catalog(cat))["logs"] == 1
    before = cat.read_bytes()
    for inputs in ([tmp_path / "bad.mcap"], [ref_log]):
        if inputs == [ref_log]:
            ref_log.write_bytes(b"damaged since")  # a log of the catalog that now fails to read
        res = curate(inputs, cat)
        assert res.nothing_curated and not res.written and cat.read_bytes() == before


def test_two_logs_with_one_name_are_refused(tmp_path):
    # The catalog keys logs by file name; two log_000.mcap from two folders lost one on the next run.
    n = 20 * HZ
    for d in ("a", "b"):
        (tmp_path / d).mkdir()
        _log(tmp_path / d, "log_000.mcap", np.full(n, 1.0), np.zeros(n), seed=ord(d))
    with pytest.raises(ConfigError, match="log_000.mcap"):
        curate([tmp_path / "a", tmp_path / "b"], tmp_path / "cat.parquet")
    assert not (tmp_path / "cat.parquet").exists()


def test_smoothing_constant_speed_same_ends():
    x = np.concatenate([np.linspace(0, 4, 20), np.full(16, 4.0), np.linspace(4, 8, 20)])
    y = 0.1 * x**2
    yaw = np.arctan(0.2 * x)
    s = smooth_window(x, y, yaw)
    steps = np.hypot(np.diff(s[:, 0]), np.diff(s[:, 1]))
    assert steps.std() / steps.mean() < 0.02
    assert np.allclose(s[0], [x[0], y[0], yaw[0]]) and np.allclose(s[-1], [x[-1], y[-1], yaw[-1]])
    assert np.all(np.diff(s[:, 2]) >= -1e-9)  # heading interpolated monotonically along the curve


def test_sample_window_shapes(tmp_path):
    n = 30 * HZ
    path, t, *_ = _log(tmp_path, "w.mcap", np.full(n, 1.0), np.zeros(n))
    cfg = CurationConfig()
    with open_log(path) as log:
        win = sample_window(log, int(t[15 * HZ]), cfg)
    m = cfg.history_frames + cfg.future_frames
    assert win["raw"].shape == (m, 3) and win["smoothed"].shape == (m, 3)
    assert win["valid"].all()


def test_audit_counts(tmp_path):
    df = pl.DataFrame(
        {
            "log": ["a"] * 6,
            "t_ns": [0, 1, 2, 3, 4, 50 * 10**9],
            "behavior": ["straight", "stopped", "straight", "turn_left", "straight", "straight"],
            "truth_behavior": ["straight", "stopped", "turn_left", "turn_left", "straight", "straight"],
            "abnormal": [True, True, False, False, False, False],
            "truth_abnormal": [True, False, True, False, False, False],
            "truth_abnormal_kind": ["gps_jump", None, "spin_in_place", None, None, None],
        }
    )
    a = audit_labels(df)
    assert a["behavior_samples"] == 5 and a["behavior_accuracy"] == pytest.approx(4 / 5)
    assert a["abnormal_recall"] == pytest.approx(0.5) and a["abnormal_precision"] == pytest.approx(0.5)
