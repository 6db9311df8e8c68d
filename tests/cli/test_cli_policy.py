"""`mimic cache | anchors | train | predict | export`: --help, one-line errors on bad paths, the happy path."""

from __future__ import annotations

import json
import warnings

import polars as pl
import pytest

from mimic_viz.cli import main

POLICY_COMMANDS = ("cache", "anchors", "train", "predict", "export")


@pytest.fixture(scope="module")
def catalog(tmp_path_factory):
    """Two 60 s simulated logs (64x36) and their catalog."""
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_logs

    d = tmp_path_factory.mktemp("cli_policy")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(d / "logs", 2, 60.0, seed=2, size=(64, 36))
        curate([d / "logs"], d / "catalog.parquet")
    return d / "catalog.parquet"


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


def _one_line_error(err: str, start: str) -> None:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {start}"), err
    assert "Traceback" not in err


@pytest.mark.parametrize("name", POLICY_COMMANDS)
def test_help_has_an_example(capsys, name):
    rc, out, _ = run(capsys, name, "--help")
    assert rc == 0 and "Example: mimic " + name in " ".join(out.split())


@pytest.mark.parametrize("argv", [
    ("cache", "{missing}", "--size", "32"),
    ("anchors", "{missing}", "--out", "{tmp}/a.safetensors"),
    ("train", "--preset", "tiny", "--catalog", "{missing}", "--out", "{tmp}/run", "--max-steps", "1"),
    ("predict", "{tmp}/no_run", "{missing}", "--out", "{tmp}/P.parquet"),
    ("export", "{tmp}/no_run", "--onnx", "{tmp}/onnx"),
])
def test_bad_paths_are_one_line_errors(capsys, tmp_path, argv):
    missing = tmp_path / "missing.parquet"
    args = [a.format(missing=missing, tmp=tmp_path) for a in argv]
    rc, _out, err = run(capsys, *args)
    assert rc == 1, err
    first = str(tmp_path / "no_run") if argv[0] in ("predict", "export") else str(missing)
    _one_line_error(err, first)


def test_bad_values_are_one_line_errors(capsys, catalog, tmp_path):
    rc, _, err = run(capsys, "train", "--preset", "huge", "--catalog", catalog, "--out", tmp_path / "r")
    assert rc == 1 and "preset='huge'" in err
    _one_line_error(err, "model config")
    rc, _, err = run(capsys, "anchors", catalog, "--out", tmp_path / "a.npz")
    assert rc == 1
    _one_line_error(err, f"{tmp_path / 'a.npz'}: the anchors file must end in .safetensors")


def test_cache_anchors_train_predict_export(capsys, catalog, tmp_path):
    rc, out, err = run(capsys, "cache", catalog, "--size", "64", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert [x["log"] for x in d["logs"]] == ["log_000.mcap", "log_001.mcap"] and all(x["built"] for x in d["logs"])
    rc, out, _ = run(capsys, "cache", catalog, "--size", "64")
    assert rc == 0 and out.count("up to date") == 2

    rc, out, err = run(capsys, "anchors", catalog, "--out", tmp_path / "anchors.safetensors", "--preset", "tiny",
                       "--json")
    assert rc == 0, err
    assert json.loads(out)["k"] == 8 and (tmp_path / "anchors.safetensors").is_file()

    run_dir = tmp_path / "run"
    rc, out, err = run(capsys, "train", "--preset", "tiny", "--catalog", catalog, "--out", run_dir, "--max-steps", "4",
                       "--batch-size", "4", "--eval-interval", "2", "--ckpt-interval", "2", "--workers", "0",
                       "--threads", "1", "--anchors", tmp_path / "anchors.safetensors", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["step"] == 4 and d["val_loss"] > 0 and (run_dir / "checkpoints" / "latest").is_file()
    rc, _, err = run(capsys, "train", "--preset", "tiny", "--catalog", catalog, "--out", run_dir)
    assert rc == 1 and "--resume" in err
    rc, out, err = run(capsys, "train", "--catalog", catalog, "--out", run_dir, "--max-steps", "6", "--resume",
                       "--workers", "0", "--threads", "1", "--json")
    assert rc == 0, err
    assert json.loads(out)["step"] == 6

    pred = tmp_path / "p" / "PREDICTIONS.parquet"
    rc, out, err = run(capsys, "predict", run_dir, catalog, "--split", "val", "--out", pred, "--json")
    assert rc == 0, err
    d = json.loads(out)
    samples = pl.read_parquet(d["samples"])
    assert d["n_samples"] == samples.height > 0 and set(samples["split"]) == {"val"}
    assert pl.read_parquet(pred)["sample_id"].n_unique() == samples.height

    rc, out, err = run(capsys, "export", run_dir, "--onnx", tmp_path / "onnx", "--json")
    assert rc == 0, err
    d = json.loads(out)
    names = {f.rsplit("/", 1)[-1] for f in d["files"]}
    assert {"frame_encoder.onnx", "decoder.onnx"} <= names and d["checkpoint"].endswith("step_000006")
