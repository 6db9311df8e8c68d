"""Frame cache: built once, reused, rebuilt when the log changes or frames are missing; atomic."""

from __future__ import annotations

import shutil
import warnings

import cv2
import numpy as np
import pytest

from mimic_core.io import open_log
from mimic_core.io.hashing import content_hash
from mimic_core.train.errors import CacheError
from mimic_core.train.frame_cache import ensure_cache, open_cache, sidecar_path


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        yield


def test_build_then_reuse(sim_catalog, tmp_path):
    log = sim_catalog.parent / "logs" / "log_000.mcap"
    cache, built = ensure_cache(log, 32, tmp_path)
    assert built and len(cache) == 300  # 60 s at 5 Hz
    assert cache.images.shape == (300, 32, 32, 3) and cache.images.dtype == np.uint8
    assert isinstance(cache.images, np.memmap)
    assert cache.fg is not None and cache.fg.shape == (300, 32, 32)
    assert cache.log_hash == content_hash(log)
    with open_log(log) as lg:
        k = int(cache.frames[17])
        want = cv2.resize(lg.frames.image(k), (32, 32), interpolation=cv2.INTER_AREA)
        assert np.array_equal(cache.images[17], want)
        assert cache.t_ns[17] == lg.frames.t_ns[k]
    assert np.all(np.diff(cache.t_ns) > 0)
    side = sidecar_path(tmp_path, log.name, 32)
    mtime = side.stat().st_mtime_ns
    again, built = ensure_cache(log, 32, tmp_path)
    assert not built and side.stat().st_mtime_ns == mtime
    assert np.array_equal(again.images[17], cache.images[17])
    # another size is another cache
    _, built = ensure_cache(log, 16, tmp_path)
    assert built and sidecar_path(tmp_path, log.name, 16).is_file()


def test_frames_asked_for_are_added(sim_catalog, tmp_path):
    log = sim_catalog.parent / "logs" / "log_000.mcap"
    cache, _ = ensure_cache(log, 16, tmp_path)
    extra = [1, 2, 3]
    assert not np.isin(extra, cache.frames).any()
    with pytest.raises(CacheError, match="frame 1 is not in the cache"):
        cache.rows_of(extra)
    cache2, built = ensure_cache(log, 16, tmp_path, frames=extra)
    assert built and np.isin(cache.frames, cache2.frames).all()
    assert np.array_equal(cache2.frames[cache2.rows_of(extra)], extra)
    # only the arrays the sidecar names are left
    assert len(list(tmp_path.glob("log_000-16-*.npy"))) == 2  # images + foreground


def test_rebuilt_when_the_log_changes(sim_catalog, tmp_path):
    logs = sim_catalog.parent / "logs"
    log = tmp_path / "log.mcap"
    shutil.copy(logs / "log_000.mcap", log)
    first, _ = ensure_cache(log, 16, tmp_path / "c")
    shutil.copy(logs / "log_001.mcap", log)  # same name, other content
    second, built = ensure_cache(log, 16, tmp_path / "c")
    assert built and second.log_hash == content_hash(log) != first.log_hash
    assert not np.array_equal(np.asarray(first.images), np.asarray(second.images))
    assert open_cache(sidecar_path(tmp_path / "c", "log.mcap", 16)).log_hash == second.log_hash


def test_failed_build_keeps_the_previous_cache(sim_catalog, tmp_path):
    log = sim_catalog.parent / "logs" / "log_000.mcap"
    cache, _ = ensure_cache(log, 16, tmp_path)
    side = sidecar_path(tmp_path, log.name, 16)
    before = side.read_text()
    with pytest.raises(CacheError, match=r"log_000\.mcap: frame 99999 out of range"):
        ensure_cache(log, 16, tmp_path, frames=[99999])
    assert side.read_text() == before
    assert not list(tmp_path.glob(".tmp-*"))
    assert open_cache(side).images.shape == cache.images.shape


def test_bad_sidecar_is_an_error(tmp_path):
    p = tmp_path / "x-16.json"
    p.write_text("{}")
    with pytest.raises(CacheError, match="not a frame cache sidecar"):
        open_cache(p)
