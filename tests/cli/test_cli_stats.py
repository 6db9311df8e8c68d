"""`mimic stats`: help, missing and unreadable catalogs, statistics of a catalog or of logs, the plot."""

from __future__ import annotations

import json

import cv2
import polars as pl
from clihelpers import assert_one_line_error, check_help_and_example, run


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "stats")


def test_a_missing_catalog_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.parquet"
    rc, out, err = run(capsys, "stats", path)
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert "no such catalog" in err


def test_a_file_that_is_not_parquet_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "notes.parquet"
    path.write_text("not parquet")
    rc, out, err = run(capsys, "stats", path, "--json")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert "not a parquet catalog" in err


def test_statistics_of_logs_none_of_which_can_be_read_is_an_error_not_zeros(capsys, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap file")
    rc, out, err = run(capsys, "stats", bad, "--json")
    assert rc == 1 and out == ""
    assert_one_line_error(err, bad)
    assert "not an MCAP file" in err


def test_statistics_of_a_catalog_with_a_plot(capsys, tmp_path, cli_catalog):
    png = tmp_path / "plots" / "curation.png"
    rc, out, err = run(capsys, "stats", cli_catalog, "--json", "--plot", png)
    assert rc == 0, err
    d = json.loads(out)
    cat = pl.read_parquet(cli_catalog)
    assert d["logs"] == 1 and d["samples"] == 80 and d["kept"] == cat["keep"].sum()
    assert d["hours"] == round(cat["log_duration_s"][0] / 3600, 4) and d["km"] > 0
    assert sum(d["classes_before_balancing"].values()) == cat["full_window"].sum()
    assert sum(d["classes_after_balancing"].values()) == d["kept"]
    assert sum(b["samples"] for b in d["speed_mps"]["histogram"]) == 80
    assert d["per_log"][0]["log"] == "log_000.mcap" and d["plot"] == str(png)
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 200 and img.shape[1] > 200 and img.std() > 10


def test_logs_are_curated_on_the_fly(capsys, cli_log, cli_catalog):
    rc, out, err = run(capsys, "stats", cli_log, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["samples"] == 80 and d["kept"] == pl.read_parquet(cli_catalog)["keep"].sum()


def test_tables_for_people(capsys, cli_catalog):
    rc, out, err = run(capsys, "stats", cli_catalog)
    assert rc == 0, err
    assert "1 logs" in out and "80 samples" in out
    for title in ("speed distribution", "behaviour classes", "per log"):
        assert title in out
