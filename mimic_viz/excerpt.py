"""What the Rerun layers, the figures and the clips show of one log, computed once.

:class:`LogExcerpt` is an open :class:`~mimic_core.io.Log` cut to a time
range, with the catalog rows of that log and the simulator's truth labels; it
gives the arrays every layer needs (camera frames in range, their ego states,
the ground-truth future of every frame, projections into the camera). Called
an excerpt, not a scene: in this project a scene is the simulator's world
(:mod:`mimic_core.sim.scene`). Nothing here imports Rerun or matplotlib.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from mimic_core.errors import ConfigError, MimicError
from mimic_core.io.discover import naming_log

# the future and its projection live in mimic_core (the Foxglove export draws them too); re-exported here
from mimic_core.io.futures import (  # noqa: F401
    FUTURE_HORIZON_S,
    FUTURE_MARKS_S,
    FUTURE_STEP_S,
    future_world,
    project_ego_ground,
    true_runs,
    world_to_ego_xy,
)
from mimic_core.io.truth import has_truth, read_truth

if TYPE_CHECKING:
    import polars as pl

CATALOG_DEFAULTS = {
    "behavior": None,
    "abnormal": False,
    "abnormal_kind": None,
    "keep": True,
    "weight": 1.0,
    "frame": None,
    "goal_x": None,
    "goal_y": None,
    "split": None,
}


# -- catalog and truth ------------------------------------------------------------------


def load_catalog(source) -> pl.DataFrame:
    """A curation catalog as a polars DataFrame (a parquet path, a DataFrame or a LazyFrame).

    Needs ``log`` and ``t_ns``; the optional columns (``behavior``,
    ``abnormal``, ``abnormal_kind``, ``keep``, ``weight``, ``frame``,
    ``goal_x``, ``goal_y``, ``split``) are added with neutral values when missing.
    """
    import polars as pl

    if isinstance(source, (str, os.PathLike)):
        from mimic_core.curation import scan_catalog

        df, where = scan_catalog(source).collect(), str(source)  # one-line errors for a missing or bad file
    elif isinstance(source, pl.LazyFrame):
        df, where = source.collect(), "catalog"
    elif isinstance(source, pl.DataFrame):
        df, where = source, "catalog"
    else:
        raise ConfigError(f"catalog must be a parquet path or a polars DataFrame, got {type(source).__name__}")
    missing = [c for c in ("log", "t_ns") if c not in df.columns]
    if missing:
        raise ConfigError(f"{where}: catalog lacks required column(s) {missing} (has {df.columns})")
    add = []
    for col, default in CATALOG_DEFAULTS.items():
        if col not in df.columns:
            dtype = {bool: pl.Boolean, float: pl.Float64}.get(type(default), pl.Utf8)
            if col in ("frame",):
                dtype = pl.Int64
            if col in ("goal_x", "goal_y"):
                dtype = pl.Float64
            add.append(pl.lit(default, dtype=dtype).alias(col))
    if add:
        df = df.with_columns(add)
    return df.with_columns(pl.col("t_ns").cast(pl.Int64))


def catalog_rows(catalog, log_name: str | os.PathLike, start_ns: int | None = None, end_ns: int | None = None):
    """The catalog rows of the log at ``log_name`` (its path; matched by key,
    :func:`~mimic_core.io.discover.naming_log`), sorted by time, within [start_ns, end_ns)."""
    import polars as pl

    df = load_catalog(catalog)
    rows = df.filter(pl.Series(naming_log(df["log"].to_list(), log_name)))
    if start_ns is not None:
        rows = rows.filter(pl.col("t_ns") >= start_ns)
    if end_ns is not None:
        rows = rows.filter(pl.col("t_ns") < end_ns)
    return rows.sort("t_ns")


#: Seconds of truth read at a time around a frame whose labels are asked for (:meth:`LogExcerpt.labels_at`):
#: 200 messages at 20 Hz, a few ms, so a jump anywhere in an hour-long log stays a frame change
TRUTH_BLOCK_S = 10.0
#: Seconds read either side of a truth block (a frame near its edge still finds its nearest row in it)
TRUTH_MARGIN_S = 2.0


def _nearest_row(df, t_ns: int) -> dict | None:
    """The row of ``df`` (sorted by ``t_ns``) nearest to ``t_ns`` as a dict; None for no rows."""
    if df is None or not len(df):
        return None
    t = df["t_ns"].to_numpy()
    j = int(np.clip(np.searchsorted(t, t_ns), 0, len(t) - 1))
    if j > 0 and abs(t[j - 1] - t_ns) < abs(t[j] - t_ns):
        j -= 1
    return df.row(j, named=True)


#: Frames whose futures are made together when one of them is shown (5 s at 20 Hz: a jump anywhere in an
#: hour-long log costs a few ms, playing makes one block every 100 frames)
FUTURE_BLOCK = 100
#: Blocks of futures an excerpt keeps (scrubbing across a block's edge does not remake them)
FUTURE_BLOCKS_KEPT = 2


@dataclass(frozen=True)
class FutureBlock:
    """The ground-truth futures of frames ``lo..lo + n - 1`` of an excerpt: ``xy`` (n, H, 2) world metres,
    ``valid`` (n, H), ``uv`` (n, H, 2) pixels, ``seen`` (n, H) (valid and in the image)."""

    lo: int
    xy: np.ndarray
    valid: np.ndarray
    uv: np.ndarray
    seen: np.ndarray

    def __len__(self) -> int:
        return len(self.xy)


@dataclass(frozen=True)
class FrameOverlay:
    """What is drawn over one camera frame: the future (and goal) in pixels."""

    frame_number: int
    t_ns: int
    future_uv: list[np.ndarray]  # contiguous visible pieces, each (n, 2)
    marks_uv: np.ndarray  # (m, 2) visible horizon marks
    marks_s: np.ndarray  # (m,) their horizons, seconds
    goal_uv: np.ndarray | None  # (2,) when the goal is in view


class LogExcerpt:
    """One log cut to ``[start_s, end_s)`` and prepared for showing: frames, states, futures, labels.

    ``start_s`` / ``end_s`` are seconds from the log's first message (None:
    the log's start / end); ``catalog`` a parquet path or polars DataFrame (the
    rows of this log are taken); ``truth`` True reads ``/sim/truth`` when the
    log has it; ``policy`` a :class:`~mimic_viz.predictions.PolicyData` (the policy's predictions, errors and
    anchors; this log's part in range is :attr:`policy`). Per-frame arrays have length F, the number of camera frames in
    range, and are indexed by ``i`` (0..F-1), the frame's index in the excerpt;
    a frame *number* is the frame's index in the whole log.
    """

    def __init__(
        self,
        log,
        start_s: float | None = None,
        end_s: float | None = None,
        catalog=None,
        truth: bool = True,
        policy=None,
    ):
        self.log = log
        if log.start_ns is None:
            raise MimicError(f"{log.path}: the log has no messages")
        self.log_start_ns = int(log.start_ns)
        if start_s is not None and end_s is not None and end_s <= start_s:
            raise ConfigError(f"--end ({end_s}) must be after --start ({start_s})")
        if start_s is not None and start_s < 0:
            raise ConfigError(f"--start must be >= 0 seconds, got {start_s}")
        t0 = self.log_start_ns
        #: The range, int64 ns on the log's clock: start_ns inclusive, end_ns exclusive.
        self.start_ns = t0 + int(round(start_s * 1e9)) if start_s is not None else t0
        self.end_ns = t0 + int(round(end_s * 1e9)) if end_s is not None else int(log.end_ns) + 1
        if self.start_ns > int(log.end_ns):
            raise ConfigError(f"{log.path}: --start {start_s} s is after the log's end ({log.duration_s:.1f} s)")
        self.catalog_source = catalog
        self.reads_truth = truth
        self.policy_source = policy
        self._future_blocks: dict[int, FutureBlock] = {}  # by first frame, oldest first (see future_of)
        self._truth_blocks: dict[int, tuple] = {}  # by block number, oldest first (see _truth_near)
        #: set by a recording of clips of several logs (:mod:`mimic_viz.rerun.hits`): rows are stamped on its
        #: one timeline at their time plus this, instead of the log's frame and time
        self.clip_shift_ns: int | None = None

    # -- basics ------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.log.name

    @property
    def has_camera(self) -> bool:
        return self.log.has_camera

    @property
    def has_catalog(self) -> bool:
        """Whether a catalog was given (it may hold no rows of this log)."""
        return self.catalog_source is not None

    @property
    def has_truth_topic(self) -> bool:
        """Whether the log has the simulator's truth topic."""
        return has_truth(self.log)

    @cached_property
    def frames(self):
        return self.log.frames

    @cached_property
    def camera(self):
        return self.log.camera

    @cached_property
    def mount(self):
        return self.log.mount

    @cached_property
    def trajectory(self):
        return self.log.trajectory

    @cached_property
    def frame_numbers(self) -> np.ndarray:
        """(F,) int64: the log's camera frame numbers in range."""
        if not self.has_camera:
            return np.zeros(0, np.int64)
        return self.frames.indices_between(self.start_ns, self.end_ns)

    @cached_property
    def frame_t_ns(self) -> np.ndarray:
        """(F,) int64 ns: times of the frames in range."""
        return self.frames.t_ns[self.frame_numbers] if self.has_camera else np.zeros(0, np.int64)

    @cached_property
    def frame_states(self) -> dict[str, np.ndarray]:
        """Ego state at each frame in range: dict of (F,) arrays (see EgoTrajectory.states_at)."""
        return (
            {c: v[self.frame_numbers] for c, v in self.frames.states.items()}
            if self.has_camera
            else self.trajectory.states_at(self.frame_t_ns)
        )

    @cached_property
    def trajectory_rows(self) -> np.ndarray:
        """(N,) int64: indices of the trajectory's samples in range."""
        t = self.trajectory.t_ns
        return np.arange(int(np.searchsorted(t, self.start_ns, "left")), int(np.searchsorted(t, self.end_ns, "left")))

    def frame_number_at(self, t_ns: np.ndarray) -> np.ndarray:
        """The camera frame number shown at each time (the latest at or before it; 0 before the first)."""
        if not self.has_camera or not len(self.frames):
            return np.zeros(len(t_ns), np.int64)
        return np.clip(np.searchsorted(self.frames.t_ns, np.asarray(t_ns, np.int64), "right") - 1, 0, None)

    def seconds_from_start(self, t_ns) -> np.ndarray | float:
        """Seconds since the log's first message."""
        return (np.asarray(t_ns, np.int64) - self.log_start_ns) / 1e9

    # -- labels --------------------------------------------------------------------------
    @cached_property
    def catalog(self):
        """This log's catalog rows in range (polars), or None without a catalog."""
        if self.catalog_source is None:
            return None
        return catalog_rows(self.catalog_source, self.log.path, self.start_ns, self.end_ns)

    @cached_property
    def truth(self):
        """The simulator's truth in range (polars, :func:`mimic_core.io.truth.read_truth`'s columns), or None."""
        if not self.reads_truth:
            return None
        df = read_truth(self.log)
        if df is None:
            return None
        import polars as pl

        return df.filter((pl.col("t_ns") >= self.start_ns) & (pl.col("t_ns") < self.end_ns))

    @cached_property
    def policy(self):
        """This log's predictions, errors and anchors in range (:class:`~mimic_viz.predictions.LogPolicy`), or None."""
        if self.policy_source is None:
            return None
        return self.policy_source.for_log(str(self.log.path), self.start_ns, self.end_ns)

    def truth_pieces(self, seconds: float = 300.0):
        """The truth in range (:attr:`truth`'s rows, in order) as DataFrames of ``seconds`` of log each, read
        one at a time: a pass over an hour's truth without holding it whole (or :attr:`truth`, once read)."""
        if not self.reads_truth or not self.has_truth_topic:
            return
        if "truth" in self.__dict__:
            if self.truth is not None:
                yield self.truth
            return
        import polars as pl

        step = int(seconds * 1e9)
        slack = int(TRUTH_MARGIN_S * 1e9)  # a row's own t_ns may differ a little from its log time
        for lo in range(self.start_ns, self.end_ns, step):
            hi = min(self.end_ns, lo + step)
            df = read_truth(self.log, lo - slack, hi + slack)
            if df is not None:
                df = df.filter((pl.col("t_ns") >= lo) & (pl.col("t_ns") < hi))
                if len(df):
                    yield df

    def _truth_near(self, t_ns: int):
        """The truth rows of the :data:`TRUTH_BLOCK_S` block that holds ``t_ns`` (and a margin either side),
        read for that block only and kept (two blocks), and the range they cover: ``(rows, lo_ns, hi_ns)``."""
        block, margin = int(TRUTH_BLOCK_S * 1e9), int(TRUTH_MARGIN_S * 1e9)
        b = (int(t_ns) - self.log_start_ns) // block
        hit = self._truth_blocks.pop(b, None)
        if hit is None:
            lo = max(self.start_ns, self.log_start_ns + b * block - margin)
            hi = min(self.end_ns, self.log_start_ns + (b + 1) * block + margin)
            df = read_truth(self.log, lo - margin, hi + margin)  # by log time; the rows by their own t_ns
            if df is not None:
                import polars as pl

                df = df.filter((pl.col("t_ns") >= lo) & (pl.col("t_ns") < hi))
            hit = (df, lo, hi)
        self._truth_blocks[b] = hit
        while len(self._truth_blocks) > 2:
            del self._truth_blocks[next(iter(self._truth_blocks))]
        return hit

    def _truth_row_near(self, t_ns: int) -> dict | None:
        if "truth" in self.__dict__:  # read whole already
            return _nearest_row(self.truth, t_ns)
        df, lo, hi = self._truth_near(t_ns)
        row = _nearest_row(df, t_ns)
        if row is None or abs(row["t_ns"] - t_ns) > min(t_ns - lo, hi - t_ns):  # a nearer one may lie outside
            return _nearest_row(self.truth, t_ns)
        return row

    def labels_at(self, t_ns: int) -> dict:
        """Curated and true labels nearest to ``t_ns`` (keys present only where known).

        The truth is read around ``t_ns`` (:data:`TRUTH_BLOCK_S` at a time, not the whole log's: an hour of it
        takes a second to decode); the whole of it only when the nearest row lies outside that block."""
        out: dict = {}
        rows = {"curated": _nearest_row(self.catalog, t_ns)}
        if self.reads_truth and self.has_truth_topic:
            rows["truth"] = self._truth_row_near(int(t_ns))
        for src, row in rows.items():
            if row is not None:
                out[src] = {
                    c: row.get(c)
                    for c in ("behavior", "abnormal", "abnormal_kind", "keep", "weight", "goal_x", "goal_y")
                    if c in row
                }
        return out

    # -- futures and overlays --------------------------------------------------------------
    @cached_property
    def futures_xy(self) -> tuple[np.ndarray, np.ndarray]:
        """Ground-truth future of every frame in range: (F, H, 2) world xy metres and (F, H) valid.

        All at once, about 2.6 kB a frame (190 MB for an hour at 20 Hz); what shows one frame at a time
        takes :meth:`future_of` (its block's), what goes through every frame :meth:`futures_block`."""
        return future_world(self.trajectory, self.frame_t_ns)

    @cached_property
    def futures_uv(self) -> tuple[np.ndarray, np.ndarray]:
        """The futures projected into the camera: (F, H, 2) pixels, (F, H) seen (all at once, as
        :attr:`futures_xy`)."""
        xy, valid = self.futures_xy
        return self._project_futures(xy, valid, slice(None))

    def _project_futures(self, xy: np.ndarray, valid: np.ndarray, rows: slice) -> tuple[np.ndarray, np.ndarray]:
        s = self.frame_states
        ego = world_to_ego_xy(xy, s["x"][rows], s["y"][rows], s["yaw"][rows])
        uv, seen = project_ego_ground(self.camera, self.mount, ego)
        return uv, seen & valid

    def futures_block(self, lo: int, hi: int) -> FutureBlock:
        """The futures of frames ``lo..hi - 1`` in range (not kept): world xy, valid, pixels, seen."""
        rows = slice(int(lo), int(hi))
        xy, valid = future_world(self.trajectory, self.frame_t_ns[rows])
        uv, seen = self._project_futures(xy, valid, rows) if self.has_camera else (np.zeros_like(xy), valid & False)
        return FutureBlock(int(lo), xy, valid, uv, seen)

    def future_of(self, i: int) -> FutureBlock:
        """The block of :data:`FUTURE_BLOCK` frames that holds frame ``i`` (index ``i - block.lo`` in it);
        the last :data:`FUTURE_BLOCKS_KEPT` blocks are kept, so scrubbing a log never holds all of its
        futures."""
        lo = int(i) // FUTURE_BLOCK * FUTURE_BLOCK
        blocks = self._future_blocks
        block = blocks.pop(lo, None)
        if block is None:
            block = self.futures_block(lo, min(lo + FUTURE_BLOCK, len(self.frame_numbers)))
        blocks[lo] = block  # the newest last
        while len(blocks) > FUTURE_BLOCKS_KEPT:
            del blocks[next(iter(blocks))]
        return block

    def overlay(self, i: int) -> FrameOverlay:
        """Overlay of the i-th frame in range (pixels of the future, horizon marks, goal)."""
        block = self.future_of(i)
        j = i - block.lo
        uv, seen = block.uv[j], block.seen[j]
        pieces = [uv[a:b] for a, b in true_runs(seen) if b - a >= 2]
        mark_idx = np.array([int(round(m / FUTURE_STEP_S)) for m in FUTURE_MARKS_S])
        mark_idx = mark_idx[mark_idx < uv.shape[0]]
        ok = seen[mark_idx]
        goal_uv = None
        t = int(self.frame_t_ns[i])
        lab = self.labels_at(t).get("curated", {})
        gx, gy = lab.get("goal_x"), lab.get("goal_y")
        if gx is not None and gy is not None and np.isfinite(gx) and np.isfinite(gy):
            s = self.frame_states
            ego = world_to_ego_xy(np.array([[[gx, gy]]]), s["x"][i : i + 1], s["y"][i : i + 1], s["yaw"][i : i + 1])
            g, gok = project_ego_ground(self.camera, self.mount, ego)
            if gok[0, 0]:
                goal_uv = g[0, 0]
        return FrameOverlay(
            int(self.frame_numbers[i]),
            t,
            pieces,
            uv[mark_idx][ok],
            np.asarray(FUTURE_MARKS_S)[: len(mark_idx)][ok],
            goal_uv,
        )

    def index_of_frame(self, frame_number: int) -> int:
        """Index ``i`` within the excerpt of camera frame ``frame_number`` (ConfigError when outside)."""
        numbers = self.frame_numbers
        j = int(np.searchsorted(numbers, frame_number))
        if j >= len(numbers) or numbers[j] != frame_number:
            raise ConfigError(
                f"{self.log.path}: frame {frame_number} is not in the log's range "
                f"(frames {int(numbers[0]) if len(numbers) else 0}.."
                f"{int(numbers[-1]) if len(numbers) else -1})"
            )
        return j
