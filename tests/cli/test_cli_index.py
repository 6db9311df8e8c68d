"""`mimic index`: help, a missing log, an index built, audited, joined with a catalog and skipped when unchanged."""

from __future__ import annotations

import json
import shutil

import fleethelpers
import polars as pl
from clihelpers import assert_one_line_error, check_help_and_example, run

from mimic_core.fleet.store import read_manifest, scan_index
from mimic_core.fleet.tags import TAG_NAMES


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "index")


def test_a_missing_log_is_one_error_line_and_no_index(capsys, tmp_path):
    path = tmp_path / "missing.mcap"
    rc, out, err = run(capsys, "index", path, "--out", tmp_path / "idx")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)
    assert not (tmp_path / "idx").exists()


def test_a_file_that_is_not_mcap_alone_is_one_error_line(capsys, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap file")
    rc, out, err = run(capsys, "index", bad, "--out", tmp_path / "idx")
    assert rc == 1 and out == ""
    assert_one_line_error(err, bad)
    assert not (tmp_path / "idx" / "index.json").exists()


def test_indexes_with_a_catalog_skips_unchanged_and_lists_a_bad_log(capsys, tmp_path, cli_log, cli_catalog):
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(cli_log, logs / cli_log.name)
    (logs / "bad.mcap").write_text("not an mcap file")
    idx = tmp_path / "idx"
    rc, out, err = run(capsys, "index", logs, "--out", idx, "--catalog", cli_catalog, "--json")
    assert rc == 0, err
    assert [ln for ln in err.splitlines() if ln.startswith("warning: skipped bad.mcap: ")], err
    d = json.loads(out)
    assert d["indexed"] == 1 and [f["log"] for f in d["failed"]] == ["bad.mcap"]
    assert d["frames"] == 320 and set(d["tags"]) == set(TAG_NAMES)  # 16 s at 20 Hz
    df = scan_index(idx).collect()
    assert df["log"].unique().to_list() == [cli_log.name]
    assert df["behavior"].null_count() == 0 and df["scene"].all()
    assert read_manifest(idx)["logs"]["bad.mcap"]["error"]
    rc, out, err = run(capsys, "index", logs, "--out", idx, "--catalog", cli_catalog)
    assert rc == 0, err
    assert "0 logs indexed, 1 unchanged" in out and "tags" in out


def test_audit_prints_the_per_tag_table(capsys, tmp_path, cli_log):
    rc, out, err = run(capsys, "index", cli_log, "--out", tmp_path / "idx", "--audit")
    assert rc == 0, err
    assert "audit over 1 simulated logs" in " ".join(out.split())
    assert "precision" in out and "recall" in out
    rc, out, err = run(capsys, "index", cli_log, "--out", tmp_path / "idx", "--audit", "--json")
    d = json.loads(out)
    assert d["audit"]["logs"] == 1 and set(d["audit"]["tags"]) <= set(TAG_NAMES)
    assert pl.read_parquet(tmp_path / "idx" / "frames" / f"log={cli_log.name}" / "part.parquet").height == 320


def test_on_ray_the_index_is_the_process_pools_and_a_bad_log_is_listed(capsys, tmp_path, cli_log, local_ray):
    """`--ray` (a local Ray here) indexes through the same `map_logs` as the process pool: the same rows,
    the same manifest entries, the bad log listed with its error, and unchanged logs skipped after."""
    logs = tmp_path / "logs"
    (logs / "robot1").mkdir(parents=True)
    shutil.copy(cli_log, logs / "robot1" / "log_000.mcap")
    shutil.copy(cli_log, logs / "log_000.mcap")
    (logs / "bad.mcap").write_text("not an mcap file")
    pool, on_ray = tmp_path / "pool", tmp_path / "ray"
    rc, out, err = run(capsys, "index", logs, "--out", pool, "--workers", "2", "--json")
    assert rc == 0, err
    rc, out, err = run(capsys, "index", logs, "--out", on_ray, "--ray", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["indexed"] == 2 and [f["log"] for f in d["failed"]] == ["bad.mcap"]
    a = scan_index(pool).collect().sort("log", "frame")
    b = scan_index(on_ray).collect().sort("log", "frame")
    assert sorted(b["log"].unique().to_list()) == ["log_000.mcap", "robot1/log_000.mcap"]
    assert a.equals(b)
    ma, mb = read_manifest(pool)["logs"], read_manifest(on_ray)["logs"]
    assert {k: (v["hash"], v["rows"]) for k, v in ma.items() if not v.get("error")} == {
        k: (v["hash"], v["rows"]) for k, v in mb.items() if not v.get("error")
    }
    rc, out, err = run(capsys, "index", logs, "--out", on_ray, "--ray", "--json")
    assert rc == 0, err
    assert json.loads(out)["indexed"] == 0


def test_closed_loop_drives_are_counted_and_pointed_to(capsys, tmp_path):
    _fleet, logs, _results = fleethelpers.closed_loop_fleet(tmp_path / "cl")
    out = tmp_path / "fleet"
    rc, stdout, err = run(capsys, "index", logs, "--out", out)
    assert rc == 0, err
    assert f"3 closed-loop drive(s): their failures per tag with mimic query {out} true --closed-loop" in stdout
    rc, stdout, err = run(capsys, "index", logs, "--out", out, "--json")
    assert rc == 0 and json.loads(stdout)["closed_loop_drives"] == 3
