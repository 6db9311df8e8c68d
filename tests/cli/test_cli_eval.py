"""`mimic eval`: help, one-line errors, the table, --json, --per-sample, bad input."""

from __future__ import annotations

import json

import polars as pl
import pytest
from clihelpers import check_help_and_example
from evalhelpers import _one_error_line, make_files, run


@pytest.fixture()
def files(tmp_path):
    return make_files(tmp_path)


@pytest.mark.parametrize("cmd", ["eval"])
def test_help_has_an_example(capsys, cmd):
    check_help_and_example(capsys, cmd)
    rc, out, err = run(capsys, cmd, "--help")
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
    df.with_columns(
        pl.when(pl.int_range(pl.len()) == 4).then(pl.lit("nobody")).otherwise(pl.col("sample_id")).alias("sample_id")
    ).write_parquet(bad)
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
