"""`mimic distributions`: help, one-line errors, the figure, FIG.json and the side-by-side table.

Runs on the shared tiny catalog (one 16 s simulated log) and two short routes of the oracle.
"""

from __future__ import annotations

import json

import cv2
import polars as pl
from clihelpers import assert_one_line_error, check_help_and_example, run

from mimic_core.curation.splits import assign_splits
from mimic_core.eval.closed_loop.routes import WAYPOINT_SPACING_M


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "distributions")


def test_a_missing_catalog_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.parquet"
    rc, out, err = run(capsys, "distributions", path, "--routes", 1, "--out", tmp_path / "d.png")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert "no such catalog" in err and not (tmp_path / "d.png").exists()


def test_a_catalog_without_goals_is_one_error_line(capsys, tmp_path, cli_catalog):
    path = tmp_path / "nogoals.parquet"
    pl.read_parquet(cli_catalog).drop("goal_d").write_parquet(path)
    rc, out, err = run(capsys, "distributions", path, "--routes", 1, "--out", tmp_path / "d.png")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert "not a curation catalog" in err


def test_a_bad_figure_name_or_length_is_refused_before_any_work(capsys, tmp_path, cli_catalog):
    rc, out, err = run(capsys, "distributions", cli_catalog, "--out", tmp_path / "d.gif")
    assert rc == 1 and out == "" and "must be .png, .pdf or .svg" in err and len(err.strip().splitlines()) == 1
    rc, _out, err = run(capsys, "distributions", cli_catalog, "--length", "medium", "--out", tmp_path / "d.png")
    assert rc == 2 and "short or long" in err and "Traceback" not in err


def test_the_figure_and_its_json(capsys, tmp_path, cli_catalog):
    png = tmp_path / "figs" / "dist.png"
    rc, out, err = run(capsys, "distributions", cli_catalog, "--routes", 2, "--seed", 0, "--out", png, "--json")
    assert rc == 0, err
    doc = json.loads(out)
    assert doc == json.loads((tmp_path / "figs" / "dist.json").read_text())
    assert doc["format"] == "mimic.distributions/1" and doc["figure"] == str(png)
    assert doc["settings"] == {
        "split": "train",
        "kept_only": True,
        "routes": 2,
        "length": "short",
        "seed": 0,
        "pedestrians": False,
        "policy": "oracle",
    }
    eff, _ = assign_splits(pl.read_parquet(cli_catalog))
    kept = eff.filter(pl.col("keep") & (pl.col("split") == "train")).sort("t_ns")
    t, r = doc["training"], doc["routes"]
    assert t["samples"] == kept.height > 0 and t["logs"] == 1
    assert t["goal_d_m"]["max"] == round(kept["goal_d"].max(), 4)
    assert r["routes"] == 2 and r["outcomes"] == {"reached": 2}
    assert r["samples"] > 100  # two ~20 m routes at 1.2 m/s, 5 Hz
    assert r["goal_d_m"]["max"] <= WAYPOINT_SPACING_M + 1.5
    assert 0 <= r["shares"]["bearing_abs_gt_90deg"] <= r["shares"]["bearing_abs_gt_45deg"] <= 1
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 800 and img.shape[1] > 1500 and img.std() > 10
    # both sides are drawn: the training blue and the closed loop's orange
    from mimic_viz.figures.distributions import ROUTE_COLOR, TRAIN_COLOR

    for color in (TRAIN_COLOR, ROUTE_COLOR):
        close = (abs(img.astype(int) - color.bgr).max(axis=2) < 30).sum()
        assert close > 500, color


def test_the_side_by_side_table(capsys, tmp_path, cli_catalog):
    png = tmp_path / "dist.png"
    rc, out, err = run(capsys, "distributions", cli_catalog, "--routes", 2, "--seed", 1, "--pedestrians", "--out", png)
    assert rc == 0, err
    for text in (
        "training",
        "closed loop",
        "goal distance p05/p50/p95 (m)",
        "goals |bearing| > 45 deg",
        "goals farther than 6 m",
        "route corners",
        f"wrote {png}",
    ):
        assert text in out, text
    doc = json.loads(png.with_suffix(".json").read_text())
    assert doc["settings"]["pedestrians"] is True and doc["settings"]["seed"] == 1
