"""`mimic closed-loop`: help and example, the table and results of scripted and trained policies, saved logs,
usage errors and a bad run directory."""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "closed-loop")


def test_help_names_every_built_in_policy(capsys):
    """The help lists the built-in policies by hand (importing them would slow every command's start)."""
    from mimic_core.eval.closed_loop import BUILTIN_POLICIES

    rc, out, _err = run(capsys, "closed-loop", "--help")
    listed = " ".join(out.split())
    assert rc == 0 and all(f"{name}," in listed or f"{name})" in listed for name in BUILTIN_POLICIES), listed


def test_oracle_table_results_and_logs(capsys, tmp_path):
    from mimic_core.eval.closed_loop.logs import read_outcome
    from mimic_core.io import open_log

    out = tmp_path / "cl"
    rc, stdout, err = run(
        capsys, "closed-loop", "oracle", "--routes", "2", "--seed", "0", "--out", out, "--save-logs", "--size", "64x36"
    )
    assert rc == 0, err
    assert "| oracle | 2 | 100% |" in stdout
    table = (out / "table.md").read_text()
    assert "| oracle | 2 | 100% | n/a (0 met) | 1.000 | 0.00 | 2 | 0 | 0 | 0 | 0 |" in table
    doc = json.loads((out / "results.json").read_text())
    assert doc["format"] == "mimic.closed_loop/1" and doc["summary"]["goal_reaching"] == 1.0
    assert [r["outcome"] for r in doc["routes"]] == ["reached", "reached"]
    for i in range(2):
        with open_log(out / "logs" / f"route_{i:03d}.mcap") as log:
            assert len(log.frames) == doc["routes"][i]["steps"]
            assert read_outcome(log)["outcome"] == "reached"
            end = log.trajectory
            goal = doc["routes"][i]["route"]["goal"]
            assert ((end.x[-1] - goal[0]) ** 2 + (end.y[-1] - goal[1]) ** 2) ** 0.5 <= 1.5


def test_same_seed_same_results_json(capsys, tmp_path):
    docs = []
    for name in ("a", "b"):
        rc, out, err = run(
            capsys, "closed-loop", "goal-line", "--routes", "2", "--pedestrians", "--json", "--out", tmp_path / name
        )
        assert rc == 0, err
        assert json.loads(out)["summary"]["routes"] == 2
        doc = json.loads((tmp_path / name / "results.json").read_text())
        for r in doc["routes"]:
            r.pop("timing_ms")
        doc["summary"].pop("step_ms")
        docs.append(doc)
    assert docs[0] == docs[1]


def test_trained_run_dir(capsys, tmp_path, policy_run):
    rc, out, err = run(
        capsys, "closed-loop", policy_run, "--routes", "1", "--size", "64x36", "--json", "--out", tmp_path / "cl"
    )
    assert rc == 0, err
    doc = json.loads((tmp_path / "cl" / "results.json").read_text())
    assert doc["settings"]["policy_image_size"] == 64  # the tiny preset's input
    assert doc["routes"][0]["steps"] > 0 and doc["settings"]["speed_head"] is None
    assert doc["settings"]["caution"] is None
    for flag, value, key, want in (("--speed-from", "S", "speed_head", "S"), ("--cautious", "0.3", "caution", 0.3)):
        out_dir = tmp_path / key
        rc, out, err = run(
            capsys, "closed-loop", policy_run, "--routes", "1", "--size", "64x36", flag, value, "--out", out_dir
        )
        assert rc == 0, err
        assert json.loads((out_dir / "results.json").read_text())["settings"][key] == want
        rc, out, err = run(capsys, "closed-loop", "cv", "--routes", "1", flag, value, "--out", tmp_path / f"cv{key}")
        assert rc == 1 and out == ""
        assert_one_line_error(err, "cv")


def test_usage_errors_and_a_bad_run_dir(capsys, tmp_path):
    rc, _out, err = run(capsys, "closed-loop", "cv", "--length", "medium", "--out", tmp_path / "x")
    assert rc == 2 and "short or long" in err
    missing = tmp_path / "no_such_run"
    rc, _out, err = run(capsys, "closed-loop", missing, "--routes", "1", "--out", tmp_path / "y")
    assert rc == 1
    assert_one_line_error(err, missing)
    assert not (tmp_path / "y" / "results.json").exists()
