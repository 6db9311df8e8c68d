"""A fleet's folders: same-named logs of two robots, keyed by their paths, through curate, train, predict,
eval, index, query (and the errors joined per tag), view and the web UI's failure table; a catalog stored away
from its logs, and a moved tree."""

from __future__ import annotations

import json
import shutil
import warnings

import polars as pl
import pytest

from mimic_viz.cli import main

KEYS = ["robot1/day1/log_000.mcap", "robot2/day1/log_000.mcap"]


def curation_config():
    """Every straight sample kept: the default keeps a random 35 % of them, which can leave a log of 60 s
    without one kept sample in its small validation block (the draw follows the log's bytes)."""
    from mimic_core.curation import CurationConfig

    return CurationConfig(straight_keep=1.0)


def run(capsys, *argv):
    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    """fleet/robot{1,2}/day1/log_000.mcap (60 s, 64x36, different seeds) curated into a catalog kept away from
    the fleet (other/catalog.parquet)."""
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_logs

    d = tmp_path_factory.mktemp("fleet")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(d / "fleet" / "robot1" / "day1", 1, 60.0, seed=2, size=(64, 36))
        simulate_logs(d / "fleet" / "robot2" / "day1", 1, 60.0, seed=3, size=(64, 36))
        res = curate([d / "fleet"], d / "other" / "catalog.parquet", curation_config())
    assert sorted(res.processed) == KEYS and not res.failed
    return d


def test_catalog_keys_logs_by_path_and_records_root_and_hash(fleet):
    cat = pl.read_parquet(fleet / "other" / "catalog.parquet")
    per_log = cat.group_by("log").agg(pl.col("log_root").first(), pl.col("log_hash").n_unique()).sort("log")
    assert per_log["log"].to_list() == KEYS
    assert set(per_log["log_root"]) == {str((fleet / "fleet").resolve())} and set(per_log["log_hash"]) == {1}
    assert cat.filter(pl.col("log") == KEYS[0])["log_hash"][0] != cat.filter(pl.col("log") == KEYS[1])["log_hash"][0]


def test_recuration_skips_both_same_named_logs(fleet):
    from mimic_core.curation import curate

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate([fleet / "fleet"], fleet / "other" / "catalog.parquet", curation_config())
    assert sorted(res.skipped) == KEYS and not res.processed


def test_train_predict_eval_find_the_logs_through_the_recorded_root(fleet, capsys, tmp_path):
    cat = fleet / "other" / "catalog.parquet"
    run_dir = tmp_path / "run"
    rc, _, err = run(
        capsys, "train", "--preset", "tiny", "--catalog", cat, "--out", run_dir, "--max-steps", "2",
        "--batch-size", "4", "--eval-interval", "2", "--ckpt-interval", "2", "--workers", "0", "--threads", "1",
    )  # fmt: skip
    assert rc == 0, err
    # one frame cache per log, not one shared by the two log_000s
    sidecars = sorted(p.name for p in (fleet / "other" / "cache").glob("*.json"))
    assert [s.rsplit("-", 1)[0] for s in sidecars] == ["robot1__day1__log_000", "robot2__day1__log_000"]
    pred = tmp_path / "p" / "PREDICTIONS.parquet"
    rc, out, err = run(capsys, "predict", run_dir, cat, "--split", "val", "--out", pred, "--json")
    assert rc == 0, err
    samples = pl.read_parquet(json.loads(out)["samples"])
    assert set(samples["log"]) <= set(KEYS) and samples["log"].n_unique() == 2
    per_sample = tmp_path / "p" / "errors.parquet"
    rc, out, err = run(
        capsys, "eval", pred, "--samples", json.loads(out)["samples"], "--per-sample", per_sample, "--json"
    )
    assert rc == 0, err
    errors = pl.read_parquet(per_sample)
    assert set(errors["log"]) == set(samples["log"])
    # the index keeps the robots apart, and each sample's error lands on its own robot's frames
    fleet_dir = tmp_path / "index"
    rc, out, err = run(capsys, "index", fleet / "fleet", "--catalog", cat, "--out", fleet_dir, "--json")
    assert rc == 0, err
    from mimic_core.fleet.query import errors_by_tag, query_hits

    hits = query_hits(fleet_dir, "speed > 0.5")
    assert sorted(hits["log"].unique()) == KEYS
    assert set(hits.filter(pl.col("log") == KEYS[1])["log_root"]) == {str((fleet / "fleet").resolve())}
    _table, placed, info = errors_by_tag(fleet_dir, errors)
    assert info["placed"] == errors.height and not info["ambiguous"]
    assert sorted(placed["log"].unique()) == sorted(errors["log"].unique())
    # the web UI's failure table places each row at its own robot's log
    from mimic_viz.web.failures import FailureTable

    table = FailureTable(errors, KEYS, fleet / "fleet").table
    assert (table["served_log"] == table["log"]).all()
    # mimic failures finds each robot's own log under the folders the files name
    from mimic_viz.failures import locate_logs

    found = locate_logs(KEYS, [fleet / "fleet" / "robot1", fleet / "fleet" / "robot2"])
    assert {k: p.resolve() for k, p in found.items()} == {k: (fleet / "fleet" / k).resolve() for k in KEYS}


def test_view_saves_one_recording_per_key(fleet, capsys, tmp_path):
    rc, out, err = run(capsys, "view", fleet / "fleet", "--save", tmp_path / "rrd", "--layers", "image", "--json")
    assert rc == 0, err
    assert sorted(r["log"] for r in json.loads(out)) == KEYS
    assert sorted(p.relative_to(tmp_path / "rrd").as_posix() for p in (tmp_path / "rrd").rglob("*.rrd")) == [
        k.replace(".mcap", ".rrd") for k in KEYS
    ]


def test_catalog_rows_of_a_served_log_are_its_own(fleet):
    from mimic_viz.excerpt import catalog_rows

    cat = fleet / "other" / "catalog.parquet"
    for key in KEYS:
        rows = catalog_rows(cat, fleet / "fleet" / key)
        assert rows.height > 0 and set(rows["log"]) == {key}


def test_a_moved_tree_is_found_again_through_logs(fleet, capsys, tmp_path):
    moved = tmp_path / "archive" / "fleet"
    shutil.copytree(fleet / "fleet", moved)
    cat = tmp_path / "catalog.parquet"
    shutil.copy(fleet / "other" / "catalog.parquet", cat)
    # the recorded root still holds the logs: found there
    from mimic_core.curation import catalog_log_roots
    from mimic_core.io.discover import resolve_log_keys

    assert catalog_log_roots(cat)[0] == (fleet / "fleet").resolve()
    # --logs the new place (or a folder above it): each key finds its own copy
    for root in (moved, tmp_path / "archive"):
        found = resolve_log_keys(KEYS, [root])
        assert {k: p.resolve() for k, p in found.items()} == {k: (moved / k).resolve() for k in KEYS}
    rc, out, err = run(capsys, "cache", cat, "--logs", tmp_path / "archive", "--cache-dir", tmp_path / "c", "--json")
    assert rc == 0, err
    assert sorted(d["log"] for d in json.loads(out)["logs"]) == KEYS


def test_a_catalog_keyed_by_file_names_is_rekeyed_not_doubled(fleet, tmp_path):
    """A nested log curated before keys (its rows under its bare file name) is curated again under its key,
    and its old rows go, so the catalog never holds one log twice."""
    from mimic_core.curation import curate

    cat = tmp_path / "catalog.parquet"
    old = pl.read_parquet(fleet / "other" / "catalog.parquet").filter(pl.col("log") == KEYS[0])
    old.drop("log_root").with_columns(pl.lit("log_000.mcap").alias("log")).write_parquet(cat)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = curate([fleet / "fleet"], cat, curation_config())
    assert sorted(res.processed) == KEYS
    logs = pl.read_parquet(cat)["log"]
    assert sorted(logs.unique()) == KEYS and logs.len() == pl.read_parquet(fleet / "other" / "catalog.parquet").height
