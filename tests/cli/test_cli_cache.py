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


def test_a_catalog_of_another_camera_caches_that_cameras_frames(capsys, tmp_path, sim_cameras_log):
    import shutil

    import cv2
    import numpy as np

    from mimic_core.io import open_log
    from mimic_core.train.frame_cache import open_cache

    log = tmp_path / "logs" / "cameras.mcap"
    log.parent.mkdir()
    shutil.copy(sim_cameras_log, log)
    cat = tmp_path / "catalog.parquet"
    rc, _out, err = run(capsys, "curate", log.parent, "--out", cat, "--camera", "left")
    assert rc == 0, err
    rc, out, err = run(capsys, "cache", cat, "--size", "32", "--json")
    assert rc == 0, err
    (d,) = json.loads(out)["logs"]
    assert d["sidecar"].endswith("/cameras@left-32.json") and d["foreground"] is False  # no depth: the front's
    cache = open_cache(d["sidecar"])
    k = int(cache.frames[3])
    with open_log(log, camera="left") as opened:
        left = cv2.resize(opened.frames.image(k), (32, 32), interpolation=cv2.INTER_AREA)
        front = cv2.resize(opened.frames_of("front").image(k), (32, 32), interpolation=cv2.INTER_AREA)
    assert np.array_equal(cache.images[3], left) and not np.array_equal(cache.images[3], front)
