"""`mimic predict`: --help, a bad path, predictions that `mimic eval` and `mimic baseline` read."""

from __future__ import annotations

import json

import polars as pl
from policyhelpers import help_has_example, one_line_error, run


def test_help_has_an_example(capsys):
    help_has_example(capsys, "predict")


def test_bad_path_is_one_line(capsys, tmp_path):
    rc, _, err = run(
        capsys, "predict", tmp_path / "no_run", tmp_path / "missing.parquet", "--out", tmp_path / "P.parquet"
    )
    assert rc == 1
    one_line_error(err, str(tmp_path / "no_run"))


def test_predict_then_eval_against_a_baseline(capsys, policy_catalog, policy_run, tmp_path):
    pred = tmp_path / "p" / "PREDICTIONS.parquet"
    rc, out, err = run(capsys, "predict", policy_run, policy_catalog, "--split", "val", "--out", pred, "--json")
    assert rc == 0, err
    d = json.loads(out)
    samples = pl.read_parquet(d["samples"])
    assert d["n_samples"] == samples.height > 0 and set(samples["split"]) == {"val"}
    assert pl.read_parquet(pred)["sample_id"].n_unique() == samples.height
    # the files are the evaluation's contract: mimic eval reads them, and the baselines run on the same samples
    rc, out, err = run(capsys, "eval", pred, "--samples", d["samples"], "--json")
    assert rc == 0, err
    policy = json.loads(out)["regular"]
    assert policy["samples"] == samples.height and policy["minADE_1s"] >= 0
    cv = tmp_path / "p" / "CV.parquet"
    rc, _, err = run(capsys, "baseline", "cv", d["samples"], "--out", cv)
    assert rc == 0, err
    rc, out, err = run(capsys, "eval", cv, "--samples", d["samples"], "--json")
    assert rc == 0, err
    assert json.loads(out)["regular"]["samples"] == samples.height
