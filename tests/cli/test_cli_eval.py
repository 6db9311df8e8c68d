"""`mimic eval` and `mimic baseline`: help, one-line errors, the table, --json, --per-sample, baselines end to end."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
import pytest

from mimic_core.eval.contract import write_predictions, write_samples
from mimic_viz.cli import main

STEPS = np.arange(1, 41, dtype=np.float64)


def _path(dy: float, steps: int = 40) -> list[list[float]]:
    """Straight ahead at 5 m/s, shifted sideways by dy: its error to the ground truth is |dy| everywhere."""
    return [[float(k), dy, 0.0] for k in STEPS[:steps]]


@pytest.fixture()
def files(tmp_path):
    """Two samples (regular, recovery), two final modes each and a QF mode; v, w for the baselines."""
    gt = np.stack([np.stack([STEPS, np.zeros(40), np.zeros(40)], -1)] * 2)
    samples = write_samples(tmp_path / "SAMPLES.parquet", {
        "sample_id": ["a", "b"], "log": ["x.mcap"] * 2, "t_ns": [0, 10**9], "frame": [0, 20],
        "split": ["test"] * 2, "subset": ["regular", "recovery"], "behavior": ["straight", "straight"],
        "gt": gt, "valid": np.ones((2, 40), bool), "v": [5.0, 5.0], "w": [0.0, 0.0],
        "goal_d": [100.0, 100.0], "goal_cos": [1.0, 1.0], "goal_sin": [0.0, 0.0],
    }, {"catalog_hash": "c1"})
    rows = []
    for sid, t, modes in (("a", 0, [(0.9, 0.2), (0.1, 3.0)]), ("b", 10**9, [(0.8, 2.0), (0.7, 0.5)])):
        for m, (score, dy) in enumerate(modes):
            rows.append({"sample_id": sid, "log": "x.mcap", "t_ns": t, "head": "final", "mode": m, "anchor": -1,
                         "score": score, "traj": _path(dy)})
        rows.append({"sample_id": sid, "log": "x.mcap", "t_ns": t, "head": "QF", "mode": 0, "anchor": -1,
                     "score": 1.0, "traj": _path(0.4, 10)})
    preds = write_predictions(tmp_path / "PREDICTIONS.parquet", rows, {"config_hash": "m1", "catalog_hash": "c1"})
    return preds, samples


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _one_error_line(err: str, path) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {path}: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("cmd", ["eval", "baseline"])
def test_help_has_an_example(capsys, cmd):
    rc, out, err = run(capsys, cmd, "--help")
    assert rc == 0, err
    assert "Example" in out
    assert ("--json" if cmd == "eval" else "--out") in out


def test_eval_missing_file_is_one_error_line(capsys, tmp_path, files):
    missing = tmp_path / "missing.parquet"
    rc, out, err = run(capsys, "eval", missing, "--samples", files[1])
    assert rc == 1 and out == ""
    assert "no such file" in _one_error_line(err, missing)
    rc, out, err = run(capsys, "eval", files[0], "--samples", missing, "--json")
    assert rc == 1 and out == ""
    _one_error_line(err, missing)


def test_eval_table(capsys, files):
    rc, out, err = run(capsys, "eval", files[0], "--samples", files[1])
    assert rc == 0, err
    for text in ("minADE_1s", "minFDE_1s", "mAP", "L2_1s", "L2_2s", "regular", "recovery", "all", "config m1"):
        assert text in out, text
    assert "L2_8s" not in out and "QF" not in out
    # regular: a's best mode 0.2 m off; recovery: b's best-scoring mode 2.0 m off, its closest 0.5 m
    row = next(ln for ln in out.splitlines() if "recovery" in ln)
    assert "0.500" in row and "2.000" in row
    rc, out, _ = run(capsys, "eval", files[0], "--samples", files[1], "--long", "--heads")
    assert rc == 0 and "L2_8s" in out and "QF" in out


def test_eval_json_and_per_sample(capsys, tmp_path, files):
    errors = tmp_path / "errors.parquet"
    rc, out, err = run(capsys, "eval", files[0], "--samples", files[1], "--json", "--heads", "--per-sample", errors)
    assert rc == 0, err
    d = json.loads(out)
    assert list(d) == ["regular", "recovery", "all"]
    assert d["regular"]["minADE_1s"] == pytest.approx(0.2, abs=1e-6)
    assert d["recovery"]["minFDE_1s"] == pytest.approx(0.5, abs=1e-6)
    assert d["recovery"]["L2_2s"] == pytest.approx(2.0, abs=1e-6)
    # mAP over both samples: 0.9 TP (a), 0.8 FP (b, mode 0), 0.7 TP (b, mode 1), 0.1 FP -> 0.5 * 1 + 0.5 * 2/3
    assert d["all"]["mAP"] == pytest.approx(0.5 + 1 / 3)
    assert d["all"]["samples"] == 2
    assert d["all"]["heads"]["QF"]["L2_2s"] == pytest.approx(0.4, abs=1e-6)
    assert "L2_4s" not in d["all"]["heads"]["QF"]
    t = pl.read_parquet(errors)
    assert t["sample_id"].to_list() == ["a", "b"] and t["best_mode"].to_list() == [0, 0]
    assert t["minADE_1s"].to_list() == pytest.approx([0.2, 0.5], abs=1e-6)


def test_eval_bad_input_names_the_first_bad_row(capsys, tmp_path, files):
    df = pl.read_parquet(files[0])
    bad = tmp_path / "bad.parquet"
    df.with_columns(pl.when(pl.int_range(pl.len()) == 4).then(pl.lit("nobody")).otherwise(pl.col("sample_id"))
                    .alias("sample_id")).write_parquet(bad)
    rc, out, err = run(capsys, "eval", bad, "--samples", files[1])
    assert rc == 1 and out == ""
    line = _one_error_line(err, bad)
    assert "row 4 (sample_id 'nobody', head 'final', mode 1): sample_id is not in SAMPLES" in line
    nan = tmp_path / "nan.parquet"
    traj = df["traj"].to_list()
    traj[1][7][0] = float("nan")
    df.with_columns(pl.Series("traj", traj, dtype=df.schema["traj"])).write_parquet(nan)
    rc, out, err = run(capsys, "eval", nan, "--samples", files[1])
    assert rc == 1 and "row 1 (sample_id 'a', head 'final', mode 1): traj has NaN" in _one_error_line(err, nan)


@pytest.mark.parametrize("kind", ["cv", "goal-line"])
def test_baseline_then_eval(capsys, tmp_path, files, kind):
    out_path = tmp_path / f"{kind}.parquet"
    rc, out, err = run(capsys, "baseline", kind, files[1], "--out", out_path)
    assert rc == 0, err
    assert str(out_path) in out
    rc, out, err = run(capsys, "eval", out_path, "--samples", files[1], "--json", "--long")
    assert rc == 0, err
    d = json.loads(out)["all"]
    # both samples drive straight at 5 m/s: both baselines are exact
    for name in ("minADE_1s", "minFDE_1s", "L2_1s", "L2_8s"):
        assert d[name] == pytest.approx(0.0, abs=1e-5), name
    assert d["mAP"] == 1.0


def test_baseline_usage_and_missing_columns(capsys, tmp_path, files):
    rc, _out, err = run(capsys, "baseline", "nope", files[1], "--out", tmp_path / "p.parquet")
    assert rc == 2 and "cv, goal-line" in err
    bare = tmp_path / "bare.parquet"
    pl.read_parquet(files[1]).drop("w").write_parquet(bare)
    rc, _out, err = run(capsys, "baseline", "cv", bare, "--out", tmp_path / "p.parquet")
    assert rc == 1 and "needs the optional SAMPLES column(s) w" in _one_error_line(err, bare)
    assert not (tmp_path / "p.parquet").exists()
