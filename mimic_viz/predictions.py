"""What a policy said about the logs, for the viewers: predictions, per-sample errors, anchors.

:class:`PolicyInputs` names the files (``--predictions``, ``--samples``,
``--per-sample``, ``--anchors``) and checks they go together;
:class:`PolicyData` reads them once, on first use, for every log shown;
:meth:`PolicyData.for_log` cuts out one log's time range as a
:class:`LogPolicy`, which the policy layers (:mod:`mimic_viz.rerun.policy`)
and the failure figures draw. The files' contracts are
:mod:`mimic_core.eval.contract` (PREDICTIONS / SAMPLES),
:mod:`mimic_core.eval.per_sample` and :mod:`mimic_core.eval.anchors_file`.
Nothing here imports Rerun or matplotlib.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from mimic_core.errors import NO_SUCH_FILE, ConfigError
from mimic_core.eval.mode_rank import MODES_SHOWN  # the final modes shown and scored, as in every viewer
from mimic_core.io.discover import naming_log

#: the horizon heads, in horizon order (QF last: it has no anchors)
HORIZON_HEADS = ("I", "S", "M", "L", "QF")


def _paths(value) -> tuple[Path, ...]:
    if value is None:
        return ()
    if isinstance(value, (str, os.PathLike)):
        return (Path(value),)
    return tuple(Path(v) for v in value)


@dataclass(frozen=True)
class PolicyInputs:
    """The policy's files a viewer reads. ``predictions`` needs ``samples`` (and the reverse)."""

    predictions: tuple[Path, ...] = ()
    samples: tuple[Path, ...] = ()
    per_sample: Path | None = None
    anchors: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "predictions", _paths(self.predictions))
        object.__setattr__(self, "samples", _paths(self.samples))
        if self.per_sample is not None:
            object.__setattr__(self, "per_sample", Path(self.per_sample))
        if self.anchors is not None:
            object.__setattr__(self, "anchors", Path(self.anchors))
        if self.predictions and not self.samples:
            raise ConfigError(
                f"{self.predictions[0]}: --predictions needs --samples SAMPLES.parquet "
                f"(the samples the predictions were made for)"
            )
        if self.samples and not self.predictions:
            raise ConfigError(
                f"{self.samples[0]}: --samples is read with --predictions; give the "
                f"PREDICTIONS.parquet made for these samples too"
            )

    @property
    def given(self) -> frozenset[str]:
        """Which inputs are given: a subset of {"predictions", "per_sample", "anchors"}."""
        return frozenset(
            name
            for name, v in (
                ("predictions", self.predictions),
                ("per_sample", self.per_sample),
                ("anchors", self.anchors),
            )
            if v
        )

    def __bool__(self) -> bool:
        return bool(self.given)


def log_matches(logs: np.ndarray, name: str) -> np.ndarray:
    """(N,) bool: which ``log`` values name the log at ``name`` (its path; see
    :func:`~mimic_core.io.discover.naming_log`)."""
    return naming_log(logs, name)


def _take(modes, idx: np.ndarray):
    from mimic_core.eval.contract import HeadModes

    return HeadModes(modes.head, modes.traj[idx], modes.score[idx], modes.mask[idx], modes.mode[idx], modes.anchor[idx])


class PolicyData:
    """The files of a :class:`PolicyInputs`, each read (and checked) on first use, then kept.

    ``samples``: :class:`~mimic_core.eval.contract.Samples`; ``final``: the
    final head's :data:`MODES_SHOWN` highest-scoring modes; ``horizon_heads``:
    every mode of the I, S, M, L, QF heads present; ``errors``: the per-sample
    errors (the ``--per-sample`` file, else computed from the final modes as
    ``mimic eval --per-sample`` would); ``anchors``: {head: (K, T, 3)}.
    """

    def __init__(self, inputs: PolicyInputs):
        self.inputs = inputs
        self._log_masks: dict[tuple[int, str], np.ndarray] = {}  # (table id, log name) -> its rows

    @property
    def has_predictions(self) -> bool:
        return bool(self.inputs.predictions)

    @property
    def has_errors(self) -> bool:
        return self.inputs.per_sample is not None or self.has_predictions

    @property
    def has_anchors(self) -> bool:
        return self.inputs.anchors is not None

    @cached_property
    def samples(self):
        from mimic_core.eval.contract import read_samples

        return read_samples(self.inputs.samples)

    @cached_property
    def final(self):
        from mimic_core.eval.contract import read_predictions

        return read_predictions(self.inputs.predictions, self.samples, heads=["final"], max_modes=MODES_SHOWN).heads[
            "final"
        ]

    @cached_property
    def horizon_head_names(self) -> tuple[str, ...]:
        """The horizon heads the PREDICTIONS files have rows of (a scan of the ``head`` column)."""
        import polars as pl

        from mimic_core.eval.contract import ContractError

        present: set[str] = set()
        for p in self.inputs.predictions:
            if not Path(p).is_file():
                raise ContractError(p, NO_SUCH_FILE if not Path(p).exists() else "is a directory, not a parquet file")
            try:
                present |= set(pl.scan_parquet(p).select(pl.col("head").unique()).collect()["head"].to_list())
            except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
                first = (str(e).strip().splitlines() or [""])[0]
                raise ContractError(p, f"not a PREDICTIONS parquet file ({type(e).__name__}: {first})") from None
        return tuple(h for h in HORIZON_HEADS if h in present)

    @cached_property
    def horizon_heads(self) -> dict:
        from mimic_core.eval.contract import read_predictions

        names = self.horizon_head_names
        if not names:
            return {}
        return dict(read_predictions(self.inputs.predictions, self.samples, heads=list(names)).heads)

    @cached_property
    def errors(self):
        """The per-sample errors (polars, :data:`~mimic_core.eval.metrics.PER_SAMPLE_COLUMNS`), or None."""
        if self.inputs.per_sample is not None:
            from mimic_core.eval.per_sample import read_per_sample

            return read_per_sample(self.inputs.per_sample)
        if not self.has_predictions:
            return None
        from mimic_core.eval.contract import Predictions
        from mimic_core.eval.metrics import per_sample_table

        preds = Predictions(tuple(map(str, self.inputs.predictions)), {"final": self.final})
        return per_sample_table(self.samples, preds)

    @cached_property
    def anchors(self) -> dict | None:
        if self.inputs.anchors is None:
            return None
        from mimic_core.eval.anchors_file import read_anchors

        return read_anchors(self.inputs.anchors)

    def load(self, layers) -> None:
        """Read now what ``layers`` (names) will draw, so a bad file stops before any recording starts."""
        layers = set(layers)
        if self.has_predictions and "modes" in layers:
            _ = self.final
        if self.has_predictions and "heads" in layers:
            _ = self.horizon_heads
        if self.has_errors and "errors" in layers:
            _ = self.errors
        if self.has_anchors and "anchors" in layers:
            _ = self.anchors

    # -- per log -------------------------------------------------------------------------------
    def sample_rows(self, log_name: str, start_ns: int | None = None, end_ns: int | None = None) -> np.ndarray:
        """Indices into :attr:`samples` of one log's samples in [start_ns, end_ns), sorted by time."""
        table = self.samples.table
        t = table["t_ns"].to_numpy()
        sel = self._log_mask(table, log_name).copy()
        if start_ns is not None:
            sel &= t >= start_ns
        if end_ns is not None:
            sel &= t < end_ns
        idx = np.flatnonzero(sel)
        return idx[np.argsort(t[idx], kind="stable")]

    def error_rows(self, log_name: str, start_ns: int | None = None, end_ns: int | None = None):
        """This log's per-sample errors in [start_ns, end_ns), sorted by time (polars), or None."""
        import polars as pl

        df = self.errors
        if df is None:
            return None
        df = df.filter(pl.Series(self._log_mask(df, log_name)))
        if start_ns is not None:
            df = df.filter(pl.col("t_ns") >= start_ns)
        if end_ns is not None:
            df = df.filter(pl.col("t_ns") < end_ns)
        return df.sort("t_ns", maintain_order=True)

    def _log_mask(self, table, log_name: str) -> np.ndarray:
        """(N,) bool over a table with a ``log`` column (SAMPLES or the errors), kept per table and log."""
        key = (id(table), log_name)
        if key not in self._log_masks:
            self._log_masks[key] = log_matches(table["log"].to_numpy(), log_name)
        return self._log_masks[key]

    def has_log(self, log_name: str) -> bool:
        """Whether SAMPLES has a sample of this log (anywhere in it)."""
        return bool(len(self.sample_rows(log_name)))

    def errors_have_log(self, log_name: str) -> bool:
        df = self.error_rows(log_name)
        return df is not None and df.height > 0

    def sample_at_frame(self, log_name: str, frame: int, subset: str | None = None) -> int | None:
        """The row in :attr:`samples` of this log's sample at camera frame ``frame`` (SAMPLES' ``frame``), or
        None; with ``subset`` (``regular``, ``recovery``) the first of that subset if there is one."""
        rows = self.sample_rows(log_name)
        hit = rows[self.samples.table["frame"].to_numpy()[rows] == int(frame)]
        if subset is not None and len(hit):
            preferred = hit[self.samples.subset[hit] == subset]
            hit = preferred if len(preferred) else hit
        return int(hit[0]) if len(hit) else None

    def final_modes_of(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """The final modes of sample ``row`` from the robot: xy (M, 41, 2) ego frame (the origin, then 40
        waypoints) and scores (M,)."""
        f = self.final
        slots = np.flatnonzero(f.mask[row])
        xy = f.traj[row, slots, :, :2].astype(np.float64)
        return np.concatenate([np.zeros((len(slots), 1, 2)), xy], axis=1), f.score[row, slots].astype(np.float64)

    def for_log(self, log_name: str, start_ns: int | None = None, end_ns: int | None = None) -> LogPolicy:
        """One log's :class:`LogPolicy` in [start_ns, end_ns) (nothing is read until asked for)."""
        return LogPolicy(self, log_name, start_ns, end_ns)


class LogPolicy:
    """One log's predictions, errors and anchors within [start_ns, end_ns); S samples sorted by time.

    Each part is cut from the :class:`PolicyData` on first use: ``t_ns`` (S,)
    int64 and ``sample_id`` (S,) str; ``final``: the final modes
    (:class:`~mimic_core.eval.contract.HeadModes`, traj (S, K, 40, 3) in the
    ego frame at ``t_ns``), None without predictions; ``heads``: {head:
    HeadModes} of the horizon heads present; ``errors``: the per-sample errors
    in range (polars, sorted by t_ns), None without them; ``anchors``: {head:
    (K, T, 3)} ego frame, None without them.
    """

    def __init__(self, data: PolicyData, log_name: str, start_ns: int | None, end_ns: int | None):
        self.data = data
        self.log_name = log_name
        self.start_ns = start_ns
        self.end_ns = end_ns

    @cached_property
    def rows(self) -> np.ndarray:
        """(S,) indices of the samples into the SAMPLES read (empty without predictions)."""
        if not self.data.has_predictions:
            return np.zeros(0, np.int64)
        return self.data.sample_rows(self.log_name, self.start_ns, self.end_ns)

    @cached_property
    def t_ns(self) -> np.ndarray:
        if not len(self.rows):
            return np.zeros(0, np.int64)
        return self.data.samples.table["t_ns"].to_numpy()[self.rows].astype(np.int64)

    @cached_property
    def sample_id(self) -> np.ndarray:
        if not len(self.rows):
            return np.zeros(0, object)
        return self.data.samples.sample_id[self.rows]

    @cached_property
    def final(self):
        return _take(self.data.final, self.rows) if self.data.has_predictions else None

    @cached_property
    def heads(self) -> dict:
        return {h: _take(m, self.rows) for h, m in self.data.horizon_heads.items()} if self.data.has_predictions else {}

    @cached_property
    def errors(self):
        return self.data.error_rows(self.log_name, self.start_ns, self.end_ns)

    @property
    def anchors(self) -> dict | None:
        return self.data.anchors


__all__ = ["HORIZON_HEADS", "MODES_SHOWN", "LogPolicy", "PolicyData", "PolicyInputs", "log_matches"]
