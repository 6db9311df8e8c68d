"""The PREDICTIONS / SAMPLES file contract: schemas, builders, writers, validated dense readers.

A policy's predictions and the samples they were made for travel as two
parquet files; evaluation, the baselines and the viewers meet only here.

The columns and their dtypes are defined once, by :data:`PREDICTIONS_SCHEMA`
(one row per (sample, head, mode)), :data:`SAMPLES_SCHEMA` (one row per
sample) and :data:`SAMPLES_OPTIONAL_SCHEMA` (SAMPLES columns read when
present: the ego state and goal the analytic baselines need); the builders
(:func:`prediction_rows`, :func:`sample_rows`) make frames with exactly those
dtypes. What each column means is in ``docs/eval.md``, whose column tables
``tests/eval/test_contract_docs.py`` checks against these schemas.

Rules beyond the dtypes: ``head`` is one of :data:`HEADS`, each with its own
trajectory length (:data:`HEAD_STEPS`: I 5, S 10, M 20, L 40, QF 10, final 40
steps); ``anchor`` is -1 exactly for :data:`ANCHORLESS_HEADS` (QF, final) and
>= 0 otherwise; trajectories and ground truth are [x, y, psi] per step, 5 Hz
from 0.2 s, in the ego frame at ``t_ns`` (m, m, rad); ``gt`` and ``valid``
have :data:`GT_STEPS` (40) steps, ``gt`` may be NaN where ``valid`` is False;
``subset`` is one of :data:`SUBSETS`.

File-level parquet metadata (key-value, stored with a ``mimic.`` prefix):
PREDICTIONS needs :data:`PREDICTIONS_METADATA_KEYS` (``config_hash``,
``catalog_hash``), SAMPLES :data:`SAMPLES_METADATA_KEYS` (``catalog_hash``);
optionally where the samples' logs are (:data:`PROVENANCE_KEYS`: ``catalog``,
the catalog's absolute path, and ``log_dirs``, a JSON list of the absolute
folders its logs were found in), which ``mimic predict`` writes and the
baselines and ``mimic eval --per-sample`` copy, so that ``mimic failures``
finds the logs.

Readers return dense numpy arrays aligned to the samples' order, with modes
padded by NaN and a mode mask. Every problem is a :class:`ContractError`
whose one-line message names the file and the first bad row (rows are
counted from 0, in file order).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import polars as pl

from mimic_core.errors import NO_SUCH_FILE, LogError

#: steps (5 Hz, from 0.2 s) of each head's trajectories
HEAD_STEPS: dict[str, int] = {"I": 5, "S": 10, "M": 20, "L": 40, "QF": 10, "final": 40}
HEADS: tuple[str, ...] = tuple(HEAD_STEPS)
#: heads without anchors (their rows carry anchor -1)
ANCHORLESS_HEADS: tuple[str, ...] = ("QF", "final")
GT_STEPS = 40
STEP_S = 0.2
SUBSETS: tuple[str, ...] = ("regular", "recovery")

POSE = pl.Array(pl.Float32, 3)
PREDICTIONS_SCHEMA = pl.Schema(
    {
        "sample_id": pl.String,
        "log": pl.String,
        "t_ns": pl.Int64,
        "head": pl.String,
        "mode": pl.Int32,
        "anchor": pl.Int32,
        "score": pl.Float32,
        "traj": pl.List(POSE),
    }
)
SAMPLES_SCHEMA = pl.Schema(
    {
        "sample_id": pl.String,
        "log": pl.String,
        "t_ns": pl.Int64,
        "frame": pl.Int64,
        "split": pl.String,
        "subset": pl.String,
        "behavior": pl.String,
        "gt": pl.List(POSE),
        "valid": pl.List(pl.Boolean),
    }
)
#: optional SAMPLES columns: ego state and goal at t_ns (what the analytic baselines need)
SAMPLES_OPTIONAL_SCHEMA = pl.Schema(
    {
        "v": pl.Float64,
        "w": pl.Float64,
        "goal_d": pl.Float64,
        "goal_cos": pl.Float64,
        "goal_sin": pl.Float64,
    }
)
PREDICTIONS_METADATA_KEYS = ("config_hash", "catalog_hash")
SAMPLES_METADATA_KEYS = ("catalog_hash",)
#: optional metadata saying where the samples' logs are: the catalog and the folders its logs were found in
PROVENANCE_KEYS = ("catalog", "log_dirs")
_META_PREFIX = "mimic."


class ContractError(LogError):
    """A PREDICTIONS or SAMPLES file (or frame) breaks the contract; the message names the first bad row."""


# ----------------------------------------------------------------------------------------------- dense forms


@dataclass(frozen=True)
class Samples:
    """SAMPLES as arrays, N samples in file order (several files: concatenated in the order given).

    ``table``: the scalar columns (sample_id, log, t_ns, frame, split, subset,
    behavior, and the optional columns present), N rows. ``gt``: (N, 40, 3)
    float32 [x, y, psi] (m, m, rad), ego frame at t_ns. ``valid``: (N, 40) bool.
    """

    paths: tuple[str, ...]
    table: pl.DataFrame
    gt: np.ndarray
    valid: np.ndarray
    metadata: tuple[dict[str, str], ...] = ()

    def __len__(self) -> int:
        return self.table.height

    def column(self, name: str) -> np.ndarray:
        """One scalar column as a numpy array (strings: object array; optional columns: float64, NaN for null)."""
        if name not in self.table.columns:
            where = ", ".join(self.paths) or "<samples>"
            raise ContractError(
                where, f"no column {name!r} (optional columns: {', '.join(SAMPLES_OPTIONAL_SCHEMA.names())})"
            )
        s = self.table[name]
        return s.fill_null(float("nan")).to_numpy() if s.dtype == pl.Float64 else s.to_numpy()

    @property
    def sample_id(self) -> np.ndarray:
        return self.column("sample_id")

    @property
    def subset(self) -> np.ndarray:
        return self.column("subset")

    @property
    def behavior(self) -> np.ndarray:
        return self.column("behavior")


@dataclass(frozen=True)
class HeadModes:
    """One head's modes, aligned to the samples: row i belongs to sample i.

    K is the most modes any sample has for this head; slots are ordered by the
    ``mode`` number. ``traj``: (N, K, T, 3) float32, NaN where ``~mask``;
    ``score``: (N, K) float32, NaN where ``~mask``; ``mask``: (N, K) bool;
    ``mode``, ``anchor``: (N, K) int32, -1 where ``~mask``. T = HEAD_STEPS[head].
    """

    head: str
    traj: np.ndarray
    score: np.ndarray
    mask: np.ndarray
    mode: np.ndarray
    anchor: np.ndarray

    @property
    def steps(self) -> int:
        return self.traj.shape[2]


@dataclass(frozen=True)
class Predictions:
    """PREDICTIONS as arrays: ``heads[name]`` for each head read, aligned to a :class:`Samples`."""

    paths: tuple[str, ...]
    heads: dict[str, HeadModes] = field(default_factory=dict)
    metadata: tuple[dict[str, str], ...] = ()


# ----------------------------------------------------------------------------------------------- building frames


def prediction_rows(
    head: str,
    sample_id: npt.ArrayLike,
    log: npt.ArrayLike,
    t_ns: npt.ArrayLike,
    traj: np.ndarray,
    score: np.ndarray,
    anchor: np.ndarray | None = None,
    mask: np.ndarray | None = None,
) -> pl.DataFrame:
    """PREDICTIONS rows of one head from dense arrays (vectorised).

    ``sample_id``, ``log``, ``t_ns``: (N,); ``traj``: (N, K, T, 3) with T =
    HEAD_STEPS[head]; ``score``: (N, K); ``anchor``: (N, K) int (default -1);
    ``mask``: (N, K) bool, False drops that slot. The mode number is the slot k.
    Returns a frame with PREDICTIONS_SCHEMA (not yet checked: the writers check).
    """
    if head not in HEAD_STEPS:
        raise ContractError("<predictions>", f"unknown head {head!r} (expected {', '.join(HEADS)})")
    traj = np.asarray(traj, np.float32)
    score = np.asarray(score, np.float32)
    if traj.ndim != 4 or traj.shape[3] != 3 or score.shape != traj.shape[:2]:
        raise ContractError(
            "<predictions>",
            f"head {head}: traj must be (N, K, T, 3) and score (N, K), got {traj.shape} and {score.shape}",
        )
    n, k, steps, _ = traj.shape
    if anchor is None:
        anchor = np.full((n, k), -1, np.int32)
    mask = np.ones((n, k), bool) if mask is None else np.asarray(mask, bool)
    si, ki = np.nonzero(mask)
    return _typed_frame(
        {
            "sample_id": np.asarray(sample_id)[si],
            "log": np.asarray(log)[si],
            "t_ns": np.asarray(t_ns)[si],
            "head": [head] * len(si),
            "mode": ki,
            "anchor": np.asarray(anchor)[si, ki],
            "score": score[si, ki],
            "traj": traj[si, ki],
        },
        PREDICTIONS_SCHEMA,
    )


def sample_rows(columns: Mapping[str, Any]) -> pl.DataFrame:
    """SAMPLES rows from columns (vectorised): every column of SAMPLES_SCHEMA and any of SAMPLES_OPTIONAL_SCHEMA.

    Scalar columns: (N,) sequences or arrays; ``gt``: (N, 40, 3) array;
    ``valid``: (N, 40) bool array. Returns a frame with SAMPLES_SCHEMA then
    the optional columns given, in schema order (not yet checked: the writers
    check).
    """
    missing = [c for c in SAMPLES_SCHEMA.names() if c not in columns]
    unknown = [c for c in columns if c not in SAMPLES_SCHEMA and c not in SAMPLES_OPTIONAL_SCHEMA]
    if missing or unknown:
        raise ContractError(
            "<samples>", f"columns: missing {', '.join(missing) or 'none'}, unknown {', '.join(unknown) or 'none'}"
        )
    optional = pl.Schema({k: v for k, v in SAMPLES_OPTIONAL_SCHEMA.items() if k in columns})
    return _typed_frame(columns, pl.Schema({**SAMPLES_SCHEMA, **optional}))


def _typed_frame(columns: Mapping[str, Any], schema: pl.Schema) -> pl.DataFrame:
    """The frame of ``schema``'s columns, each made with its dtype there (the one definition of the dtypes).

    Pose columns (List(Array(Float32, 3))) take (R, T, 3) arrays; other list columns (R, T) arrays.
    """
    out = []
    for name, dtype in schema.items():
        values = columns[name]
        if isinstance(dtype, pl.List):
            pose = dtype == pl.List(POSE)
            arr = np.asarray(values, np.float32 if pose else dtype.inner.to_python())
            if arr.ndim != (3 if pose else 2):
                want = "(R, T, 3)" if pose else "(R, T)"
                raise ContractError("<frame>", f"column {name!r}: expected a {want} array, got shape {arr.shape}")
            out.append(
                _pose_lists(arr, arr.shape[1]).alias(name)
                if pose
                else pl.Series(name, np.ascontiguousarray(arr)).cast(dtype)
            )
        else:
            out.append(pl.Series(name, values, dtype=dtype))
    return pl.DataFrame(out)


def _pose_lists(arr: np.ndarray, steps: int) -> pl.Series:
    """(R, T, 3) -> a List(Array(Float32, 3)) series of R rows."""
    arr = np.ascontiguousarray(arr, np.float32).reshape(-1, steps, 3)
    return pl.Series(arr).cast(pl.List(POSE))


def _to_frame(data: Any, schema: pl.Schema, optional: pl.Schema, where: str) -> pl.DataFrame:
    """A DataFrame, a mapping of columns (arrays allowed: (N, T, 3) poses, (N, T) masks) or rows (dicts)."""
    if isinstance(data, pl.DataFrame):
        return data
    if isinstance(data, Mapping):
        cols = {}
        for name, col in data.items():
            if isinstance(col, np.ndarray) and col.ndim >= 2 and len(col):
                s = pl.Series(name, np.ascontiguousarray(col))
                want = schema.get(name) or optional.get(name)
                cols[name] = s.cast(want) if want is not None else s
            else:
                cols[name] = pl.Series(name, list(col) if isinstance(col, np.ndarray) and col.dtype == object else col)
        return pl.DataFrame(cols)
    if isinstance(data, Sequence):
        rows = list(data)
        if not rows:
            return pl.DataFrame(schema=schema)
        names = list(rows[0])
        cols = {}
        for name in names:
            vals = [r[name] for r in rows]
            if vals and isinstance(vals[0], np.ndarray):
                vals = [v.tolist() for v in vals]
            cols[name] = vals
        return pl.DataFrame(
            cols, schema_overrides={k: v for k, v in {**schema, **optional}.items() if k in cols}, strict=False
        )
    raise ContractError(
        where, f"expected a polars DataFrame, a mapping of columns or a list of rows, got {type(data).__name__}"
    )


# ----------------------------------------------------------------------------------------------- checks


def _first(bad: np.ndarray | pl.Series) -> int | None:
    arr = bad.to_numpy() if isinstance(bad, pl.Series) else bad
    idx = np.flatnonzero(arr)
    return int(idx[0]) if len(idx) else None


def _conform(df: pl.DataFrame, schema: pl.Schema, optional: pl.Schema, where: str, what: str) -> pl.DataFrame:
    """Required columns present, every known column cast to its dtype, no nulls in required columns."""
    missing = [c for c in schema.names() if c not in df.columns]
    if missing:
        raise ContractError(where, f"missing column(s) {', '.join(missing)} ({what} needs {', '.join(schema.names())})")
    casts = []
    for name, dtype in (*schema.items(), *((k, v) for k, v in optional.items() if k in df.columns)):
        got = df.schema[name]
        if got == dtype:
            continue
        if isinstance(got, (pl.List, pl.Array)) and isinstance(dtype, pl.List) and isinstance(dtype.inner, pl.Array):
            _check_pose_width(df, name, where)
        try:
            casts.append(df[name].cast(dtype, strict=True))
        except Exception:  # noqa: BLE001 - polars raises several types on a failed cast
            raise ContractError(where, f"column {name!r} has dtype {got}, expected {dtype}") from None
    if casts:
        df = df.with_columns(casts)
    for name in schema.names():
        row = _first(df[name].is_null())
        if row is not None:
            raise ContractError(where, f"row {row}{_who(df, row)}: {name} is null")
    return df.select(*schema.names(), *(c for c in optional.names() if c in df.columns))


def _check_pose_width(df: pl.DataFrame, name: str, where: str) -> None:
    """A list-of-lists pose column: every pose must have exactly 3 numbers."""
    inner = df.schema[name].inner
    if isinstance(inner, (pl.List, pl.Array)):
        lens = df[name].list.eval(pl.element().list.len() if isinstance(inner, pl.List) else pl.element().arr.len())
        row = _first(lens.list.eval(pl.element() != 3).list.any().fill_null(False))
        if row is not None:
            raise ContractError(where, f"row {row}{_who(df, row)}: {name} has a pose that is not [x, y, psi]")


def _who(df: pl.DataFrame, row: int) -> str:
    """' (sample_id 'x', head 'I', mode 2)' for a row, with what the frame has."""
    parts = []
    for name in ("sample_id", "head", "mode"):
        if name in df.columns:
            v = df[name][row]
            if v is not None:
                parts.append(f"{name} {v!r}" if isinstance(v, str) else f"{name} {v}")
    return f" ({', '.join(parts)})" if parts else ""


def _flat_poses(series: pl.Series) -> tuple[np.ndarray, np.ndarray]:
    """A List(Array(Float32, 3)) column -> ((P, 3) float32 poses of all rows in order, (R,) int64 lengths).

    Every row must have at least one pose (the length checks come first).
    """
    lens = series.list.len().to_numpy().astype(np.int64)
    flat = series.list.explode().to_numpy()
    return np.asarray(flat, np.float32).reshape(-1, 3), lens


def _first_nonfinite_row(flat: np.ndarray, lens: np.ndarray) -> int | None:
    """The first row with a NaN or infinite pose value, or None (one float64 sum when all are finite)."""
    if flat.size == 0 or np.isfinite(flat.sum(dtype=np.float64)):
        return None
    bad_pose = int(np.argmin(np.isfinite(flat).all(axis=1)))
    return int(np.searchsorted(np.cumsum(lens), bad_pose, side="right"))


def _check_prediction_columns(df: pl.DataFrame, where: str) -> pl.DataFrame:
    """The row-wise checks that need no pose values: dtypes, nulls, heads, anchors, lengths, scores."""
    df = _conform(df, PREDICTIONS_SCHEMA, pl.Schema(), where, "PREDICTIONS")
    row = _first(~df["head"].is_in(HEADS))
    if row is not None:
        raise ContractError(
            where, f"row {row}{_who(df, row)}: unknown head {df['head'][row]!r} (expected {', '.join(HEADS)})"
        )
    anchorless = df["head"].is_in(ANCHORLESS_HEADS)
    row = _first((anchorless & (df["anchor"] != -1)) | (~anchorless & (df["anchor"] < 0)))
    if row is not None:
        raise ContractError(
            where,
            f"row {row}{_who(df, row)}: anchor {df['anchor'][row]} (QF and final rows "
            f"carry -1, the anchor heads an anchor index >= 0)",
        )
    want = df["head"].replace_strict(HEAD_STEPS, return_dtype=pl.UInt32)
    got = df["traj"].list.len()
    row = _first(got != want)
    if row is not None:
        raise ContractError(
            where, f"row {row}{_who(df, row)}: traj has {got[row]} steps, head {df['head'][row]} has {want[row]}"
        )
    row = _first(~np.isfinite(df["score"].to_numpy()))
    if row is not None:
        raise ContractError(where, f"row {row}{_who(df, row)}: score is {df['score'][row]}")
    return df


def check_predictions(df: pl.DataFrame, where: str = "<predictions>") -> pl.DataFrame:
    """Check one PREDICTIONS frame on its own (no SAMPLES needed); return it cast to PREDICTIONS_SCHEMA.

    Checked, in this order: columns and dtypes; nulls; head names; anchors (-1
    exactly for QF/final, >= 0 otherwise); trajectory length of the head;
    non-finite scores; NaN or infinite trajectory values; repeated (sample_id,
    head, mode). The first failure raises :class:`ContractError` naming
    ``where`` and the row.
    """
    df = _check_prediction_columns(df, where)
    row = _first_nonfinite_row(*_flat_poses(df["traj"]))
    if row is not None:
        raise ContractError(where, f"row {row}{_who(df, row)}: traj has NaN or infinite values")
    row = _first(~df.select(pl.struct("sample_id", "head", "mode").is_first_distinct()).to_series())
    if row is not None:
        raise ContractError(where, f"row {row}{_who(df, row)}: repeats an earlier row's (sample_id, head, mode)")
    return df


def check_samples(df: pl.DataFrame, where: str = "<samples>") -> pl.DataFrame:
    """Check one SAMPLES frame; return it cast to SAMPLES_SCHEMA plus the optional columns present.

    Checked, in this order: columns and dtypes; nulls; subset names; gt and
    valid lengths (40); NaN or infinite gt at a valid step; repeated sample ids.
    """
    return _checked_samples(df, where)[0]


def _checked_samples(df: pl.DataFrame, where: str) -> tuple[pl.DataFrame, np.ndarray, np.ndarray]:
    """:func:`check_samples`, also returning the dense gt (N, 40, 3) and valid (N, 40) it checked."""
    df = _conform(df, SAMPLES_SCHEMA, SAMPLES_OPTIONAL_SCHEMA, where, "SAMPLES")
    row = _first(~df["subset"].is_in(SUBSETS))
    if row is not None:
        raise ContractError(
            where, f"row {row}{_who(df, row)}: unknown subset {df['subset'][row]!r} (expected {', '.join(SUBSETS)})"
        )
    for name in ("gt", "valid"):
        got = df[name].list.len()
        row = _first(got != GT_STEPS)
        if row is not None:
            raise ContractError(where, f"row {row}{_who(df, row)}: {name} has {got[row]} steps, expected {GT_STEPS}")
    row = _first(df["valid"].list.eval(pl.element().is_null()).list.any())
    if row is not None:
        raise ContractError(where, f"row {row}{_who(df, row)}: valid has a null step")
    n = df.height
    gt = _flat_poses(df["gt"])[0].reshape(n, GT_STEPS, 3)
    valid = df["valid"].list.explode().to_numpy().astype(bool).reshape(n, GT_STEPS)
    row = _first((~np.isfinite(gt).all(axis=2) & valid).any(axis=1))
    if row is not None:
        raise ContractError(where, f"row {row}{_who(df, row)}: gt has NaN or infinite values at a valid step")
    row = _first(~df["sample_id"].is_first_distinct())
    if row is not None:
        raise ContractError(where, f"row {row}{_who(df, row)}: repeats an earlier row's sample_id")
    return df, gt, valid


# ----------------------------------------------------------------------------------------------- writing


def _write(
    path: str | os.PathLike, df: pl.DataFrame, metadata: Mapping[str, str], required: Sequence[str], kind: str
) -> Path:
    out = Path(path)
    missing = [k for k in required if not metadata.get(k)]
    if missing:
        raise ContractError(out, f"metadata needs {', '.join(required)} (missing {', '.join(missing)})")
    bad = [k for k, v in metadata.items() if not isinstance(v, str)]
    if bad:
        raise ContractError(out, f"metadata values must be strings ({', '.join(bad)} is not)")
    return write_parquet_atomic(out, df, {**metadata, "contract": f"{kind}/1"})


def write_parquet_atomic(path: str | os.PathLike, df: pl.DataFrame, metadata: Mapping[str, str] | None = None) -> Path:
    """Write ``df`` to ``path`` through a temporary file and a rename; metadata keys get the ``mimic.`` prefix."""
    from mimic_core.io.atomic import atomic_write

    out = Path(path)
    meta = {f"{_META_PREFIX}{k}": v for k, v in (metadata or {}).items()}
    with atomic_write(out) as tmp:
        df.write_parquet(tmp, compression="lz4", metadata=meta or None)
    return out


def write_predictions(path: str | os.PathLike, data: Any, metadata: Mapping[str, str]) -> Path:
    """Check and write PREDICTIONS.parquet atomically; return its path.

    ``data``: a polars DataFrame, a mapping of columns, or a list of row dicts
    (``traj`` as (T, 3) arrays or nested lists); :func:`prediction_rows` builds
    one head's rows from dense arrays. ``metadata`` must hold ``config_hash``
    and ``catalog_hash`` (strings); other string keys are kept too.
    """
    df = check_predictions(_to_frame(data, PREDICTIONS_SCHEMA, pl.Schema(), str(path)), str(path))
    return _write(path, df, metadata, PREDICTIONS_METADATA_KEYS, "predictions")


def write_samples(path: str | os.PathLike, data: Any, metadata: Mapping[str, str]) -> Path:
    """Check and write SAMPLES.parquet atomically; return its path.

    ``data`` as for :func:`write_predictions`; ``gt`` may be a (N, 40, 3)
    array and ``valid`` a (N, 40) bool array. The optional columns (``v``,
    ``w``, ``goal_d``, ``goal_cos``, ``goal_sin``) are kept when given, other
    extra columns are dropped. ``metadata`` must hold ``catalog_hash``.
    """
    df = check_samples(_to_frame(data, SAMPLES_SCHEMA, SAMPLES_OPTIONAL_SCHEMA, str(path)), str(path))
    return _write(path, df, metadata, SAMPLES_METADATA_KEYS, "samples")


# ----------------------------------------------------------------------------------------------- reading


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The contract's file-level metadata (``config_hash``, ``catalog_hash``, ...), without the prefix."""
    p = _existing(path)
    try:
        raw = pl.read_parquet_metadata(p)
    except Exception as e:  # noqa: BLE001
        raise ContractError(p, f"not a parquet file ({type(e).__name__}: {_first_line(e)})") from None
    return {k[len(_META_PREFIX) :]: v for k, v in raw.items() if k.startswith(_META_PREFIX)}


def provenance_metadata(catalog: str | os.PathLike, log_files: Sequence[str | os.PathLike]) -> dict[str, str]:
    """The :data:`PROVENANCE_KEYS` metadata of files made from ``catalog`` and its logs ``log_files``
    (absolute paths; the folders sorted, each once)."""
    dirs = sorted({str(Path(f).resolve().parent) for f in log_files})
    return {"catalog": str(Path(catalog).resolve()), "log_dirs": json.dumps(dirs)}


def copied_provenance(metadata: Sequence[Mapping[str, str]]) -> dict[str, str]:
    """The :data:`PROVENANCE_KEYS` of the first of ``metadata`` (files' metadata, in order) that has them."""
    for meta in metadata:
        if any(meta.get(k) for k in PROVENANCE_KEYS):
            return {k: meta[k] for k in PROVENANCE_KEYS if meta.get(k)}
    return {}


def log_dirs_of(metadata: Mapping[str, str]) -> list[Path]:
    """The folders a file's metadata says its logs are in: ``log_dirs``, then the catalog's folder (where
    ``mimic predict`` looks by default); [] when it says neither (or ``log_dirs`` is not a JSON list)."""
    dirs: list[Path] = []
    try:
        listed = json.loads(metadata.get("log_dirs") or "[]")
    except ValueError:
        listed = []
    if isinstance(listed, list):
        dirs += [Path(d) for d in listed if isinstance(d, str) and d]
    if metadata.get("catalog"):
        dirs.append(Path(metadata["catalog"]).parent)
    return list(dict.fromkeys(dirs))


def _first_line(e: Exception) -> str:
    return (str(e).strip().splitlines() or [""])[0]


def _existing(path: str | os.PathLike) -> Path:
    p = Path(path)
    if not p.exists():
        raise ContractError(p, NO_SUCH_FILE)
    if p.is_dir():
        raise ContractError(p, "is a directory, not a parquet file")
    return p


def _scan(path: str | os.PathLike) -> tuple[Path, pl.LazyFrame]:
    p = _existing(path)
    try:
        lf = pl.scan_parquet(p)
        lf.collect_schema()
    except Exception as e:  # noqa: BLE001 - polars raises several types on a bad file
        raise ContractError(p, f"not a parquet file ({type(e).__name__}: {_first_line(e)})") from None
    return p, lf


def _as_paths(paths) -> list[str | os.PathLike]:
    return [paths] if isinstance(paths, (str, os.PathLike)) else list(paths)


def read_samples(paths: str | os.PathLike | Sequence[str | os.PathLike]) -> Samples:
    """Read and check SAMPLES file(s) (several: concatenated; sample ids unique across them)."""
    frames, gts, valids, metas, names = [], [], [], [], []
    for path in _as_paths(paths):
        p, lf = _scan(path)
        df, gt, valid = _checked_samples(lf.collect(), str(p))
        frames.append(df.drop("gt", "valid"))
        gts.append(gt)
        valids.append(valid)
        metas.append(read_metadata(p))
        names.append(str(p))
    if not frames:
        raise ContractError("<samples>", "no SAMPLES file given")
    scalars = [c for c in SAMPLES_SCHEMA.names() if c not in ("gt", "valid")]
    optional = [c for c in SAMPLES_OPTIONAL_SCHEMA.names() if all(c in f.columns for f in frames)]
    table = (
        pl.concat([f.select(*scalars, *optional) for f in frames])
        if len(frames) > 1
        else frames[0].select(*scalars, *optional)
    )
    dup = _first(~table["sample_id"].is_first_distinct())
    if dup is not None:
        fi, row = _locate(dup, [f.height for f in frames])
        raise ContractError(
            names[fi],
            f"row {row} (sample_id {table['sample_id'][dup]!r}): sample_id is also in an earlier SAMPLES file",
        )
    gt = np.concatenate(gts) if len(gts) > 1 else gts[0]
    valid = np.concatenate(valids) if len(valids) > 1 else valids[0]
    return Samples(tuple(names), table, gt, valid, tuple(metas))


def _locate(i: int, heights: list[int]) -> tuple[int, int]:
    """Global row -> (file index, row in that file)."""
    ends = np.cumsum(heights)
    fi = int(np.searchsorted(ends, i, side="right"))
    return fi, i - (int(ends[fi - 1]) if fi else 0)


@dataclass
class _Rows:
    """The predictions read so far, one entry per row: the frame and where each row came from."""

    df: pl.DataFrame
    sidx: np.ndarray  # (R,) int64, the sample's index in Samples
    row: np.ndarray  # (R,) int64, the row in its file
    file: np.ndarray  # (R,) int64, the file's index
    names: list[str]

    def where(self, i: int) -> tuple[str, str]:
        """(file, 'row r (sample_id ..., head ..., mode ...)') of row i."""
        return self.names[int(self.file[i])], f"row {int(self.row[i])}{_who(self.df, i)}"


def read_predictions(
    paths: str | os.PathLike | Sequence[str | os.PathLike],
    samples: Samples,
    heads: Sequence[str] | None = None,
    max_modes: int | None = None,
) -> Predictions:
    """Read and check PREDICTIONS file(s) against ``samples``; dense arrays per head.

    ``heads``: the heads to read (default: all present); rows of other heads
    are not checked beyond the columns. ``max_modes``: keep each (sample,
    head)'s highest-scoring modes only (ties: lower mode number first).

    Beyond :func:`check_predictions`: every sample_id must be in SAMPLES, with
    the same log and t_ns; every head read must have a row for every sample;
    the catalog hashes of the files must agree where both are known. The
    arrays may be read-only views of the file's data.
    """
    if heads is not None:
        unknown = [h for h in heads if h not in HEAD_STEPS]
        if unknown:
            raise ContractError("<predictions>", f"unknown head(s) {', '.join(unknown)} (expected {', '.join(HEADS)})")
    key = samples.table.select("sample_id", "log", "t_ns").with_row_index("_sidx")
    frames, sidxs, rowss, metas, names = [], [], [], [], []
    for path in _as_paths(paths):
        p, lf = _scan(path)
        cols = lf.collect_schema().names()
        missing = [c for c in PREDICTIONS_SCHEMA.names() if c not in cols]
        if missing:
            raise ContractError(
                p, f"missing column(s) {', '.join(missing)} (PREDICTIONS needs {', '.join(PREDICTIONS_SCHEMA.names())})"
            )
        lf = lf.with_row_index("_row")
        if heads is not None:
            lf = lf.filter(pl.col("head").cast(pl.String).is_in(list(heads)))
        df = lf.collect()
        rows = df["_row"].to_numpy().astype(np.int64)
        df = _check_prediction_columns(df.drop("_row"), str(p))
        meta = read_metadata(p)
        _check_catalog(p, meta, samples)
        sidxs.append(_sample_index(df, rows, key, p, samples))
        frames.append(df)
        rowss.append(rows)
        metas.append(meta)
        names.append(str(p))
    if not frames:
        raise ContractError("<predictions>", "no PREDICTIONS file given")
    rows = _Rows(
        pl.concat(frames) if len(frames) > 1 else frames[0],
        np.concatenate(sidxs),
        np.concatenate(rowss),
        np.repeat(np.arange(len(frames)), [f.height for f in frames]),
        names,
    )
    flat, lens = _flat_poses(rows.df["traj"])
    bad = _first_nonfinite_row(flat, lens)
    if bad is not None:
        f, r = rows.where(bad)
        raise ContractError(f, f"{r}: traj has NaN or infinite values")
    head_code = rows.df["head"].replace_strict({h: i for i, h in enumerate(HEADS)}, return_dtype=pl.Int8).to_numpy()
    mode = rows.df["mode"].to_numpy().astype(np.int64)
    _check_repeats(rows, head_code, mode)
    starts = np.cumsum(lens) - lens
    present = [h for i, h in enumerate(HEADS) if (head_code == i).any()]
    if heads is not None:
        absent = [h for h in heads if h not in present]
        if absent:
            raise ContractError(", ".join(names), f"no rows of head(s) {', '.join(absent)}")
    score = rows.df["score"].to_numpy()
    anchor = rows.df["anchor"].to_numpy()
    out = {}
    for h in present if heads is None else list(heads):
        sel = np.flatnonzero(head_code == HEADS.index(h))
        out[h] = _pack_head(
            h, rows.sidx[sel], mode[sel], score[sel], anchor[sel], starts[sel], flat, samples, max_modes, names
        )
    return Predictions(tuple(names), out, tuple(metas))


def _check_catalog(p: Path, meta: dict[str, str], samples: Samples) -> None:
    mine = meta.get("catalog_hash")
    for sp, sm in zip(samples.paths, samples.metadata):
        theirs = sm.get("catalog_hash")
        if mine and theirs and "unknown" not in (mine, theirs) and mine != theirs:
            raise ContractError(
                p, f"catalog hash {mine} differs from {sp}'s {theirs} (predictions for another dataset?)"
            )


def _sample_index(df: pl.DataFrame, rows: np.ndarray, key: pl.DataFrame, p: Path, samples: Samples) -> np.ndarray:
    """(R,) int64: each row's sample in ``samples``; the row's log and t_ns must be the sample's."""
    j = df.select("sample_id", "log", "t_ns").join(
        key, on="sample_id", how="left", suffix="_samples", maintain_order="left"
    )
    row = _first(j["_sidx"].is_null())
    if row is not None:
        raise ContractError(
            p, f"row {rows[row]}{_who(df, row)}: sample_id is not in SAMPLES ({', '.join(samples.paths)})"
        )
    row = _first((j["log"] != j["log_samples"]) | (j["t_ns"] != j["t_ns_samples"]))
    if row is not None:
        raise ContractError(
            p,
            f"row {rows[row]}{_who(df, row)}: log {j['log'][row]!r} / t_ns {j['t_ns'][row]} "
            f"differ from SAMPLES's {j['log_samples'][row]!r} / {j['t_ns_samples'][row]}",
        )
    return j["_sidx"].to_numpy().astype(np.int64)


def _check_repeats(rows: _Rows, head_code: np.ndarray, mode: np.ndarray) -> None:
    """No (sample, head, mode) twice, within a file or across files; names the first repeating row."""
    order = np.lexsort((np.arange(len(mode)), mode, head_code, rows.sidx))
    s, h, m = rows.sidx[order], head_code[order], mode[order]
    again = (s[1:] == s[:-1]) & (h[1:] == h[:-1]) & (m[1:] == m[:-1])
    if again.any():
        i = int(order[1:][again].min())  # the earliest row (in file order) that repeats an earlier one
        f, r = rows.where(i)
        raise ContractError(f, f"{r}: repeats an earlier row's (sample_id, head, mode)")


def _pack_head(
    head: str,
    sidx: np.ndarray,
    mode: np.ndarray,
    score: np.ndarray,
    anchor: np.ndarray,
    starts: np.ndarray,
    flat: np.ndarray,
    samples: Samples,
    max_modes: int | None,
    names: list[str],
) -> HeadModes:
    """One head's rows -> (N, K, ...) arrays, slots in mode order.

    ``sidx``, ``mode``, ``score``, ``anchor``, ``starts`` (first pose of the
    row in ``flat``): (R,) per row of the head; ``flat``: (P, 3) all poses.
    """
    n, steps = len(samples), HEAD_STEPS[head]
    count = np.bincount(sidx, minlength=n)
    miss = _first(count == 0)
    if miss is not None:
        raise ContractError(
            ", ".join(names),
            f"head {head} has no row for sample_id {samples.table['sample_id'][miss]!r} (SAMPLES row {miss})",
        )
    if max_modes is not None and count.max() > max_modes:
        # rank within the sample by score (descending; ties: lower mode first); keep the first max_modes
        order = np.lexsort((mode, -score.astype(np.float64), sidx))
        keep = np.sort(order[_slots(sidx[order]) < max_modes])
        sidx, mode, score, anchor, starts = sidx[keep], mode[keep], score[keep], anchor[keep], starts[keep]
        count = np.minimum(count, max_modes)
    order = np.lexsort((mode, sidx))
    s_sorted, first = sidx[order], starts[order]
    k = int(count.max())
    if (count == k).all():
        # every sample has k modes: the sorted rows are the (N, K) grid itself
        if np.array_equal(first, first[0] + steps * np.arange(len(first))):
            traj = flat[first[0] : first[0] + len(first) * steps].reshape(n, k, steps, 3)  # a view, no copy
        else:
            traj = flat[(first[:, None] + np.arange(steps)).ravel()].reshape(n, k, steps, 3)
        return HeadModes(
            head,
            traj,
            score[order].reshape(n, k).astype(np.float32),
            np.ones((n, k), bool),
            mode[order].reshape(n, k).astype(np.int32),
            anchor[order].reshape(n, k).astype(np.int32),
        )
    slot = _slots(s_sorted)
    traj = np.full((n, k, steps, 3), np.nan, np.float32)
    traj[s_sorted, slot] = flat[(first[:, None] + np.arange(steps)).ravel()].reshape(-1, steps, 3)
    out_score = np.full((n, k), np.nan, np.float32)
    out_score[s_sorted, slot] = score[order]
    mask = np.zeros((n, k), bool)
    mask[s_sorted, slot] = True
    out_mode = np.full((n, k), -1, np.int32)
    out_mode[s_sorted, slot] = mode[order]
    out_anchor = np.full((n, k), -1, np.int32)
    out_anchor[s_sorted, slot] = anchor[order]
    return HeadModes(head, traj, out_score, mask, out_mode, out_anchor)


def _slots(sorted_group: np.ndarray) -> np.ndarray:
    """Position of each element within its run of equal values (the input sorted by group)."""
    m = len(sorted_group)
    if m == 0:
        return np.zeros(0, np.int64)
    starts = np.r_[0, np.flatnonzero(np.diff(sorted_group)) + 1]
    counts = np.diff(np.r_[starts, m])
    return np.arange(m) - np.repeat(starts, counts)


def read_eval_inputs(
    predictions: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    samples: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
    heads: Sequence[str] | None = None,
    max_modes: int | None = None,
) -> tuple[Samples, Predictions]:
    """:func:`read_samples` then :func:`read_predictions` (paths, or lists of paths)."""
    s = read_samples(samples)
    return s, read_predictions(predictions, s, heads=heads, max_modes=max_modes)
