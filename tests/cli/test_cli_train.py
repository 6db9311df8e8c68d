"""`mimic train`: --help, one-line errors, a short run, refusing to overwrite it, resuming it."""

from __future__ import annotations

import json

from policyhelpers import help_has_example, one_line_error, run


def test_help_has_an_example(capsys):
    help_has_example(capsys, "train")


def test_bad_path_and_preset_are_one_line(capsys, policy_catalog, tmp_path):
    missing = tmp_path / "missing.parquet"
    rc, _, err = run(capsys, "train", "--preset", "tiny", "--catalog", missing, "--out", tmp_path / "run",
                     "--max-steps", "1")
    assert rc == 1
    one_line_error(err, str(missing))
    rc, _, err = run(capsys, "train", "--preset", "huge", "--catalog", policy_catalog, "--out", tmp_path / "r")
    assert rc == 1 and "preset='huge'" in err
    one_line_error(err, "model config")


def test_train_then_resume(capsys, policy_catalog, tmp_path):
    anchors = tmp_path / "anchors.safetensors"
    rc, _, err = run(capsys, "anchors", policy_catalog, "--out", anchors, "--preset", "tiny")
    assert rc == 0, err
    run_dir = tmp_path / "run"
    rc, out, err = run(capsys, "train", "--preset", "tiny", "--catalog", policy_catalog, "--out", run_dir,
                       "--max-steps", "4", "--batch-size", "4", "--eval-interval", "2", "--ckpt-interval", "2",
                       "--workers", "0", "--threads", "1", "--anchors", anchors, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["step"] == 4 and d["val_loss"] > 0 and (run_dir / "checkpoints" / "latest").is_file()
    rc, _, err = run(capsys, "train", "--preset", "tiny", "--catalog", policy_catalog, "--out", run_dir)
    assert rc == 1 and "--resume" in err
    rc, out, err = run(capsys, "train", "--catalog", policy_catalog, "--out", run_dir, "--max-steps", "6", "--resume",
                       "--workers", "0", "--threads", "1", "--json")
    assert rc == 0, err
    assert json.loads(out)["step"] == 6


def test_regression_baseline_trains_predicts_one_final_mode_and_is_scored(capsys, policy_catalog, tmp_path):
    """--arch citywalker: the run's checkpoint records the architecture; mimic predict writes one `final`
    mode per sample (no per-head rows) and mimic eval scores it."""
    import polars as pl

    run_dir = tmp_path / "cw"
    rc, _, err = run(capsys, "train", "--preset", "tiny", "--arch", "citywalker", "--catalog", policy_catalog,
                     "--out", run_dir, "--max-steps", "2", "--batch-size", "4", "--eval-interval", "2",
                     "--ckpt-interval", "2", "--threads", "1", "--json")
    assert rc == 0, err
    ckpt = run_dir / "checkpoints" / "step_000002"
    assert json.loads((ckpt / "config.json").read_text())["model_config"]["architecture"] == "citywalker"
    preds = tmp_path / "eval" / "PREDICTIONS.parquet"
    rc, _, err = run(capsys, "predict", run_dir, policy_catalog, "--split", "val", "--out", preds, "--json")
    assert rc == 0, err
    df = pl.read_parquet(preds)
    samples = pl.read_parquet(preds.with_name("SAMPLES.parquet"))
    assert df["head"].unique().to_list() == ["final"] and df.height == samples.height
    assert (df["mode"] == 0).all() and (df["score"] == 1.0).all() and (df["traj"].list.len() == 40).all()
    rc, out, err = run(capsys, "eval", preds, "--samples", preds.with_name("SAMPLES.parquet"), "--json")
    assert rc == 0, err
    assert json.loads(out)["regular"]["minADE_1s"] > 0
    rc, _, err = run(capsys, "train", "--preset", "tiny", "--arch", "gnm", "--catalog", policy_catalog,
                     "--out", tmp_path / "bad")
    assert rc == 1 and "architecture='gnm'" in err
    one_line_error(err, "model config")
