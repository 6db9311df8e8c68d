"""Probes of a trained policy on one camera frame: what it does when one of its inputs is changed.

``goal_sweep`` answers "why does my policy not turn?": the frame's real inputs
(history images, ego history, camera vector, built as the training dataset
builds a sample, :mod:`mimic_core.train.data`) with the goal replaced by
synthetic goals, bearings (default -180..180 deg every 15 deg; 0 = straight
ahead, + = left) times distances (default 3, 6, 12 m), and once with the
goal token masked (the model's learned mask embedding, as goal masking in
training shows it; not for the regression baselines, which have none). The
goal vector is ``(d, cos phi, sin phi)`` in the current ego frame (x forward,
y left). For every run it records the final modes (after NMS; (T, 3) x, y,
psi at 5 Hz in the ego frame), their scores, each mode's endpoint bearing
(``atan2(y, x)`` of its last point) and its bearing at
:data:`PATH_BEARING_AT_M` of path length (steadier for modes that stop
early), and the best mode (highest score: the one the closed-loop controller
follows). The summary, per distance: the mean absolute (wrapped) error of the
best mode's bearing against the goal's, and the slope, intercept and
correlation of the best mode's bearing against the goal's over
``|bearing| <= FRONT_DEG``: a policy that uses its goal follows the diagonal
(slope near 1), one that ignores it is flat (slope near 0).

A bearing is ``None`` where the mode moves less than :data:`MIN_TRAVEL_M`
(it has no direction). Everything in the result is plain JSON (lists,
floats, ``None``), so it can be written as is.

How the inputs are built (as :class:`~mimic_core.train.data.PolicyDataset`
builds a regular sample): the T_h history frames are the camera frames
nearest the 5 Hz grid ``t - (T_h - 1) * 0.2 s .. t`` among the frames a
training cache holds (the log's 5 Hz sample grid, the catalog's frames of the
log when a catalog is given, and the probed frame itself); images are resized
to S x S with area averaging; poses are the log's trajectory with the
curation's de-flipped heading. The backbone runs once; every goal is a
decoder pass over the same tokens.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mimic_core.errors import ConfigError, FrameIndexError, MimicError, NoCameraError
from mimic_core.eval.mode_rank import best_mode
from mimic_core.io import open_log
from mimic_core.io.discover import naming_log
from mimic_core.train.frame_cache import _resize, grid_frames, nearest_rows

if TYPE_CHECKING:
    import polars as pl

    from mimic_core.model.build import PolicyNet

PROBE_VERSION = 1
DEFAULT_DISTANCES_M = (3.0, 6.0, 12.0)
DEFAULT_BEARING_STEP_DEG = 15.0
#: the path length (m) at which a mode's steadier bearing is read
PATH_BEARING_AT_M = 2.0
#: the slope and correlation are fitted over goal bearings within this of straight ahead (deg)
FRONT_DEG = 90.0
#: a mode that moves less than this (m) has no bearing
MIN_TRAVEL_M = 0.1
#: best-mode bearings that spread less than this (standard deviation, deg) have no correlation (None)
MIN_SPREAD_DEG = 0.01
#: the reading of a distance's fit: "follows its goal" at slope >= FOLLOWS_SLOPE with correlation >=
#: FOLLOWS_CORR; "ignores its goal" at |slope| < IGNORES_SLOPE; otherwise "partly follows its goal"
FOLLOWS_SLOPE, FOLLOWS_CORR, IGNORES_SLOPE = 0.5, 0.8, 0.2
#: goals decoded per forward pass
CHUNK = 64
#: the oldest history frame may be this much later than its 5 Hz grid time (camera timestamp jitter), ns
HISTORY_SLACK_NS = 10_000_000


class ProbeError(MimicError):
    """A probe cannot run as asked; the message (one line) names the log and frame."""


class ProbeFrameError(ProbeError, FrameIndexError):
    """The probed frame is outside the log's camera stream or has too little history before it."""


# -- goals and bearings ----------------------------------------------------------------------------
def sweep_bearings(step_deg: float = DEFAULT_BEARING_STEP_DEG) -> tuple[float, ...]:
    """Goal bearings -180, -180 + step, ... up to 180 (inclusive where the step divides 360), deg."""
    step = float(step_deg)
    if not (math.isfinite(step) and 0.0 < step <= 180.0):
        raise ConfigError(f"goal sweep: the bearing step must be in (0, 180] degrees, got {step_deg!r}")
    n = int(math.floor(360.0 / step + 1e-9))
    return tuple(round(-180.0 + k * step, 6) for k in range(n + 1))


def goal_vector(distance_m: float, bearing_deg: float) -> np.ndarray:
    """The model's goal input (3,) float32: ``(d, cos phi, sin phi)``, phi the bearing (0 ahead, + left)."""
    phi = math.radians(float(bearing_deg))
    return np.array([float(distance_m), math.cos(phi), math.sin(phi)], np.float32)


def _bearing_deg(x: float, y: float) -> float | None:
    if not (math.isfinite(x) and math.isfinite(y)) or math.hypot(x, y) < MIN_TRAVEL_M:
        return None
    return math.degrees(math.atan2(y, x))


def mode_bearings(traj: np.ndarray, at_m: float = PATH_BEARING_AT_M) -> dict:
    """One mode (T, >=2) ego-frame waypoints -> ``endpoint_bearing_deg`` (of its last point),
    ``bearing_2m_deg`` (of the point ``at_m`` along its path from the robot, or its last point when the
    path is shorter), ``path_length_m``; a bearing is None where the mode moves < :data:`MIN_TRAVEL_M`."""
    xy = np.vstack([[0.0, 0.0], np.asarray(traj, np.float64)[:, :2]])
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(s[-1])
    at = min(float(at_m), total)
    px, py = float(np.interp(at, s, xy[:, 0])), float(np.interp(at, s, xy[:, 1]))
    return {
        "endpoint_bearing_deg": _bearing_deg(float(xy[-1, 0]), float(xy[-1, 1])),
        "bearing_2m_deg": _bearing_deg(px, py) if total >= MIN_TRAVEL_M else None,
        "path_length_m": total,
    }


def _wrap_deg(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


# -- the frame's inputs ------------------------------------------------------------------------------
@dataclass
class FrameInputs:
    """One camera frame's model inputs without a goal (see the module docstring).

    arrays: ``images`` (T_h, 3, S, S) uint8, ``frame_dt`` (T_h,), ``ego`` (T_h, 4), ``camera`` (16,)
    float32; history_frames: the camera frames of the history (oldest first); pose: the current
    (x, y, yaw) in the log's world frame, the ego frame the goal and the modes are in.
    """

    log: str
    frame: int
    t_ns: int
    history_frames: np.ndarray
    arrays: dict[str, np.ndarray]
    pose: tuple[float, float, float]

    def batch(self, goal: npt.ArrayLike) -> dict[str, np.ndarray]:
        """The sample's arrays (no batch axis) with ``goal`` (3,) as the model reads them."""
        return {**self.arrays, "goal": np.asarray(goal, np.float32).reshape(3)}

    def goal_of_world(self, x: float, y: float) -> np.ndarray:
        """A world point (the log's frame) as the goal vector ``(d, cos phi, sin phi)`` from this frame."""
        from mimic_core.train.data import to_ego

        gx, gy, _ = to_ego(np.float64(x), np.float64(y), np.float64(0.0), *self.pose)
        d = float(math.hypot(gx, gy))
        if d < 1e-6:
            return np.array([0.0, 1.0, 0.0], np.float32)
        phi = math.atan2(float(gy), float(gx))
        return np.array([d, math.cos(phi), math.sin(phi)], np.float32)

    def to_world(self, xy: np.ndarray) -> np.ndarray:
        """Ego-frame points (..., 2) of this frame -> the log's world frame (..., 2)."""
        x0, y0, yaw = self.pose
        c, s = math.cos(yaw), math.sin(yaw)
        p = np.asarray(xy, np.float64)
        return np.stack([x0 + c * p[..., 0] - s * p[..., 1], y0 + s * p[..., 0] + c * p[..., 1]], -1)


def _catalog_rows(
    catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame | None, log_name: str | os.PathLike[str]
) -> pl.DataFrame | None:
    """The catalog's rows of the log at path ``log_name`` (polars DataFrame), or None without a catalog."""
    if catalog is None:
        return None
    import polars as pl

    from mimic_core.curation.catalog import scan_catalog

    lf = catalog.lazy() if isinstance(catalog, (pl.DataFrame, pl.LazyFrame)) else scan_catalog(catalog)
    names = lf.collect_schema().names()
    missing = [c for c in ("log", "frame", "t_ns", "goal_d", "goal_cos", "goal_sin") if c not in names]
    if missing:
        where = catalog if isinstance(catalog, (str, os.PathLike)) else "catalog"
        raise ProbeError(f"{where}: not a curation catalog (no column {missing[0]!r})")
    df = lf.collect()
    return df.filter(pl.Series(naming_log(df["log"].to_list(), log_name))).sort("t_ns")


def frame_inputs(
    log_path: str | os.PathLike,
    frame: int,
    *,
    history: int,
    image_size: int,
    hz: float = 5.0,
    catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame | None = None,
    catalog_rows: pl.DataFrame | None = None,
) -> FrameInputs:
    """The model inputs of camera frame ``frame`` of a log (see the module docstring).

    ``catalog``: a catalog (path or DataFrame) whose frames of this log join the frames the history is
    taken from, as in a training cache; ``catalog_rows``: those rows already read. A frame outside the
    log, or with less than ``(history - 1) / hz`` seconds of camera frames before it, raises
    :class:`ProbeFrameError`.
    """
    from mimic_core.train.data import open_log_data, to_ego

    path = Path(log_path)
    frame = int(frame)
    rows = catalog_rows if catalog_rows is not None else _catalog_rows(catalog, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # recovered damage is the reader's to report (mimic info)
        with open_log(path) as log:
            if not log.has_camera or not len(log.frames):
                raise NoCameraError(path, "no camera image topic: nothing to probe")
            n = len(log.frames)
            if not 0 <= frame < n:
                raise ProbeFrameError(f"{path}: frame {frame} out of range (the log has {n} camera frames)")
            frame_t = log.frames.t_ns.astype(np.int64)
            extra = [frame] if rows is None or not rows.height else [frame, *rows["frame"].drop_nulls().to_list()]
            extra = np.asarray([k for k in extra if 0 <= int(k) < n], np.int64)
            table_frames = np.union1d(grid_frames(log, hz), extra).astype(np.int64)
            table = frame_t[table_frames]
            p = int(round(1e9 / hz))
            t_now = int(frame_t[frame])
            oldest = t_now - (history - 1) * p
            if oldest < int(frame_t[0]) - HISTORY_SLACK_NS:
                need = (history - 1) / hz
                first = int(np.searchsorted(frame_t, int(frame_t[0]) + (history - 1) * p - HISTORY_SLACK_NS))
                raise ProbeFrameError(
                    f"{path}: frame {frame} has {(t_now - int(frame_t[0])) / 1e9:.2f} s of "
                    f"history, the policy needs {need:.1f} s (frame {first} or later)"
                )
            grid = t_now + np.arange(-(history - 1), 1, dtype=np.int64) * p
            r = nearest_rows(table, grid)
            r[-1] = int(np.searchsorted(table_frames, frame))  # the current frame itself (it is in the table)
            hist_frames = table_frames[r]
            images = np.stack([_resize(log.frames.image(int(k)), int(image_size)) for k in hist_frames])
        ld = open_log_data(path, int(image_size), None, None, hz)
    now = ld.states(np.array([t_now], np.int64))
    if not bool(now["valid"][0]) or not all(math.isfinite(float(now[k][0])) for k in ("x", "y", "yaw")):
        raise ProbeFrameError(f"{path}: frame {frame} has no odometry pose (outside the trajectory or in a gap)")
    t_fr = frame_t[hist_frames]
    h = ld.states(t_fr)
    x0, y0, yaw0 = float(now["x"][0]), float(now["y"][0]), float(now["yaw"][0])
    hx, hy, _ = to_ego(h["x"], h["y"], h["yaw"], x0, y0, yaw0)
    ego = np.stack([h["v"], h["w"], hx, hy], -1).astype(np.float32)
    ego[-1, 2:] = 0.0
    arrays = {
        "images": np.ascontiguousarray(images.transpose(0, 3, 1, 2)),
        "frame_dt": ((t_fr - t_fr[-1]) / 1e9).astype(np.float32),
        "ego": ego,
        "camera": ld.camera,
    }
    return FrameInputs(str(path), frame, t_now, hist_frames, arrays, (x0, y0, yaw0))


# -- running the policy ------------------------------------------------------------------------------------
def can_mask_goal(policy: PolicyNet) -> bool:
    """Whether the policy has a goal mask embedding (the MIMIC policy; the regression baselines have none)."""
    return hasattr(policy, "context_encoder") and hasattr(policy.context_encoder, "mask_embed")


def run_goals(
    policy: PolicyNet,
    inputs: FrameInputs,
    goals: np.ndarray,
    *,
    masked: npt.ArrayLike | None = None,
    device: str = "cpu",
    chunk: int = CHUNK,
) -> tuple[np.ndarray, np.ndarray]:
    """The policy's final modes on one frame for each goal: trajs (G, M, T, 3), scores (G, M) float64.

    ``goals`` (G, 3); ``masked`` (G,) bool: those runs have the goal token masked (their goal is not
    read). The backbone runs once; each chunk of goals is one decoder pass (last layer only)."""
    import torch

    from mimic_core.model.encoder import goal_index

    goals = np.asarray(goals, np.float32).reshape(-1, 3)
    g = len(goals)
    masked = np.zeros(g, bool) if masked is None else np.asarray(masked, bool).reshape(g)
    if masked.any() and not can_mask_goal(policy):
        raise ProbeError(
            f"{inputs.log}: frame {inputs.frame}: the {policy.config.architecture} policy has no goal mask"
        )
    dev = torch.device(device)
    one = {k: torch.from_numpy(np.ascontiguousarray(v)[None]).to(dev) for k, v in inputs.batch(goals[0]).items()}
    policy.check_batch(one)
    trajs, scores = [], []
    with torch.no_grad():
        images = one["images"]
        if hasattr(policy, "encode_history"):
            coarse, fine = policy.encode_history(images)
        else:  # a regression baseline: coarse frame tokens only (its forward's path)
            b, t = images.shape[:2]
            coarse, fine = policy.frame_encoder(images.reshape(b * t, *images.shape[2:]))[0].reshape(b, t, -1), None
        for a in range(0, g, chunk):
            k = min(chunk, g - a)

            def rep(x, k=k):  # this chunk's k rows of the frame's one row
                return None if x is None else x.expand(k, *x.shape[1:])

            token_mask = None
            if masked[a : a + k].any():
                token_mask = torch.zeros((k, policy.config.context_tokens), dtype=torch.bool, device=dev)
                token_mask[:, goal_index(policy.config)] = torch.from_numpy(masked[a : a + k]).to(dev)
            out = policy.decode(
                rep(coarse),
                rep(fine),
                rep(one["frame_dt"]),
                rep(one["ego"]),
                torch.from_numpy(goals[a : a + k]).to(dev),
                rep(one["camera"]),
                token_mask,
                all_layers=False,
            )
            tr, sc, _ = policy.final_modes(out)  # type: ignore[arg-type]  # out is this policy's own output
            trajs.append(tr.cpu().numpy().astype(np.float64))
            scores.append(sc.cpu().numpy().astype(np.float64))
    return np.concatenate(trajs), np.concatenate(scores)


def _r(v: float | None, nd: int = 3) -> float | None:
    """Rounded for JSON (None where not finite; no negative zero)."""
    return None if v is None or not math.isfinite(v) else round(float(v), nd) + 0.0


def _rounded(a: np.ndarray, nd: int = 3) -> list:
    """An array as nested lists rounded to ``nd`` decimals (None where not finite)."""
    r = np.round(np.asarray(a, np.float64), nd) + 0.0
    if np.isfinite(r).all():
        return r.tolist()
    return np.where(np.isfinite(r), r, None).tolist()


def modes_record(trajs: np.ndarray, scores: np.ndarray) -> dict:
    """One run's final modes (M, T, 3), scores (M,) -> ``{"best", "modes": [...]}`` (JSON-ready)."""
    modes = []
    for k in range(len(scores)):
        b = mode_bearings(trajs[k])
        modes.append(
            {
                "rank": k,
                "score": _r(scores[k], 5),
                "endpoint": [_r(v) for v in trajs[k, -1, :2]],
                "endpoint_bearing_deg": _r(b["endpoint_bearing_deg"]),
                "bearing_2m_deg": _r(b["bearing_2m_deg"]),
                "path_length_m": _r(b["path_length_m"]),
                "traj": _rounded(trajs[k]),
            }
        )
    best = best_mode(scores)
    return {
        "best": best,
        "best_endpoint_bearing_deg": modes[best]["endpoint_bearing_deg"],
        "best_bearing_2m_deg": modes[best]["bearing_2m_deg"],
        "modes": modes,
    }


# -- the summary ----------------------------------------------------------------------------------------
def fit_stats(
    goal_deg: Iterable[float], best_deg: Iterable[float | None], front_deg: float = FRONT_DEG
) -> dict[str, Any]:
    """Best-mode bearings against goal bearings (deg; None where a mode has none) -> ``mae_deg`` (wrapped,
    every bearing), ``mae_front_deg``, and over ``|goal| <= front_deg``: ``slope``, ``intercept_deg``,
    ``corr`` (None where undefined), ``n`` and ``n_front`` (the bearings that count)."""
    pairs = [(float(g), float(b)) for g, b in zip(goal_deg, best_deg) if b is not None]
    err = [abs(_wrap_deg(b - g)) for g, b in pairs]
    front = [(g, b) for g, b in pairs if abs(g) <= front_deg + 1e-9]
    out = {
        "n": len(pairs),
        "n_front": len(front),
        "mae_deg": _r(float(np.mean(err))) if err else None,
        "mae_front_deg": _r(float(np.mean([abs(_wrap_deg(b - g)) for g, b in front]))) if front else None,
        "slope": None,
        "intercept_deg": None,
        "corr": None,
    }
    if len(front) >= 2:
        x, y = np.array(front).T
        if np.ptp(x) > 0:
            slope, icpt = np.polyfit(x, y, 1)
            out["slope"], out["intercept_deg"] = _r(slope, 4), _r(icpt)
            if np.std(y) >= MIN_SPREAD_DEG:  # a flat line's wiggles have no correlation worth reading
                out["corr"] = _r(float(np.corrcoef(x, y)[0, 1]), 4)
    return out


def reading(stats: dict) -> str:
    """What a distance's fit says, in words (thresholds: :data:`FOLLOWS_SLOPE`, :data:`FOLLOWS_CORR`,
    :data:`IGNORES_SLOPE`)."""
    s, c = stats.get("slope"), stats.get("corr")
    if s is None:
        return "no fit (too few moving modes)"
    if s >= FOLLOWS_SLOPE and c is not None and c >= FOLLOWS_CORR:
        return "follows its goal"
    if abs(s) < IGNORES_SLOPE:
        return "ignores its goal"
    return "partly follows its goal"


def summarize(sweep: list[dict], distances_m: Iterable[float], masked: dict | None) -> dict:
    """Per distance the endpoint and 2 m bearing fits and a reading (see :func:`fit_stats`, :func:`reading`)."""
    per = []
    for d in distances_m:
        runs = [r for r in sweep if r["distance_m"] == d]
        goal = [r["bearing_deg"] for r in runs]
        end = fit_stats(goal, [r["best_endpoint_bearing_deg"] for r in runs])
        at2 = fit_stats(goal, [r["best_bearing_2m_deg"] for r in runs])
        per.append({"distance_m": d, "endpoint": end, "at_2m": at2, "reading": reading(end)})
    return {
        "per_distance": per,
        "masked_best_endpoint_bearing_deg": None if masked is None else masked["best_endpoint_bearing_deg"],
        "masked_best_bearing_2m_deg": None if masked is None else masked["best_bearing_2m_deg"],
    }


# -- the probe -------------------------------------------------------------------------------------------
def goal_sweep(
    source: str | os.PathLike,
    log: str | os.PathLike,
    frame: int,
    *,
    bearings_deg: Iterable[float] | None = None,
    distances_m: Iterable[float] | None = None,
    catalog: str | os.PathLike[str] | pl.DataFrame | pl.LazyFrame | None = None,
    device: str = "cpu",
    policy: tuple[PolicyNet, str | os.PathLike[str]] | None = None,
) -> dict:
    """Run the policy of ``source`` (a run or checkpoint folder) on camera frame ``frame`` of ``log`` with a
    sweep of synthetic goals (see the module docstring); returns the JSON-ready result.

    bearings_deg: default -180..180 every :data:`DEFAULT_BEARING_STEP_DEG`; distances_m: default
    :data:`DEFAULT_DISTANCES_M`; catalog: a curation catalog (path or DataFrame): the frame's own
    goal (when the frame is one of its rows) is run too, and its frames join those the history is
    taken from, as in training; policy: an already loaded ``(policy, checkpoint path)`` instead of
    loading ``source``.

    Keys: ``probe``, ``version``, ``log``, ``frame``, ``t_ns``, ``checkpoint``, ``settings``, ``inputs``,
    ``actual_goal`` (None without a catalog row), ``masked`` (None for a policy without a goal mask),
    ``sweep`` (one entry per (distance, bearing), distances outermost: ``distance_m``,
    ``bearing_deg``, ``goal``, ``best``, ``best_endpoint_bearing_deg``, ``best_bearing_2m_deg``,
    ``modes``), ``summary`` (:func:`summarize`).
    """
    bearings = tuple(float(b) for b in (sweep_bearings() if bearings_deg is None else bearings_deg))
    distances = tuple(float(d) for d in (DEFAULT_DISTANCES_M if distances_m is None else distances_m))
    if not bearings or not all(math.isfinite(b) for b in bearings):
        raise ConfigError(f"goal sweep: bearings must be finite degrees, got {list(bearings)!r}")
    if not distances or not all(math.isfinite(d) and d > 0 for d in distances):
        raise ConfigError(f"goal sweep: distances must be positive metres, got {list(distances)!r}")
    if len(set(distances)) != len(distances):
        raise ConfigError(f"goal sweep: distances repeat, got {list(distances)!r}")
    ckpt: str | os.PathLike[str]
    if policy is None:
        from mimic_core.model import load_checkpoint
        from mimic_core.train.predict import resolve_checkpoint

        ckpt = resolve_checkpoint(source)
        net, _anchors, _extra = load_checkpoint(ckpt, map_location=device)
    else:
        net, ckpt = policy
    cfg = net.config
    log_path = Path(log)
    rows = _catalog_rows(catalog, log_path)
    inputs = frame_inputs(log_path, frame, history=int(cfg.history), image_size=int(cfg.image_size), catalog_rows=rows)
    actual: dict[str, Any] | None = None
    if rows is not None and rows.height:
        hit = rows.filter(rows["frame"] == int(frame))
        if hit.height:
            r = hit.row(0, named=True)
            g = np.array([r["goal_d"], r["goal_cos"], r["goal_sin"]], np.float64)
            finite = bool(np.isfinite(g).all())
            if not finite:
                g = np.array([0.0, 1.0, 0.0])  # the dataset's stand-in for a missing goal
            actual = {
                "distance_m": _r(g[0]),
                "bearing_deg": _r(math.degrees(math.atan2(g[2], g[1]))),
                "goal": [_r(v, 6) for v in g],
                "finite": finite,
                "t_ns": int(r["t_ns"]),
                "keep": r.get("keep"),
                "behavior": r.get("behavior"),
            }

    grid = [(d, b) for d in distances for b in bearings]
    goals = [goal_vector(d, b) for d, b in grid]
    has_mask = can_mask_goal(net)
    extra_goals = ([np.array(actual["goal"], np.float32)] if actual else []) + ([goals[0]] if has_mask else [])
    masked = np.array([False] * (len(goals) + (1 if actual else 0)) + ([True] if has_mask else []))
    trajs, scores = run_goals(net, inputs, np.stack(goals + extra_goals), masked=masked, device=device)

    sweep = []
    for j, (d, b) in enumerate(grid):
        sweep.append(
            {
                "distance_m": d,
                "bearing_deg": b,
                "goal": [_r(v, 6) for v in goals[j]],
                **modes_record(trajs[j], scores[j]),
            }
        )
    j = len(grid)
    if actual is not None:
        actual.update(modes_record(trajs[j], scores[j]))
        err = actual["best_endpoint_bearing_deg"]
        actual["best_endpoint_error_deg"] = None if err is None else _r(abs(_wrap_deg(err - actual["bearing_deg"])))
        j += 1
    masked_rec = modes_record(trajs[j], scores[j]) if has_mask else None
    st = inputs.arrays["ego"][-1]
    return {
        "probe": "goal_sweep",
        "version": PROBE_VERSION,
        "log": str(log_path),
        "frame": int(frame),
        "t_ns": inputs.t_ns,
        "checkpoint": str(ckpt),
        "settings": {
            "bearings_deg": list(bearings),
            "distances_m": list(distances),
            "architecture": cfg.architecture,
            "config_hash": cfg.config_hash(),
            "history": int(cfg.history),
            "image_size": int(cfg.image_size),
            "final_modes": int(trajs.shape[1]),
            "future_steps": int(trajs.shape[2]),
            "step_s": 0.2,
            "goal_mask_p": float(getattr(cfg, "goal_mask_p", 0.0)),
            "path_bearing_at_m": PATH_BEARING_AT_M,
            "front_deg": FRONT_DEG,
            "min_travel_m": MIN_TRAVEL_M,
            "device": str(device),
        },
        "inputs": {
            "history_frames": [int(k) for k in inputs.history_frames],
            "frame_dt_s": [_r(v, 4) for v in inputs.arrays["frame_dt"]],
            "speed_mps": _r(float(st[0])),
            "yaw_rate_rps": _r(float(st[1])),
            "catalog_rows": None if rows is None else int(rows.height),
        },
        "actual_goal": actual,
        "masked": masked_rec,
        "sweep": sweep,
        "summary": summarize(sweep, distances, masked_rec),
    }


__all__ = [
    "DEFAULT_BEARING_STEP_DEG",
    "DEFAULT_DISTANCES_M",
    "FRONT_DEG",
    "HISTORY_SLACK_NS",
    "MIN_SPREAD_DEG",
    "MIN_TRAVEL_M",
    "PATH_BEARING_AT_M",
    "PROBE_VERSION",
    "FrameInputs",
    "ProbeError",
    "ProbeFrameError",
    "best_mode",
    "can_mask_goal",
    "fit_stats",
    "frame_inputs",
    "goal_sweep",
    "goal_vector",
    "mode_bearings",
    "modes_record",
    "reading",
    "run_goals",
    "summarize",
    "sweep_bearings",
]
