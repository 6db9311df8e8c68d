"""`mimic report`: the fleet page written, its --json, and one-line errors (the page itself: tests/viz)."""

from __future__ import annotations

import json

import fleethelpers
import pytest
from clihelpers import check_help_and_example, run


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    return fleethelpers.small_fleet(tmp_path_factory.mktemp("r") / "fleet")


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "report")


def test_report_is_written(capsys, fleet, tmp_path):
    out = tmp_path / "sub" / "fleet.html"
    out.parent.mkdir()
    rc, stdout, err = run(capsys, "report", fleet, "--out", out)
    assert rc == 0 and err == "", err
    assert stdout.strip() == f"wrote {out}: 5 figures over 3 logs, 0.05 h, 0.20 km"
    assert out.stat().st_size > 1_000_000  # plotly.js inside
    errors = tmp_path / "errors.parquet"
    fleethelpers.errors_table().write_parquet(errors)
    rc, stdout, err = run(capsys, "report", fleet, "--per-sample", errors, "--out", out, "--json", "--fail-above", "2")
    assert rc == 0, err
    assert json.loads(stdout)["figures"] == 6
    assert "above 2 m" in out.read_text()


@pytest.mark.parametrize("what", ["index", "errors", "metric"])
def test_bad_input_is_one_line_and_writes_nothing(capsys, fleet, tmp_path, what):
    out = tmp_path / "x.html"
    missing = tmp_path / "missing.parquet"
    args = {
        "index": (tmp_path, "--out", out),
        "errors": (fleet, "--per-sample", missing, "--out", out),
        "metric": (fleet, "--per-sample", "{errors}", "--metric", "minADE_9s", "--out", out),
    }[what]
    if what == "metric":
        errors = tmp_path / "errors.parquet"
        fleethelpers.errors_table().write_parquet(errors)
        args = tuple(str(a).format(errors=errors) for a in args)
    rc, stdout, err = run(capsys, "report", *args)
    assert rc == 1 and stdout == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    assert {"index": "not a fleet index", "errors": "no such file", "metric": "--metric 'minADE_9s'"}[what] in err
    assert not out.exists()


def test_closed_loop_failures_per_tag(capsys, fleet, tmp_path):
    cl_fleet, _logs, _results = fleethelpers.closed_loop_fleet(tmp_path / "cl")
    out = tmp_path / "cl.html"
    rc, stdout, err = run(capsys, "report", cl_fleet, "--closed-loop", "--out", out, "--json")
    assert rc == 0 and err == "", err
    assert json.loads(stdout)["figures"] == 6
    page = out.read_text()
    assert "Closed-loop failures per tag" in page and "up to 3 s after it" in page
    failed = page.split("<h3>Failed drives</h3>", 1)[1]
    assert "route_003.mcap" in failed and "collision_person" in failed and "mimic view " in failed
    assert "route_001.mcap" not in failed  # reached
    rc, stdout, err = run(capsys, "report", fleet, "--closed-loop", "--out", tmp_path / "x.html")
    assert rc == 1 and stdout == "" and len(err.strip().splitlines()) == 1
    assert "no closed-loop drive in the index" in err and not (tmp_path / "x.html").exists()
