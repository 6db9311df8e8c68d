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
