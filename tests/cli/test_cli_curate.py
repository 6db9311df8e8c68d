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


def test_a_file_that_is_not_mcap_fails_and_writes_no_catalog(capsys, tmp_path, cli_log):
    """A failed curate writes nothing: no empty catalog (which mimic stats would report as all zeros, exit 0), and
    an earlier catalog stays as it was."""
    bad = tmp_path / "bad.mcap"
    bad.write_text("not an mcap file")
    cat = tmp_path / "catalog.parquet"
    rc, out, err = run(capsys, "curate", bad, "--out", cat)
    assert rc == 1 and out == ""
    assert_one_line_error(err, bad)
    assert "not an MCAP file" in err and not cat.exists()
    rc, _out, err = run(capsys, "stats", cat)
    assert rc == 1
    assert_one_line_error(err, cat)
    rc, _out, err = run(capsys, "curate", cli_log, "--out", cat)
    assert rc == 0, err
    before = cat.read_bytes()
    rc, _out, _err = run(capsys, "curate", bad, "--out", cat)
    assert rc == 1 and cat.read_bytes() == before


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


def test_on_ray_the_catalog_is_the_process_pools_and_a_damaged_log_is_listed_and_skipped(
    capsys, tmp_path, cli_log, local_ray
):
    logs = tmp_path / "logs"
    logs.mkdir()
    data = cli_log.read_bytes()
    (logs / "log_000.mcap").write_bytes(data)
    (logs / "log_001.mcap").write_bytes(data)
    (logs / "log_002.mcap").write_bytes(data[: len(data) // 20])  # cut at 5%: no camera frame left
    pool, on_ray = tmp_path / "pool.parquet", tmp_path / "ray.parquet"
    rc, out, err = run(capsys, "curate", logs, "--out", pool, "--workers", "2", "--json")
    assert rc == 0, err
    rc, out, err = run(capsys, "curate", logs, "--ray", "--out", on_ray, "--json")  # --ray without an address
    assert rc == 0, err
    d = json.loads(out)
    assert d["processed"] == 2 and [f["log"] for f in d["failed"]] == ["log_002.mcap"]
    assert "no camera" in d["failed"][0]["error"]
    # the damage the Ray task met is shown here, once, and so is the skipped log
    assert sum("log_002.mcap: file is truncated" in ln for ln in err.splitlines()) == 1, err
    assert any(ln.startswith("warning: skipped log_002.mcap: ") for ln in err.splitlines()), err
    assert pl.read_parquet(on_ray).equals(pl.read_parquet(pool))
    rc, out, err = run(capsys, "curate", logs, "--out", on_ray, "--ray", "--workers", "1", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["processed"] == 0 and d["skipped_unchanged"] == 2 and len(d["failed"]) == 1


def test_ray_not_installed_is_one_error_line(capsys, tmp_path, cli_log, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "ray", None)  # what `import ray` meets without the extra
    rc, out, err = run(capsys, "curate", cli_log, "--out", tmp_path / "c.parquet", "--ray", "head:6379")
    assert rc == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --ray needs Ray") and "mimic-toolkit[ray]" in lines[0], err
    assert not (tmp_path / "c.parquet").exists()


def test_a_bare_ray_flag_never_takes_a_log_path_as_its_address():
    from mimic_viz.commands._ray import fill_optional_ray_address as fill

    assert fill(["curate", "--ray", "logs", "--out", "c"]) == ["curate", "--ray", "local", "logs", "--out", "c"]
    assert fill(["curate", "logs", "--out", "c", "--ray"]) == ["curate", "logs", "--out", "c", "--ray", "local"]
    assert fill(["curate", "--ray", "--workers", "2"]) == ["curate", "--ray", "local", "--workers", "2"]
    for address in ("10.0.0.5:6379", "ray://head.example:10001", "auto"):
        assert fill(["curate", "--ray", address, "logs"]) == ["curate", "--ray", address, "logs"]


def test_camera_curates_the_frames_of_that_camera(capsys, tmp_path, sim_cameras_log):
    from mimic_core.io import open_log

    front, left = tmp_path / "front.parquet", tmp_path / "left.parquet"
    rc, _out, err = run(capsys, "curate", sim_cameras_log, "--out", front, "--json")
    assert rc == 0, err
    rc, _out, err = run(capsys, "curate", sim_cameras_log, "--out", left, "--camera", "left", "--json")
    assert rc == 0, err
    f, g = pl.read_parquet(front), pl.read_parquet(left)
    assert f["camera"].null_count() == f.height  # the log's default camera, as every catalog before
    assert g["camera"].unique().to_list() == ["left"]
    assert f["config_hash"][0] != g["config_hash"][0]
    with open_log(sim_cameras_log, camera="left") as log:
        assert log.frames.channel.topic == "/camera/left/image"
        assert (g["t_ns"].to_numpy() == log.frames.t_ns[g["frame"].to_numpy()]).all()
    # curating again with the other camera redoes the log (another config), the same one skips it
    rc, out, _err = run(capsys, "curate", sim_cameras_log, "--out", left, "--camera", "left", "--json")
    assert json.loads(out)["skipped_unchanged"] == 1
    rc, out, _err = run(capsys, "curate", sim_cameras_log, "--out", left, "--camera", "rear", "--json")
    assert json.loads(out)["processed"] == 1 and pl.read_parquet(left)["camera"].unique().to_list() == ["rear"]


def test_an_unknown_camera_is_one_error_line_naming_the_cameras(capsys, tmp_path, sim_cameras_log):
    rc, out, err = run(capsys, "curate", sim_cameras_log, "--out", tmp_path / "c.parquet", "--camera", "top")
    assert rc == 1 and out == ""
    assert_one_line_error(err, sim_cameras_log)
    assert "no camera 'top' (cameras: front, left, right, rear)" in err
    assert not (tmp_path / "c.parquet").exists()
