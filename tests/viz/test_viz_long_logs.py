"""Hour-long logs: what `mimic view` and the web UI hold at once is bounded by a batch or a block, not by the
log's length (checked structurally: the rows each call sends, the blocks kept), and the results are the same
as computing everything at once."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from mimic_core.io import open_log
from mimic_viz import excerpt as excerpt_mod
from mimic_viz.excerpt import LogExcerpt
from mimic_viz.rerun import layers


class Recorder:
    """A stand-in RecordingStream: counts the rows of every send_columns call, by entity."""

    def __init__(self):
        self.rows: dict[str, list[int]] = {}

    def send_columns(self, entity, indexes, columns):
        self.rows.setdefault(entity, []).append(len(indexes[0].as_arrow_array()))

    def log(self, *args, **kwargs):
        pass


@pytest.fixture
def excerpt(sim_log):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = open_log(sim_log)
    try:
        yield LogExcerpt(log)
    finally:
        log.close()


def test_the_layers_send_in_batches_whatever_the_length(excerpt, monkeypatch):
    monkeypatch.setattr(layers, "FUTURE_BATCH", 7)
    monkeypatch.setattr(layers, "CLOUD_BATCH", 2)
    monkeypatch.setattr(layers, "SERIES_BATCH", 11)
    rec = Recorder()
    opts = layers.LayerOptions(cloud_every=5)
    F = len(excerpt.frame_numbers)
    assert layers.log_future(rec, excerpt, opts) == F
    n_clouds = layers.log_cloud(rec, excerpt, opts)
    n_pose = layers.log_pose(rec, excerpt, opts)
    layers.log_gps(rec, excerpt, opts)
    layers.log_series(rec, excerpt, opts)
    from mimic_viz.rerun import entities

    assert max(rec.rows[entities.FUTURE]) <= 7 and sum(rec.rows[entities.FUTURE]) == F
    assert max(rec.rows[entities.CLOUD]) <= 2 and sum(rec.rows[entities.CLOUD]) == n_clouds > 2
    assert max(rec.rows[entities.EGO]) <= 11 and sum(rec.rows[entities.EGO]) == n_pose
    for entity in (entities.GPS_FIX, entities.GPS_ERROR, entities.SPEED, entities.YAW_RATE):
        assert max(rec.rows[entity]) <= 11 and len(rec.rows[entity]) > 1
    # the image's future: once one batch sent, every later one does, so no frame keeps an earlier batch's line
    sent = rec.rows.get(entities.IMAGE_FUTURE, [])
    assert sum(sent) == F - 7 * (len(range(0, F, 7)) - len(sent)) or not sent


def test_a_frames_future_comes_from_its_block_and_few_blocks_are_kept(excerpt, monkeypatch):
    monkeypatch.setattr(excerpt_mod, "FUTURE_BLOCK", 9)
    uv_all, seen_all = excerpt.futures_uv
    xy_all, valid_all = excerpt.futures_xy
    for i in [0, 8, 9, 40, len(excerpt.frame_numbers) - 1, 3]:
        block = excerpt.future_of(i)
        j = i - block.lo
        assert 0 <= j < len(block) <= 9
        np.testing.assert_array_equal(block.seen[j], seen_all[i])
        np.testing.assert_array_equal(block.uv[j][block.seen[j]], uv_all[i][seen_all[i]])
        np.testing.assert_array_equal(block.xy[j][block.valid[j]], xy_all[i][valid_all[i]])
        assert len(excerpt._future_blocks) <= excerpt_mod.FUTURE_BLOCKS_KEPT
    ov = excerpt.overlay(40)
    assert ov.frame_number == int(excerpt.frame_numbers[40])


def test_labels_read_around_a_frame_are_those_of_the_whole_truth(sim_log, monkeypatch):
    monkeypatch.setattr(excerpt_mod, "TRUTH_BLOCK_S", 0.7)
    monkeypatch.setattr(excerpt_mod, "TRUTH_MARGIN_S", 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = open_log(sim_log)
    try:
        near, whole = LogExcerpt(log, 0.5, 3.5), LogExcerpt(log, 0.5, 3.5)
        whole.truth  # noqa: B018 - read whole first
        times = near.frame_t_ns[::5]
        assert [near.labels_at(int(t)) for t in times] == [whole.labels_at(int(t)) for t in times]
        assert "truth" not in near.__dict__  # never read whole
        assert len(near._truth_blocks) <= 2
        pieces = list(LogExcerpt(log, 0.5, 3.5).truth_pieces(seconds=0.4))
        assert len(pieces) > 2
        import polars as pl

        assert pl.concat(pieces).equals(whole.truth)
    finally:
        log.close()
