"""`mimic train`: --help, one-line errors, a short run, refusing to overwrite it, resuming it."""

from __future__ import annotations

import json

from policyhelpers import help_has_example, one_line_error, run


def test_help_has_an_example(capsys):
    help_has_example(capsys, "train")


def test_bad_path_and_preset_are_one_line(capsys, policy_catalog, tmp_path):
    missing = tmp_path / "missing.parquet"
    rc, _, err = run(
        capsys, "train", "--preset", "tiny", "--catalog", missing, "--out", tmp_path / "run", "--max-steps", "1"
    )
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
    rc, out, err = run(
        capsys,
        "train",
        "--preset",
        "tiny",
        "--catalog",
        policy_catalog,
        "--out",
        run_dir,
        "--max-steps",
        "4",
        "--batch-size",
        "4",
        "--eval-interval",
        "2",
        "--ckpt-interval",
        "2",
        "--workers",
        "0",
        "--threads",
        "1",
        "--anchors",
        anchors,
        "--json",
    )
    assert rc == 0, err
    d = json.loads(out)
    assert d["step"] == 4 and d["val_loss"] > 0 and (run_dir / "checkpoints" / "latest").is_file()
    rc, _, err = run(capsys, "train", "--preset", "tiny", "--catalog", policy_catalog, "--out", run_dir)
    assert rc == 1 and "--resume" in err
    rc, out, err = run(
        capsys,
        "train",
        "--catalog",
        policy_catalog,
        "--out",
        run_dir,
        "--max-steps",
        "6",
        "--resume",
        "--workers",
        "0",
        "--threads",
        "1",
        "--json",
    )
    assert rc == 0, err
    assert json.loads(out)["step"] == 6


def _weights(run_dir, step):
    from safetensors.torch import load_file

    return load_file(str(run_dir / "checkpoints" / f"step_{step:06d}" / "model.safetensors"))


def _metrics(run_dir) -> list[dict]:
    import csv

    with open(run_dir / "metrics.csv") as f:
        return list(csv.DictReader(f))


def test_ddp_two_gloo_processes_train_what_one_process_trains_and_resume(capsys, policy_catalog, tmp_path):
    """`mimic train --ddp 2` for 3 steps, then torchrun itself resumes it to step 6, against one process run and
    resumed the same way: the weights, losses and validation are a single process's for the same global batch
    (token masks included), written once."""
    import os
    import subprocess
    import sys
    import warnings

    import numpy as np
    import torch

    from mimic_core.train.loop import TrainConfig, train

    one = tmp_path / "one"
    cfg = TrainConfig(
        catalog=str(policy_catalog),
        out=str(one),
        preset="tiny",
        max_steps=3,
        batch_size=4,
        eval_interval=3,
        ckpt_interval=3,
        warmup_steps=2,
        threads=1,
        seed=3,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        train(cfg)
        train(TrainConfig(catalog=cfg.catalog, out=cfg.out, max_steps=6), resume=True)
    ddp = tmp_path / "ddp"
    rc, out, err = run(
        capsys,
        "train",
        "--ddp",
        "2",
        "--preset",
        "tiny",
        "--catalog",
        policy_catalog,
        "--out",
        ddp,
        "--max-steps",
        "3",
        "--batch-size",
        "4",
        "--eval-interval",
        "3",
        "--ckpt-interval",
        "3",
        "--warmup",
        "2",
        "--threads",
        "1",
        "--seed",
        "3",
        "--json",
    )
    assert rc == 0, err
    d = json.loads(out)
    assert d["step"] == 3 and d["processes"] == 2 and d["val_loss"] > 0
    assert json.loads((ddp / "run.json").read_text())["processes"] == 2
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--standalone",
            "--nproc-per-node=2",
            "-m",
            "mimic_core.train",
            "--out",
            str(ddp),
            "--resume",
            "--max-steps",
            "6",
            "--json",
            "--progress",
            "none",
        ],
        capture_output=True,
        text=True,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    assert json.loads(done.stdout.strip().splitlines()[-1])["step"] == 6

    for step in (3, 6):
        a, b = _weights(one, step), _weights(ddp, step)
        assert a.keys() == b.keys()
        for k in a:  # AdamW magnifies float-rounding differences of near-zero gradients a little
            torch.testing.assert_close(b[k], a[k], atol=2e-4, rtol=1e-3, msg=k)
    ma, mb = _metrics(one), _metrics(ddp)
    assert [r["step"] for r in mb] == [r["step"] for r in ma] == ["3", "6"]  # rank 0 alone writes
    for col in ("train_loss", "val_loss", "val_minade_1s"):
        np.testing.assert_allclose([float(r[col]) for r in mb], [float(r[col]) for r in ma], rtol=1e-4)
    assert sorted(p.name for p in (ddp / "checkpoints").iterdir()) == ["latest", "step_000003", "step_000006"]


def test_ddp_needs_a_batch_that_divides_by_the_processes(capsys, policy_catalog, tmp_path):
    rc, out, err = run(
        capsys,
        "train",
        "--ddp",
        "2",
        "--preset",
        "tiny",
        "--catalog",
        policy_catalog,
        "--out",
        tmp_path / "run",
        "--batch-size",
        "3",
    )
    assert rc == 1 and out == ""
    one_line_error(err, "train config")
    assert "batch_size=3 must divide by the 2 processes" in err and not (tmp_path / "run").exists()


def test_ddp_a_failing_run_is_the_processes_one_error_line(capsys, tmp_path):
    missing = tmp_path / "missing.parquet"
    rc, _out, err = run(
        capsys,
        "train",
        "--ddp",
        "1",
        "--preset",
        "tiny",
        "--catalog",
        missing,
        "--out",
        tmp_path / "run",
        "--max-steps",
        "1",
    )
    assert rc == 1
    one_line_error(err, str(missing))  # the launcher's own failure report stays out of the way


def test_regression_baseline_trains_predicts_one_final_mode_and_is_scored(capsys, policy_catalog, tmp_path):
    """--arch citywalker: the run's checkpoint records the architecture; mimic predict writes one `final`
    mode per sample (no per-head rows) and mimic eval scores it."""
    import polars as pl

    run_dir = tmp_path / "cw"
    rc, _, err = run(
        capsys,
        "train",
        "--preset",
        "tiny",
        "--arch",
        "citywalker",
        "--catalog",
        policy_catalog,
        "--out",
        run_dir,
        "--max-steps",
        "2",
        "--batch-size",
        "4",
        "--eval-interval",
        "2",
        "--ckpt-interval",
        "2",
        "--threads",
        "1",
        "--json",
    )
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
    rc, _, err = run(
        capsys, "train", "--preset", "tiny", "--arch", "gnm", "--catalog", policy_catalog, "--out", tmp_path / "bad"
    )
    assert rc == 1 and "architecture='gnm'" in err
    one_line_error(err, "model config")


#: TrainConfig fields with no `mimic train` option of their name: ``model`` is given field by field
#: (``--model FIELD=VALUE``, plus ``--arch`` for its architecture)
NO_OPTION = {"model"}


def test_every_train_config_field_is_an_option_with_its_default():
    import inspect
    from dataclasses import MISSING, fields

    from mimic_core.train.config import TrainConfig
    from mimic_viz.commands.train import train_cmd

    params = inspect.signature(train_cmd).parameters
    for f in fields(TrainConfig):
        if f.name in NO_OPTION:
            continue
        assert f.name in params, f"TrainConfig.{f.name} has no `mimic train` option"
        default = params[f.name].default.default
        if f.default is MISSING:
            assert default is ..., f"--{f.name} must be required (TrainConfig.{f.name} has no default)"
        else:
            assert default == f.default and type(default) is type(f.default), (
                f"--{f.name} defaults to {default!r}, TrainConfig.{f.name} to {f.default!r}"
            )
