"""Train / val / test splits that work on small data.

The catalog's ``split`` column assigns whole logs by a hash of the log name
(:func:`mimic_core.curation.catalog.split_of`). That is the right thing with
many logs (no scene is seen in two splits) but with a handful of logs whole
splits come out empty: two logs can both land in ``val`` and leave nothing to
train on. So the effective split of a catalog is chosen by a rule:

- ``log_hash``: the catalog's own column, used when the catalog has at least
  ``min_logs`` logs *and* that column gives every split with a positive
  fraction at least one log;
- ``time_blocks``: otherwise, each log is cut into contiguous time blocks,
  train first, then val, then test (``fractions`` of the log's usable time),
  with a gap of one window (``T_h + T`` samples) between consecutive blocks.
  A sample's window spans ``T_h - 1`` samples before it and ``T`` after, so
  with that gap no two samples of different splits share a single frame.
  Samples inside a gap get the split ``gap`` (never used).

The rule is a pure function of the catalog, so every consumer (the dataset,
``mimic anchors``, ``mimic predict``, ``mimic stats``) sees the same splits
without the catalog being rewritten; :class:`SplitInfo` records which scheme
was used and why (the dataset, the run directory and PREDICTIONS.parquet keep it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import polars as pl

from mimic_core.errors import ConfigError

SPLITS = ("train", "val", "test")
SCHEMES = ("auto", "log_hash", "time_blocks")
#: the split of samples that fall between two time blocks
GAP = "gap"


@dataclass(frozen=True)
class SplitConfig:
    """How the effective split is chosen (see the module docstring).

    history_frames, future_frames: T_h and T at ``sample_hz`` (the gap between
    time blocks is T_h + T samples); the defaults are the curation's.
    """

    scheme: str = "auto"
    min_logs: int = 10
    fractions: tuple[float, float, float] = (0.8, 0.1, 0.1)
    history_frames: int = 16
    future_frames: int = 40
    sample_hz: float = 5.0

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"split config: scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if not isinstance(self.min_logs, int) or self.min_logs < 1:
            raise ConfigError(f"split config: min_logs must be an integer >= 1, got {self.min_logs!r}")
        f = tuple(float(v) for v in self.fractions)
        if len(f) != 3 or min(f) < 0 or abs(sum(f) - 1.0) > 1e-6 or f[0] <= 0:
            raise ConfigError(
                f"split config: fractions must be three non-negative numbers summing to 1 with "
                f"train > 0, got {self.fractions!r}"
            )
        if self.history_frames < 1 or self.future_frames < 1:
            raise ConfigError(
                f"split config: history_frames={self.history_frames!r} and "
                f"future_frames={self.future_frames!r} must be >= 1"
            )
        if not self.sample_hz > 0:
            raise ConfigError(f"split config: sample_hz must be > 0, got {self.sample_hz!r}")

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.sample_hz))

    @property
    def gap_frames(self) -> int:
        return self.history_frames + self.future_frames


@dataclass
class SplitInfo:
    """Which scheme was used, why, and the kept samples per split."""

    scheme: str
    reason: str
    logs: int
    fractions: tuple[float, float, float]
    gap_frames: int
    kept: dict[str, int] = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["fractions"] = list(self.fractions)
        return d


def choose_scheme(catalog: pl.DataFrame | pl.LazyFrame, cfg: SplitConfig | None = None) -> tuple[str, str]:
    """(scheme, one-line reason) for this catalog under ``cfg``."""
    cfg = cfg or SplitConfig()
    per_log = catalog.lazy().group_by("log").agg(pl.col("split").first()).collect()
    n = per_log.height
    if cfg.scheme != "auto":
        return cfg.scheme, f"asked for {cfg.scheme}"
    if n < cfg.min_logs:
        return "time_blocks", f"{n} logs, under {cfg.min_logs}: contiguous time blocks within each log"
    have = set(per_log["split"].to_list())
    missing = [s for s, f in zip(SPLITS, cfg.fractions) if f > 0 and s not in have]
    if missing:
        return "time_blocks", (
            f"{n} logs, but the log-name hash gives no log to {', '.join(missing)}: "
            "contiguous time blocks within each log"
        )
    return "log_hash", f"{n} logs: whole logs by a hash of the log name (the catalog's split column)"


def time_blocks(t_ns: np.ndarray, cfg: SplitConfig | None = None) -> np.ndarray:
    """Split of each sample of ONE log by contiguous time blocks: (N,) array of str (see :func:`fits_blocks`).

    t_ns (N,) int64: the log's sample times (any order). The blocks cover the
    times where a full window fits (``T_h - 1`` samples after the first sample,
    ``T`` before the last); samples before (after) that range belong to the
    first (last) block. A log too short for every block plus the gaps goes
    wholly to ``train``.
    """
    cfg = cfg or SplitConfig()
    t = np.asarray(t_ns, np.int64)
    out = np.full(len(t), "train", dtype=object)
    lo, usable, gap, active = _block_layout(t, cfg)
    if usable <= 0:
        return out.astype(str)
    out[:] = GAP
    start = lo
    for i, (name, frac) in enumerate(active):
        end = start + frac * usable
        first, last = i == 0, i == len(active) - 1
        if first and last:
            inside = np.ones(len(t), bool)
        elif first:
            inside = t < end
        elif last:
            inside = t >= start
        else:
            inside = (t >= start) & (t < end)
        out[inside] = name
        start = end + gap
    return out.astype(str)


def _block_layout(t: np.ndarray, cfg: SplitConfig):
    """(first block start ns, usable ns, gap ns, [(split, fraction)] with fraction > 0) of one log."""
    active = [(s, f) for s, f in zip(SPLITS, cfg.fractions) if f > 0]
    gap = cfg.gap_frames * cfg.period_ns
    if not len(t):
        return 0, 0, gap, active
    lo = int(t.min()) + (cfg.history_frames - 1) * cfg.period_ns
    hi = int(t.max()) - cfg.future_frames * cfg.period_ns
    return lo, hi - lo - gap * (len(active) - 1), gap, active


def fits_blocks(t_ns: np.ndarray, cfg: SplitConfig | None = None) -> bool:
    """Whether one log (sample times (N,)) is long enough for every block plus the gaps."""
    return _block_layout(np.asarray(t_ns, np.int64), cfg or SplitConfig())[1] > 0


def assign_splits(
    catalog: pl.DataFrame | pl.LazyFrame, cfg: SplitConfig | None = None
) -> tuple[pl.DataFrame, SplitInfo]:
    """The catalog with its ``split`` column replaced by the effective split, and the :class:`SplitInfo`.

    Under ``log_hash`` the column is unchanged; under ``time_blocks`` every
    log's samples are split by :func:`time_blocks` (``gap`` between blocks).
    """
    cfg = cfg or SplitConfig()
    df = catalog.lazy().collect() if isinstance(catalog, pl.LazyFrame) else catalog
    scheme, reason = choose_scheme(df, cfg)
    if scheme == "time_blocks" and df.height:
        split = np.empty(df.height, dtype=object)
        logs = df["log"].to_numpy()
        t = df["t_ns"].to_numpy()
        short = 0
        for name in np.unique(logs):
            idx = np.flatnonzero(logs == name)
            split[idx] = time_blocks(t[idx], cfg)
            short += not fits_blocks(t[idx], cfg)
        df = df.with_columns(pl.Series("split", split.astype(str), dtype=pl.Utf8))
        if short:
            need = (cfg.history_frames - 1 + cfg.future_frames + 2 * cfg.gap_frames) / cfg.sample_hz
            reason += f"; {short} log(s) too short for three blocks (need well over {need:.0f} s) went wholly to train"
    kept = {s: 0 for s in SPLITS}
    if df.height and "keep" in df.columns:
        for s, n in df.filter(pl.col("keep")).group_by("split").len().iter_rows():
            if s in kept:
                kept[s] = int(n)
    n_logs = df["log"].n_unique() if df.height else 0
    info = SplitInfo(scheme, reason, n_logs, tuple(float(v) for v in cfg.fractions), cfg.gap_frames, kept)
    return df, info


__all__ = [
    "GAP",
    "SCHEMES",
    "SPLITS",
    "SplitConfig",
    "SplitInfo",
    "assign_splits",
    "choose_scheme",
    "fits_blocks",
    "time_blocks",
]
