"""`mimic cache`: --help, a bad path, frames cached once and reused."""

from __future__ import annotations

import json

from policyhelpers import help_has_example, one_line_error, run


def test_help_has_an_example(capsys):
    help_has_example(capsys, "cache")


def test_bad_path_is_one_line(capsys, tmp_path):
    missing = tmp_path / "missing.parquet"
    rc, _, err = run(capsys, "cache", missing, "--size", "32")
    assert rc == 1
    one_line_error(err, str(missing))


def test_cache_is_built_once_then_reused(capsys, policy_catalog, tmp_path):
    cache = tmp_path / "cache"
    rc, out, err = run(capsys, "cache", policy_catalog, "--size", "64", "--cache-dir", cache, "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert [x["log"] for x in d["logs"]] == ["log_000.mcap", "log_001.mcap"] and all(x["built"] for x in d["logs"])
    rc, out, _ = run(capsys, "cache", policy_catalog, "--size", "64", "--cache-dir", cache)
    assert rc == 0 and out.count("up to date") == 2
