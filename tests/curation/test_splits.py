"""Effective splits: whole logs by hash with many logs, contiguous time blocks with few; no window straddles."""

from __future__ import annotations

import numpy as np
import polars as pl
import pytest

from mimic_core.curation.splits import GAP, SplitConfig, assign_splits, choose_scheme, time_blocks
from mimic_core.curation.stats import catalog_stats
from mimic_core.errors import ConfigError

P = 200_000_000  # 5 Hz


def _fake_catalog(n_logs: int, seconds: float, splits: list[str] | None = None) -> pl.DataFrame:
    n = int(seconds * 5)
    parts = []
    for i in range(n_logs):
        parts.append(
            pl.DataFrame(
                {
                    "log": [f"log_{i:03d}.mcap"] * n,
                    "t_ns": (10**18 + i * 10**13 + np.arange(n) * P).astype(np.int64),
                    "split": [(splits[i] if splits else "train")] * n,
                    "keep": [True] * n,
                }
            )
        )
    return pl.concat(parts)


def _windows_disjoint(df: pl.DataFrame, cfg: SplitConfig) -> None:
    """Per log, the frames of any sample's window [t - (T_h-1) P, t + T P] belong to one split only."""
    for (log,), g in df.group_by("log"):
        spans = {}
        for s in ("train", "val", "test"):
            t = g.filter(pl.col("split") == s)["t_ns"].to_numpy()
            if len(t):
                spans[s] = (t.min() - (cfg.history_frames - 1) * P, t.max() + cfg.future_frames * P)
        order = [s for s in ("train", "val", "test") if s in spans]
        for a, b in zip(order, order[1:]):
            assert spans[a][1] < spans[b][0], (log, a, b, spans)


def test_two_log_catalog_gets_every_split_by_time_blocks(two_log_catalog):
    cat = pl.read_parquet(two_log_catalog)
    # the motivation: the log-name hash puts both sample logs in one split
    assert cat["split"].n_unique() == 1
    df, info = assign_splits(cat)
    assert info.scheme == "time_blocks" and info.logs == 2
    assert "2 logs, under 10" in info.reason
    assert all(info.kept[s] > 0 for s in ("train", "val", "test")), info
    cfg = SplitConfig()
    _windows_disjoint(df, cfg)
    for (log,), g in df.sort("t_ns").group_by("log"):
        s = g["split"].to_list()
        # contiguous blocks in time order, with gaps of at least one window between them
        runs = [s[0]] + [b for a, b in zip(s, s[1:]) if a != b]
        assert runs == ["train", GAP, "val", GAP, "test"], (log, runs)
        gaps = g.with_row_index().filter(pl.col("split") == GAP)
        assert gaps.height >= 2 * (cfg.history_frames + cfg.future_frames) - 2
    # kept rows in each split are full-window rows: their windows stay inside the log
    assert df.filter(pl.col("keep"))["full_window"].all()


def test_time_blocks_respect_fractions_and_gap():
    t = 10**18 + np.arange(3000, dtype=np.int64) * P  # 600 s
    cfg = SplitConfig(fractions=(0.8, 0.1, 0.1))
    s = time_blocks(t, cfg)
    counts = {k: int((s == k).sum()) for k in ("train", "val", "test", GAP)}
    usable = 3000 - (cfg.history_frames - 1) - cfg.future_frames - 2 * cfg.gap_frames
    assert counts["val"] == pytest.approx(0.1 * usable, abs=2)
    assert counts["train"] == pytest.approx(0.8 * usable + cfg.history_frames - 1, abs=2)
    assert counts[GAP] == pytest.approx(2 * cfg.gap_frames, abs=2)
    _windows_disjoint(pl.DataFrame({"log": ["a"] * len(t), "t_ns": t, "split": s}), cfg)
    # a split with fraction 0 gets no block and no gap
    s2 = time_blocks(t, SplitConfig(fractions=(0.9, 0.1, 0.0)))
    assert set(s2) == {"train", "val", GAP}


def test_a_log_too_short_for_blocks_goes_to_train():
    df, info = assign_splits(_fake_catalog(2, 20.0))
    assert set(df["split"]) == {"train"}
    assert "too short" in info.reason and info.kept == {"train": 200, "val": 0, "test": 0}


def test_many_logs_keep_the_hash_split_unless_a_split_is_empty():
    names = ["train"] * 9 + ["val", "test"]
    df, info = assign_splits(_fake_catalog(11, 40.0, names))
    assert info.scheme == "log_hash"
    assert df["split"].to_list() == _fake_catalog(11, 40.0, names)["split"].to_list()
    scheme, reason = choose_scheme(_fake_catalog(11, 40.0, ["train"] * 10 + ["val"]))
    assert scheme == "time_blocks" and "no log to test" in reason
    assert choose_scheme(_fake_catalog(3, 40.0), SplitConfig(scheme="log_hash"))[0] == "log_hash"


def test_split_config_is_validated():
    with pytest.raises(ConfigError, match="scheme"):
        SplitConfig(scheme="random")
    with pytest.raises(ConfigError, match=r"fractions.*\(0\.5, 0\.1, 0\.1\)"):
        SplitConfig(fractions=(0.5, 0.1, 0.1))


def test_stats_say_which_scheme(two_log_catalog):
    d = catalog_stats(pl.scan_parquet(two_log_catalog))
    assert d["split_scheme"]["scheme"] == "time_blocks"
    assert d["split_scheme"]["kept"]["val"] > 0
