"""`mimic curate`: help, a missing log, a catalog written, audited and skipped when unchanged."""

from __future__ import annotations

import json

import polars as pl
from clihelpers import assert_one_line_error, check_help_and_example, run

from mimic_core.curation import CATALOG_COLUMNS


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "curate")


def test_a_missing_log_is_one_error_line_and_no_catalog(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, out, err = run(capsys, "curate", path, "--out", tmp_path / "catalog.parquet")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert not (tmp_path / "catalog.parquet").exists()


def test_a_log_that_cannot_be_read_is_skipped_with_a_warning(capsys, tmp_path, cli_log):
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap file")
    cat = tmp_path / "catalog.parquet"
    rc, out, err = run(capsys, "curate", bad, cli_log, "--out", cat, "--json")
    assert rc == 0, err
    assert [ln for ln in err.splitlines() if ln.startswith("warning: skipped bad.mcap: ")], err
    d = json.loads(out)
    assert d["processed"] == 1 and [f["log"] for f in d["failed"]] == ["bad.mcap"]
    assert pl.read_parquet(cat)["log"].unique().to_list() == [cli_log.name]


def test_curates_audits_and_skips_unchanged_logs(capsys, tmp_path, cli_log):
    cat = tmp_path / "catalog.parquet"
    rc, out, err = run(capsys, "curate", cli_log, "--out", cat, "--audit", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["catalog"] == str(cat) and d["rows"] == 80 and d["processed"] == 1 and d["skipped_unchanged"] == 0
    df = pl.read_parquet(cat)
    assert tuple(df.columns) == CATALOG_COLUMNS and df.height == 80
    assert df["t_ns"].is_sorted() and df["split"].n_unique() == 1
    assert df.filter(pl.col("keep"))["full_window"].all() and df["keep"].sum() > 0
    a = d["audit"]
    assert a["logs"] == 1 and a["samples"] == 80 and 0 < a["behavior_samples"] < 80
    assert a["behavior_accuracy"] > 0.8  # a clean drive: curation agrees with the simulator's truth

    rc, out, err = run(capsys, "curate", cli_log, "--out", cat)
    assert rc == 0, err
    assert out.strip() == f"catalog {cat}: 80 samples; 0 logs curated, 1 unchanged, 0 failed"
    assert pl.read_parquet(cat).equals(df)
    assert not list(tmp_path.glob("*.tmp"))


def test_the_audit_is_printed_as_a_confusion_table(capsys, tmp_path, cli_log):
    rc, out, err = run(capsys, "curate", cli_log, "--out", tmp_path / "c.parquet", "--audit")
    assert rc == 0, err
    assert "audit over 1 logs, 80 samples: behaviour accuracy" in out
    assert "confusion (rows: truth, columns: curated)" in out and "turn_left" in out
