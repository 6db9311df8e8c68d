"""`mimic yield-probe`: help and example, a run replayed on the drives it collected, a folder without drives."""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "yield-probe")


def test_a_run_replays_its_own_drives(capsys, tmp_path, policy_run):
    out = tmp_path / "online"
    rc, _stdout, err = run(
        capsys, "collect-online", policy_run, "--routes", "1", "--seed", "9", "--size", "64x36", "--out", out
    )
    assert rc == 0, err
    rc, stdout, err = run(capsys, "yield-probe", policy_run, out, "--every-drive", "--stop-m", "1000", "--json")
    assert rc == 0, err
    got = json.loads(stdout)
    s = got["summary"]
    doc = json.loads((out / "collect.json").read_text())
    assert s["steps"] == len(got["steps"]) == doc["samples"] and s["stop_m"] == 1000.0
    assert s["yielding_steps"] == doc["yielding_steps"] and s["stops"] == s["steps"]  # every label "stops"
    rc, stdout, err = run(capsys, "yield-probe", policy_run, out)
    assert rc == 0, err
    assert "steps of the drives with someone to yield to" in stdout


def test_a_folder_without_drives_is_one_error_line(capsys, tmp_path, policy_run):
    rc, out, err = run(capsys, "yield-probe", policy_run, tmp_path)
    assert rc == 1 and out == ""
    assert_one_line_error(err, tmp_path)
