"""`mimic expand`: help, a missing catalog, a bad amplitude, samples written and resumed."""

from __future__ import annotations

import json

import numpy as np
import polars as pl
from clihelpers import assert_one_line_error, check_help_and_example, run

from mimic_core.expansion.dataset import INDEX_COLUMNS, SAMPLE_KEYS, load_sample


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "expand")


def test_a_missing_catalog_is_one_error_line(capsys, tmp_path):
    path = tmp_path / "missing.parquet"
    rc, out, err = run(capsys, "expand", path, "--out", tmp_path / "x")
    assert rc == 1 and out == ""
    assert_one_line_error(err, path)


def test_a_bad_amplitude_is_one_error_line(capsys, tmp_path, cli_catalog):
    rc, _out, err = run(capsys, "expand", cli_catalog, "--out", tmp_path / "x", "--alpha", "0.5,left")
    assert rc == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --alpha") and "'0.5,left'" in lines[0], err


def test_writes_samples_and_an_index_then_resumes(capsys, tmp_path, cli_catalog):
    out = tmp_path / "expanded"
    args = (
        "expand",
        cli_catalog,
        "--out",
        out,
        "--size",
        "32x32",
        "--no-fuse",
        "--alpha",
        "0.2",
        "--relight",
        "none,dusk",
        "--limit",
        "2",
        "--json",
    )
    rc, stdout, err = run(capsys, *args)
    assert rc == 0, err
    d = json.loads(stdout)
    assert d == {
        "index": str(out / "index.parquet"),
        "ok": 4,
        "skipped": 0,
        "skip_reasons": {},
        "failed": [],
        "coverage": 1.0,
        "amplitudes": {"+0.20": {"full": 4, "limited": 0, "min_m": None, "median_m": None}},
    }
    idx = pl.read_parquet(out / "index.parquet")
    assert tuple(idx.columns) == INDEX_COLUMNS and idx.height == 4 and idx["alpha_used"].to_list() == [0.2] * 4
    assert idx["status"].to_list() == ["ok"] * 4 and sorted(set(idx["style"])) == ["dusk", "none"]
    samples = {r["style"]: load_sample(out / r["path"]) for r in idx.head(2).to_dicts()}
    for s in samples.values():
        assert set(SAMPLE_KEYS) <= set(s)
        assert s["images"].shape == (16, 32, 32, 3) and s["images"].dtype == np.uint8
        assert s["future"].shape == (40, 3) and s["history"].shape == (16, 3) and s["camera"].shape == (16,)
        assert s["meta"]["perturb"]["alpha"] == 0.2 and s["lateral"].max() > 0.19
    assert not np.array_equal(samples["none"]["images"], samples["dusk"]["images"])  # relit
    np.testing.assert_array_equal(samples["none"]["future"], samples["dusk"]["future"])  # same window
    with np.load(out / idx["path"][0]) as z:  # the views are stored as JPEG, as the logs store theirs
        assert "images_jpeg" in z.files and "images" not in z.files
    stamps = {p: p.stat().st_mtime_ns for p in out.rglob("*.npz")}
    assert len(stamps) == 4 and not list(out.rglob(".tmp-*"))

    rc, stdout, err = run(capsys, *args)
    assert rc == 0, err
    assert json.loads(stdout)["ok"] == 4
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*.npz")} == stamps  # finished windows are not redone


def test_text_output_is_a_summary_line_and_the_coverage(capsys, tmp_path, cli_catalog):
    out = tmp_path / "e"
    rc, stdout, err = run(
        capsys, "expand", cli_catalog, "--out", out, "--size", "32x32", "--no-fuse", "--alpha", "0.2", "--limit", "1"
    )
    assert rc == 0, err
    assert stdout.strip().splitlines() == [
        f"index {out / 'index.parquet'}: 1 samples written, 0 skipped (none), 0 failed",
        "coverage 100.0% of the usable windows' variants; amplitudes +0.20 m: 1 full",
    ]


def test_on_ray_the_index_and_samples_are_the_process_pools(capsys, tmp_path, cli_log, local_ray):
    from mimic_core.curation import curate

    logs = tmp_path / "logs"
    logs.mkdir()
    data = cli_log.read_bytes()
    for name in ("log_000.mcap", "log_001.mcap", "log_002.mcap"):
        (logs / name).write_bytes(data)
    catalog = tmp_path / "catalog.parquet"
    assert not curate([logs], catalog).failed
    (logs / "log_002.mcap").write_bytes(data[: len(data) // 20])  # damaged after curation: no frame left
    args = ("expand", catalog, "--size", "32x32", "--no-fuse", "--alpha", "0.2", "--every", "4", "--json")
    rc, out, err = run(capsys, *args, "--out", tmp_path / "pool", "--workers", "2")
    assert rc == 0, err
    pool = json.loads(out)
    rc, out, err = run(capsys, *args, "--out", tmp_path / "ray", "--ray")
    assert rc == 0, err
    on_ray = json.loads(out)
    assert on_ray["ok"] == pool["ok"] > 0 and on_ray["skip_reasons"] == pool["skip_reasons"]
    assert {f["log"] for f in on_ray["failed"]} == {"log_002.mcap"} and on_ray["failed"] == pool["failed"]
    a = pl.read_parquet(tmp_path / "ray" / "index.parquet").drop("path").sort("id")
    b = pl.read_parquet(tmp_path / "pool" / "index.parquet").drop("path").sort("id")
    assert a.equals(b)
    for rel in pl.read_parquet(tmp_path / "pool" / "index.parquet").drop_nulls("path")["path"]:
        x, y = np.load(tmp_path / "pool" / rel), np.load(tmp_path / "ray" / rel)
        assert set(x.files) == set(y.files) and all(np.array_equal(x[k], y[k]) for k in x.files)
