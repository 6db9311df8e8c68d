"""Damage is never silent: every command that reads a truncated log shows `mimic info`'s warnings, once.

Two truncated copies of the CLI log (cut at 80%: the summary and the last
chunks are gone, every camera frame is still there) go through each command
that reads logs, in this process and, for curate and expand, in worker
processes. The catalog keeps what was recovered per log, and `mimic stats`
reports it.
"""

from __future__ import annotations

import json
import warnings

import polars as pl
import pytest
from clihelpers import run


@pytest.fixture(scope="module")
def damaged(tmp_path_factory, cli_log):
    """A folder with two truncated logs and their catalog (made by the library, beside them)."""
    from mimic_core.curation import curate

    d = tmp_path_factory.mktemp("damaged")
    data = cli_log.read_bytes()
    logs = []
    for name in ("log_a.mcap", "log_b.mcap"):
        (d / name).write_bytes(data[: int(len(data) * 0.8)])
        logs.append(d / name)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate(logs, d / "catalog.parquet")
    assert sorted(res.processed) == sorted(p.name for p in logs) and res.rows > 0, res
    return d, logs, res.catalog


def warning_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("warning: ")]


def info_warnings(capsys, path) -> list[str]:
    """The `warning:` lines `mimic info` prints for one log (what every other command must show)."""
    rc, _out, err = run(capsys, "info", path)
    assert rc == 0, err
    lines = warning_lines(err)
    assert lines and any("truncated" in ln and str(path) in ln for ln in lines), err
    return lines


def assert_each_once(err: str, expected: list[str]) -> None:
    got = warning_lines(err)
    for line in expected:
        assert got.count(line) == 1, f"expected once: {line}\n--- stderr:\n{err}"
    assert "Traceback" not in err


def _command(name, d, logs, catalog, tmp):
    """(argv, the logs it reads) of one command on the damaged logs."""
    a = logs[0]
    return {
        "curate_in_workers": (["curate", *logs, "--out", tmp / "c.parquet", "--workers", "2"], logs),
        "stats_of_logs": (["stats", *logs, "--json"], logs),
        "view_a_folder": (["view", d, "--save", tmp / "rrd", "--layers", "image,pose"], logs),
        "figure": (["figure", a, "--frames", "5,40", "--out", tmp / "fig.png", "--catalog", catalog], [a]),
        "clip": (["clip", a, "--start", "1", "--end", "2", "--out", tmp / "clip.mp4", "--scale", "1"], [a]),
        "expand_in_workers": (
            [
                "expand",
                catalog,
                "--out",
                tmp / "exp",
                "--size",
                "32x32",
                "--no-fuse",
                "--alpha",
                "0.2",
                "--workers",
                "2",
            ],
            logs,
        ),
        "audit": (["audit", a, "--windows", "1", "--size", "32x32", "--no-fuse"], [a]),
    }[name]


@pytest.mark.parametrize(
    "command", ["curate_in_workers", "stats_of_logs", "view_a_folder", "figure", "clip", "expand_in_workers", "audit"]
)
def test_every_command_that_reads_a_log_shows_its_warnings_once(capsys, tmp_path, damaged, command):
    d, logs, catalog = damaged
    argv, read = _command(command, d, logs, catalog, tmp_path)
    expected = [ln for p in read for ln in info_warnings(capsys, p)]
    rc, _out, err = run(capsys, *argv)
    assert rc == 0, err
    assert_each_once(err, expected)


def test_the_catalog_records_what_was_recovered_per_log(capsys, tmp_path, damaged, cli_catalog):
    _d, logs, _catalog = damaged
    cat = tmp_path / "catalog.parquet"
    rc, out, err = run(capsys, "curate", *logs, "--out", cat, "--json")
    assert rc == 0, err
    issues = {p.name: [ln.removeprefix("warning: ") for ln in info_warnings(capsys, p)] for p in logs}
    assert json.loads(out)["issues"] == issues
    df = pl.read_parquet(cat)
    assert df.schema["log_issues"] == pl.List(pl.Utf8)
    for name, msgs in issues.items():
        rows = df.filter(pl.col("log") == name)["log_issues"].to_list()
        assert rows and all(r == msgs for r in rows), name
    # a clean log records none
    assert all(r == [] for r in pl.read_parquet(cli_catalog)["log_issues"].to_list())

    rc, out, err = run(capsys, "stats", cat, "--json")
    assert rc == 0 and err == "", err  # the catalog is read, not the logs: nothing on stderr
    d = json.loads(out)
    assert d["logs_with_issues"] == 2
    assert {r["log"]: r["issues"] for r in d["per_log"]} == issues

    rc, out, err = run(capsys, "stats", cat)
    assert rc == 0, err
    assert "recovered issues (as read when curated) in 2 of 2 logs:" in out
    for name, msgs in issues.items():
        (line,) = [ln for ln in out.splitlines() if ln.startswith(f"  {name}: ")]
        assert line == f"  {name}: " + "; ".join(msgs)


def test_stats_of_a_catalog_without_the_issues_column(capsys, tmp_path, cli_catalog):
    old = tmp_path / "old.parquet"
    pl.read_parquet(cli_catalog).drop("log_issues").write_parquet(old)
    rc, out, err = run(capsys, "stats", old, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["logs_with_issues"] == 0 and d["per_log"][0]["issues"] == []


def test_a_command_run_twice_in_one_process_warns_both_times(capsys, damaged):
    """Python's warning registry shows a text once per code location; each command must still show it."""
    _d, logs, _catalog = damaged
    first = info_warnings(capsys, logs[0])
    assert info_warnings(capsys, logs[0]) == first


def test_curate_exits_1_with_one_line_when_no_log_could_be_curated(capsys, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"")
    rc, out, err = run(capsys, "curate", bad, "--out", tmp_path / "c.parquet", "--json")
    assert rc == 1 and out == ""
    assert err.strip().splitlines() == [f"error: {bad}: empty file (0 bytes), not an MCAP log"]
    other = tmp_path / "other.mcap"
    other.write_text("not a log")
    rc, out, err = run(capsys, "curate", bad, other, "--out", tmp_path / "c.parquet")
    assert rc == 1
    lines = err.strip().splitlines()
    assert (
        len(lines) == 3
        and lines[0].startswith("warning: skipped bad.mcap: ")
        and lines[1].startswith("warning: skipped other.mcap: ")
    ), err
    assert lines[2] == f"error: {tmp_path / 'c.parquet'}: none of the 2 logs could be curated (see the warnings above)"
