"""`mimic failures`: help, bad inputs, the ranked table, a figure and a recording per failure."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import pytest
from clihelpers import assert_one_line_error, best_mode_pixels, check_help_and_example, rrd_rows, run, viz_helpers
from rerun.chunk import RrdReader

SPIKE = 30  # the sample (frame 120, 6 s) whose final modes all drift 2 m further: the worst by far


@pytest.fixture
def policy_dir(tmp_path, cli_log):
    """The CLI log copied beside its hand-made policy files (so the default log search finds it)."""
    log = shutil.copy(cli_log, tmp_path / cli_log.name)
    inputs, frames = viz_helpers().write_policy_files(log, tmp_path, spike=SPIKE)
    assert frames[SPIKE] == 120
    return inputs


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "failures")


def test_a_missing_file_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.parquet"
    rc, out, err = run(capsys, "failures", path)
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)


def test_a_bad_metric_is_one_error_line(capsys, policy_dir):
    rc, _out, err = run(capsys, "failures", policy_dir.per_sample, "--metric", "mAP")
    assert rc == 1
    assert_one_line_error(err, "--metric")
    assert "minFDE_1s" in err


def test_the_worst_samples_as_a_table(capsys, policy_dir):
    rc, out, err = run(capsys, "failures", policy_dir.per_sample, "--top", "3")
    assert rc == 0, err
    lines = [ln for ln in out.splitlines() if "log_000:" in ln]
    assert len(lines) == 3 and "log_000:120" in lines[0]
    first = lines[0].split("\u2502")
    assert first[1].strip() == "1" and first[4].strip() == "6.0"  # rank, time from the log's start
    assert "2.300" in lines[0] and "no" in first[-2]  # minFDE_1s; no true positive within 1 m
    assert "the 3 worst samples by minFDE_1s" in out


def test_figures_and_recordings_of_each_failure(capsys, tmp_path, policy_dir):
    out_dir = tmp_path / "failures"
    rc, out, err = run(
        capsys,
        "failures",
        policy_dir.per_sample,
        "--top",
        "2",
        "--predictions",
        policy_dir.predictions[0],
        "--samples",
        policy_dir.samples[0],
        "--anchors",
        policy_dir.anchors,
        "--out",
        out_dir,
        "--json",
    )
    assert rc == 0, err
    rows = json.loads(out)
    assert [r["sample_id"] for r in rows][0] == "log_000:120" and [r["rank"] for r in rows] == [1, 2]
    assert rows[0]["time_s"] == pytest.approx(6.0) and rows[0]["minFDE_1s"] == pytest.approx(2.3, abs=1e-3)
    png, rrd = out_dir / "01_log_000_120.png", out_dir / "01_log_000_120.rrd"
    assert rows[0]["figure"] == str(png) and rows[0]["recording"] == str(rrd)
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > img.shape[0] > 100 and img.std() > 10
    assert best_mode_pixels(png) > 100  # the predicted modes are drawn, the best in green
    rows_of: dict[str, int] = {}
    static: set[str] = set()
    for ch in RrdReader(str(rrd)).stream().collect().stream():
        if ch.is_static:  # the video's codec, the anchors: no time
            static.add(ch.entity_path)
        else:
            rows_of[ch.entity_path] = rows_of.get(ch.entity_path, 0) + ch.num_rows
    # the window: 4 s either side of 6 s, the camera at 20 Hz and the samples at 5 Hz
    assert rows_of["/camera/image"] == 160
    assert 40 <= rows_of["/world/modes"] <= 41 and rows_of["/camera/image/modes"] == rows_of["/world/modes"]
    for head in ("I", "S", "M", "L", "QF"):
        assert rows_of[f"/world/heads/{head}"] == rows_of["/world/modes"], head
    assert rows_of["/series/errors/minFDE_1s"] > 0 and "/world/anchors/L" in static
    # the failure's moment is marked (the viewer opens where it likes): one warning at the sample's frame
    assert rows[0]["frame"] == 120  # 6.0 s at 20 Hz
    ((frame, (text,)),) = rrd_rows(rrd, "/text/marks", "TextLog:text")
    assert frame == 120 and text.startswith("failure #1 log_000:120") and "(frame 120)" in text
    assert sorted(p.name for p in out_dir.iterdir()) == [
        "01_log_000_120.png",
        "01_log_000_120.rrd",
        "02_" + rows[1]["sample_id"].replace(":", "_") + ".png",
        "02_" + rows[1]["sample_id"].replace(":", "_") + ".rrd",
    ]


def test_a_log_not_found_is_one_error_line(capsys, tmp_path, policy_dir):
    (tmp_path / "log_000.mcap").unlink()
    rc, out, err = run(capsys, "failures", policy_dir.per_sample, "--top", "1")
    assert rc == 0, err
    assert "n/a" in out and "log not found under" in out.replace("\n", " ")
    rc, out, err = run(
        capsys,
        "failures",
        policy_dir.per_sample,
        "--top",
        "1",
        "--predictions",
        policy_dir.predictions[0],
        "--samples",
        policy_dir.samples[0],
        "--out",
        tmp_path / "f",
    )
    assert rc == 1
    assert_one_line_error(err, "log_000.mcap")
    # the per-sample and SAMPLES files share a folder: it is named once
    assert f"log not found under {tmp_path} (" in err and "--logs DIR" in err


def test_the_logs_are_found_where_predict_found_them(capsys, tmp_path, policy_catalog, policy_run):
    """mimic predict records the catalog and the folders of its logs in its files, mimic eval --per-sample and
    the baselines copy them: mimic failures on files in a folder of their own finds the logs without --logs."""
    from mimic_core.eval.contract import read_metadata

    ev = tmp_path / "eval"
    pred, samples, errors = ev / "PREDICTIONS.parquet", ev / "SAMPLES.parquet", ev / "errors.parquet"
    rc, _, err = run(capsys, "predict", policy_run, policy_catalog, "--split", "test", "--out", pred)
    assert rc == 0, err
    rc, _, err = run(capsys, "eval", pred, "--samples", samples, "--per-sample", errors)
    assert rc == 0, err
    rc, _, err = run(capsys, "baseline", "cv", samples, "--out", ev / "CV.parquet")
    assert rc == 0, err
    log_dir = str(policy_catalog.parent.resolve() / "logs")
    for f in (pred, samples, errors, ev / "CV.parquet"):
        meta = read_metadata(f)
        assert meta["catalog"] == str(policy_catalog.resolve()) and json.loads(meta["log_dirs"]) == [log_dir], f
    rc, out, err = run(capsys, "failures", errors, "--top", "1", "--json")
    assert rc == 0, err
    (row,) = json.loads(out)
    assert row["log_path"].startswith(log_dir) and row["time_s"] is not None
    rc, out, err = run(
        capsys,
        "failures",
        errors,
        "--top",
        "1",
        "--predictions",
        pred,
        "--samples",
        samples,
        "--out",
        tmp_path / "figs",
        "--json",
    )
    assert rc == 0, err
    assert (tmp_path / "figs" / Path(json.loads(out)[0]["figure"]).name).is_file()


def test_sample_ids_of_corrective_samples_parse_back():
    from mimic_core.expansion.dataset import parse_variant, sample_id

    assert parse_variant(sample_id("log_001.mcap", 123, -0.5, "raised_cosine", "dusk")) == (
        -0.5,
        "raised_cosine",
        "dusk",
    )
    assert parse_variant(sample_id("a_b.mcap", 5, 0.25, "sin", "none")) == (0.25, "sin", "none")
    assert parse_variant("log_001_123") is None


def test_a_recovery_sample_is_drawn_from_itsshifted_view(cli_log, tmp_path):
    """A corrective sample's modes live in its shifted ego frame: its figure shows the view synthesised
    from that pose and its own label, not the recorded frame and future."""
    import warnings
    from types import SimpleNamespace

    import numpy as np

    from mimic_core.eval.contract import read_samples, write_samples
    from mimic_core.expansion.dataset import sample_id
    from mimic_core.expansion.errors import WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_core.expansion.synth import WindowSynth
    from mimic_core.io import open_log
    from mimic_viz.failures import shifted_view

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(cli_log) as log:
            synth, t = WindowSynth(log), None
            for k in range(0, len(log.frames), 4):  # the first frame whose window can be shifted
                try:
                    synth.perturb(int(log.frames.t_ns[k]), PerturbConfig(alpha=0.5))
                except WindowSkipped:
                    continue
                t, frame = int(log.frames.t_ns[k]), k
                break
            assert t is not None
            steps = np.arange(1, 41, dtype=np.float32) * 0.2
            gt = np.stack([steps, 0.1 * steps, np.zeros(40, np.float32)], -1)[None]
            sid = sample_id(cli_log.name, t, 0.5, "sin", "none")
            path = write_samples(
                tmp_path / "SAMPLES.parquet",
                {
                    "sample_id": [sid],
                    "log": [cli_log.name],
                    "t_ns": [t],
                    "frame": [frame],
                    "split": ["test"],
                    "subset": ["recovery"],
                    "behavior": ["straight"],
                    "gt": gt,
                    "valid": np.ones((1, 40), bool),
                },
                {"catalog_hash": "c"},
            )
            policy = SimpleNamespace(samples=read_samples(path))
            row = {"sample_id": sid, "t_ns": t}
            image, label = shifted_view(log, row, policy)
            recorded = log.frames.image(frame)
            assert shifted_view(log, {"sample_id": "log_000_1", "t_ns": t}, policy) is None  # a regular sample
    assert image.shape == recorded.shape and np.abs(image.astype(int) - recorded.astype(int)).mean() > 2
    np.testing.assert_allclose(label, gt[0, :, :2])
