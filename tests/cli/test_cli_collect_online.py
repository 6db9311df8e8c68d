"""`mimic collect-online`: help and example, a trained run's relabelled drive, training on it with
`mimic train --online --init-from`, usage errors and a bad run directory."""

from __future__ import annotations

import json

from clihelpers import assert_one_line_error, check_help_and_example, run


def test_help_shows_a_valid_example(capsys):
    check_help_and_example(capsys, "collect-online")


def test_the_options_defaults_are_the_collections_defaults():
    """The command spells its defaults out (for --help); they must stay CollectConfig's, whose defaults
    are left out of collect.json, so that a plain collection keeps reusing earlier ones."""
    import inspect
    from dataclasses import fields

    from mimic_core.eval.closed_loop.online import CollectConfig
    from mimic_viz.commands.collect_online import collect_online_cmd

    options = inspect.signature(collect_online_cmd).parameters
    for f in fields(CollectConfig):
        if f.name in options and f.name != "size":  # size is parsed from WIDTHxHEIGHT
            assert options[f.name].default.default == f.default, f.name


def test_a_run_collects_and_trains_on_its_own_states(capsys, tmp_path, policy_run, policy_catalog):
    out = tmp_path / "online"
    rc, stdout, err = run(
        capsys, "collect-online", policy_run, "--routes", "1", "--seed", "9", "--size", "64x36", "--out", out, "--json"
    )
    assert rc == 0, err
    got = json.loads(stdout)
    doc = json.loads((out / "collect.json").read_text())
    assert got["samples"] == doc["samples"] > 0 and doc["settings"]["seed"] == 9 and doc["privileged"]
    assert (out / "index.parquet").is_file() and (out / "drives" / "route_000.npz").is_file()
    tuned = tmp_path / "tuned"
    rc, stdout, err = run(
        capsys,
        "train",
        "--preset",
        "tiny",
        "--catalog",
        policy_catalog,
        "--out",
        tuned,
        "--max-steps",
        "2",
        "--batch-size",
        "4",
        "--threads",
        "1",
        "--online",
        out,
        "--online-ratio",
        "0.5",
        "--init-from",
        policy_run,
        "--json",
    )
    assert rc == 0, err
    cfg = json.loads((tuned / "run.json").read_text())["train_config"]
    assert cfg["online"] == [str(out.resolve())] and cfg["init_from"] == str(policy_run.resolve())


def test_usage_errors_and_a_bad_run_dir(capsys, tmp_path):
    rc, _out, err = run(capsys, "collect-online", "x", "--length", "medium", "--out", tmp_path / "x")
    assert rc == 2 and "short or long" in err
    missing = tmp_path / "no_such_run"
    rc, _out, err = run(capsys, "collect-online", missing, "--routes", "1", "--out", tmp_path / "y")
    assert rc == 1
    assert_one_line_error(err, missing)
    assert not (tmp_path / "y" / "collect.json").exists()
    rc, _out, err = run(capsys, "collect-online", "x", "--expert-foresight", "psychic", "--out", tmp_path / "z")
    assert rc != 0 and "foresight must be one of truth, observed" in err and len(err.strip().splitlines()) == 1
    rc, _out, err = run(capsys, "collect-online", "x", "--crossing-share", "2", "--out", tmp_path / "z")
    assert rc != 0 and "crossing share must be in [0, 1]" in err and len(err.strip().splitlines()) == 1
