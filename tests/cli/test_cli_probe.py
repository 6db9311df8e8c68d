"""`mimic probe --goal-sweep`: help, the figure and FIG.json, --json, one-line errors."""

from __future__ import annotations

import json

import cv2
import pytest
import torch
from clihelpers import assert_one_line_error, best_mode_pixels, check_help_and_example, run

pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def probe_checkpoint(tmp_path_factory):
    """A randomly initialised tiny-preset policy saved as a checkpoint folder."""
    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    cfg = PRESETS["tiny"]
    torch.manual_seed(0)
    policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400), load_pretrained=False).eval()
    return save_checkpoint(tmp_path_factory.mktemp("probe_ckpt") / "step_000001", policy)


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "probe")


def test_the_goal_sweep_writes_the_figure_and_its_json(capsys, tmp_path, cli_log, cli_catalog, probe_checkpoint):
    png = tmp_path / "figs" / "probe.png"
    rc, out, err = run(
        capsys,
        "probe",
        probe_checkpoint,
        cli_log,
        "--frame",
        120,
        "--goal-sweep",
        "--catalog",
        cli_catalog,
        "--out",
        png,
    )
    assert rc == 0, err
    lines = out.strip().splitlines()
    assert lines[-1] == f"wrote {png}, {png.with_suffix('.json')}"
    assert any(ln.split()[:2] == ["3", "m"] for ln in lines) and any(ln.split()[:2] == ["12", "m"] for ln in lines)
    assert "goal masked" in out and "catalog goal" in out  # frame 120 (6 s) is a catalog row
    img = cv2.imread(str(png))
    assert img is not None and img.shape[1] > 1000 and img.std() > 10
    assert best_mode_pixels(png) > 500  # the best mode's green lines are drawn
    result = json.loads(png.with_suffix(".json").read_text())
    assert result["probe"] == "goal_sweep" and result["frame"] == 120 and len(result["sweep"]) == 75
    assert result["actual_goal"] is not None and result["masked"] is not None


def test_json_prints_one_object(capsys, tmp_path, cli_log, probe_checkpoint):
    png = tmp_path / "p.png"
    rc, out, err = run(
        capsys,
        "probe",
        probe_checkpoint,
        cli_log,
        "--frame",
        100,
        "--goal-sweep",
        "--distances",
        "4,8",
        "--bearing-step",
        "45",
        "--out",
        png,
        "--json",
    )
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["outputs"] == {"figure": str(png), "json": str(png.with_suffix(".json"))}
    assert doc["settings"]["distances_m"] == [4.0, 8.0] and len(doc["settings"]["bearings_deg"]) == 9
    assert len(doc["sweep"]) == 18 and [p["distance_m"] for p in doc["summary"]["per_distance"]] == [4.0, 8.0]
    assert doc["actual_goal"] is None  # no --catalog
    assert png.is_file() and json.loads(png.with_suffix(".json").read_text())["sweep"] == doc["sweep"]


def test_without_goal_sweep_is_a_usage_error(capsys, tmp_path, cli_log, probe_checkpoint):
    rc, _out, err = run(capsys, "probe", probe_checkpoint, cli_log, "--frame", 100, "--out", tmp_path / "p.png")
    assert rc == 2 and "--goal-sweep" in err and "Traceback" not in err
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("frame, words", [(2, "the policy needs 0.6 s"), (5000, "out of range")])
def test_a_bad_frame_is_one_error_line(capsys, tmp_path, cli_log, probe_checkpoint, frame, words):
    rc, out, err = run(
        capsys, "probe", probe_checkpoint, cli_log, "--frame", frame, "--goal-sweep", "--out", tmp_path / "p.png"
    )
    assert rc == 1 and out == ""
    assert_one_line_error(err, cli_log)
    assert f"frame {frame}" in err and words in err
    assert not (tmp_path / "p.png").exists()


def test_bad_options_are_one_error_line(capsys, tmp_path, cli_log, probe_checkpoint):
    for extra, words in (
        (["--distances", "3,x"], "--distances"),
        (["--bearing-step", "0"], "bearing step"),
        (["--distances", "-1"], "positive metres"),
    ):
        rc, _out, err = run(
            capsys,
            "probe",
            probe_checkpoint,
            cli_log,
            "--frame",
            100,
            "--goal-sweep",
            *extra,
            "--out",
            tmp_path / "p.png",
        )
        assert rc == 1 and len(err.strip().splitlines()) == 1 and words in err and "Traceback" not in err, err
    rc, _out, err = run(
        capsys, "probe", probe_checkpoint, cli_log, "--frame", 100, "--goal-sweep", "--out", tmp_path / "p.txt"
    )
    assert rc == 1
    assert_one_line_error(err, tmp_path / "p.txt")
    missing = tmp_path / "no_run"
    rc, _out, err = run(capsys, "probe", missing, cli_log, "--frame", 100, "--goal-sweep", "--out", tmp_path / "p.png")
    assert rc == 1
    assert_one_line_error(err, missing)
    assert not (tmp_path / "p.png").exists()
