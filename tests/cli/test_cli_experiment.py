"""`mimic experiment`: --help, one-line errors, a reduced tiny `main` end to end, resuming it."""

from __future__ import annotations

import json
from pathlib import Path

from policyhelpers import help_has_example, one_line_error, run

REDUCED = ("--preset", "tiny", "--max-steps", "2", "--batch-size", "4", "--threads", "1")


def test_help_has_an_example(capsys):
    help_has_example(capsys, "experiment")


def test_bad_experiment_scale_and_logs_are_one_line(capsys, tmp_path):
    rc, _, err = run(capsys, "experiment", "tables", "--out", tmp_path / "x")
    assert rc == 1
    one_line_error(err, "experiment: 'tables'")
    rc, _, err = run(capsys, "experiment", "main", "--scale", "huge", "--out", tmp_path / "x")
    assert rc == 1
    one_line_error(err, "experiment: scale='huge'")
    missing = tmp_path / "no-logs"
    rc, _, err = run(capsys, "experiment", "main", "--logs", missing, "--out", tmp_path / "x")
    assert rc == 1
    one_line_error(err, str(missing))
    assert not (tmp_path / "x").exists()


def test_reduced_tiny_main_end_to_end_then_resumed_without_training(capsys, policy_catalog, tmp_path):
    """Two 60 s logs, the tiny model for 2 steps: every row of Tab. I/II is filled (the pretrained rows say
    their weights are missing), the CV row equals `mimic baseline cv` + `mimic eval` on the same samples, and
    a second invocation trains nothing and writes the same table."""
    out = tmp_path / "exp"
    logs = policy_catalog.parent / "logs"
    rc, stdout, err = run(capsys, "experiment", "main", "--logs", logs, "--out", out, *REDUCED, "--json")
    assert rc == 0, err
    first = json.loads(stdout)
    assert sorted(r.split("-")[0] for r in first["trained"]) == ["citywalker", "mimic", "vint"]
    table = (out / "table.md").read_text()
    for row in ("| CV |", "| Goal line |", "| ViNT* |", "| CityWalker* |", "| MIMIC |", "Tab. I:", "Tab. II:"):
        assert row in table, row
    assert table.count("pretrained weights not available here") == 10  # 5 rows x 2 tables
    res = json.loads((out / "results.json").read_text())
    rows = {r["name"]: r for r in res["rows"]}
    assert list(rows) == ["CV", "Goal line", "ViNT*", "CityWalker*", "MIMIC"]
    for name, r in rows.items():
        for subset in ("regular", "recovery"):
            m = r["subsets"][subset]["metrics"]["minADE_1s"]
            assert m["mean"] is not None and m["mean"] >= 0 and m["std"] == 0.0, (name, subset)
    assert rows["MIMIC"]["subsets"]["regular"]["samples"] == res["data"]["kept_per_split"]["test"]

    samples = next(out.glob("runs/mimic-*/seed0/eval/SAMPLES.parquet"))
    rc, _, err = run(capsys, "baseline", "cv", samples, "--out", tmp_path / "cv.parquet")
    assert rc == 0, err
    rc, stdout, err = run(capsys, "eval", tmp_path / "cv.parquet", "--samples", samples, "--json")
    assert rc == 0, err
    direct = json.loads(stdout)
    for subset in ("regular", "recovery"):
        got = rows["CV"]["subsets"][subset]["metrics"]
        assert got["minADE_1s"]["mean"] == direct[subset]["minADE_1s"]
        assert got["L2_2s"]["mean"] == direct[subset]["L2_2s"]

    def body(text):  # the table without the invocation's own lines (command, wall time)
        return [line for line in text.splitlines() if not line.startswith(("Command:", "Wall time"))]

    rc, stdout, err = run(capsys, "experiment", "main", "--logs", logs, "--out", out, *REDUCED, "--json")
    assert rc == 0, err
    assert json.loads(stdout)["trained"] == []
    assert body((out / "table.md").read_text()) == body(table)
    assert (out / "tables" / "main.md").is_file()


def test_reduced_closed_loop_experiment_drives_every_row_then_resumes(capsys, policy_catalog, tmp_path):
    """The tiny model for 2 steps, one short route per route seed: every row of Tab. V is filled from
    the drives' own results, a baseline row equals `mimic closed-loop` on the same routes, and a second
    invocation trains and drives nothing new."""
    out = tmp_path / "exp"
    logs = policy_catalog.parent / "logs"
    args = (
        "experiment",
        "closed-loop",
        "--logs",
        logs,
        "--out",
        out,
        *REDUCED,
        "--route-seeds",
        "3,4",
        "--short-routes",
        "1",
        "--long-routes",
        "0",
        "--drive-workers",
        "1",
        "--online-routes",
        "1",
        "--online-steps",
        "2",
        "--json",
    )
    rc, stdout, err = run(capsys, *args)
    assert rc == 0, err
    first = json.loads(stdout)
    assert sorted(r.split("-")[0] for r in first["trained"]) == [
        "citywalker",
        "corrective",
        "mimic",
        "online",
        "relight",
        "relight",
        "vint",
    ]
    table = (out / "table.md").read_text()
    for text in (
        "Tab. V: closed loop, route seed 3",
        "Tab. V: closed loop, route seed 4",
        "| Goal line |",
        "| MIMIC + both |",
        "Open loop, regular test samples",
    ):
        assert text in table, text
    res = json.loads((out / "results.json").read_text())
    rows = {r["name"]: r for r in res["closed_loop"]["3"]}
    assert len(rows) == 9
    # the online row, DAgger rounds: the corrective run drove a route of seed 500 (not reported) and was
    # fine-tuned on it; that run drove one of seed 501 and was fine-tuned on both; ...; the row's run is the last
    online = Path(next(r for r in res["runs"] if r["row"].startswith("MIMIC + online"))["folder"])
    corrective = Path(next(r for r in res["runs"] if r["row"] == "MIMIC + corrective expansion")["folder"])
    seeds = res["scale"]["online_route_seeds"]
    assert seeds[0] == 500 and not set(seeds) & {3, 4}
    driver = corrective / "run"
    for r, rs in enumerate(seeds):
        collected = json.loads((online / "collect" / f"routes{rs}" / "collect.json").read_text())
        assert collected["settings"]["seed"] == rs and collected["privileged"]
        assert collected["policy"] == str(driver)
        tuned = online / "rounds" / f"round{r}" / "run" if r < len(seeds) - 1 else online / "run"
        cfg = json.loads((tuned / "run.json").read_text())["train_config"]
        assert cfg["init_from"] == str(driver.resolve()) and len(cfg["online"]) == r + 1
        driver = tuned
    for r in rows.values():
        assert r["outcomes"] and sum(r["outcomes"].values()) == 1
        assert r["columns"]["goal_reaching"]["mean"] in (0.0, 1.0)
    rc, stdout, err = run(
        capsys,
        "closed-loop",
        "goal-line",
        "--routes",
        "1",
        "--seed",
        "3",
        "--pedestrians",
        "--size",
        "240x135",
        "--out",
        tmp_path / "gl",
        "--json",
    )
    assert rc == 0, err
    direct = json.loads(stdout)["summary"]
    assert rows["Goal line"]["outcomes"] == direct["outcomes"]
    assert rows["Goal line"]["columns"]["spl"]["mean"] == direct["spl"]
    rc, stdout, err = run(capsys, *args)
    assert rc == 0, err
    assert json.loads(stdout)["trained"] == []
