"""Helpers of the viz tests (a module of its own: ``conftest`` is a name every test folder shares)."""

from __future__ import annotations

import warnings

import numpy as np
import polars as pl


def make_catalog(log_path, wrong_from_s: float = 1.0, wrong_to_s: float = 2.0) -> pl.DataFrame:
    """A small catalog of one log: 5 Hz rows with truth labels, except a stretch labelled wrongly
    (``turn_left``, abnormal ``gps_jump``, dropped) so curated-vs-truth disagreement is visible."""
    from mimic_core.io import open_log
    from mimic_core.io.truth import read_truth

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(log_path) as log:
            k = np.arange(0, len(log.frames), 4)
            t = log.frames.t_ns[k]
            st = log.frames.states
            truth = read_truth(log)
            t0 = log.start_ns
    tt = truth["t_ns"].to_numpy()
    j = np.clip(np.searchsorted(tt, t), 0, len(tt) - 1)
    beh = [truth["behavior"][int(i)] for i in j]
    s = (t - t0) / 1e9
    wrong = (s >= wrong_from_s) & (s < wrong_to_s)
    beh = ["turn_left" if w else b for b, w in zip(beh, wrong)]
    return pl.DataFrame(
        {
            "log": [log_path.name] * len(k),
            "t_ns": t,
            "frame": k,
            "behavior": beh,
            "abnormal": wrong,
            "abnormal_kind": ["gps_jump" if w else None for w in wrong],
            "keep": ~wrong,
            "weight": np.where(wrong, 0.0, 1.0),
            # the goal 6 m ahead of the robot along its heading
            "goal_x": st["x"][k] + 6 * np.cos(st["yaw"][k]),
            "goal_y": st["y"][k] + 6 * np.sin(st["yaw"][k]),
            "v": st["v"][k],
        }
    )


# -- a policy's files for a log: hand-made PREDICTIONS / SAMPLES / per-sample errors / anchors ---------------

#: the hand-made final modes: (score, lateral offset from the ground truth in m); the first is the best
FINAL_MODES = ((0.6, 0.3), (0.3, -1.5), (0.1, 2.5))
#: modes per anchor head, anchors per head
HEAD_K, ANCHOR_K = 3, 8


def ego_future(log, t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The recorded future of each time in its ego frame, 40 steps at 5 Hz from 0.2 s: (N, 40, 3), (N, 40) valid."""
    from mimic_core.geometry import SE2

    tr = log.trajectory
    steps = np.arange(1, 41) * 200_000_000
    now = tr.states_at(t_ns)
    ahead = tr.states_at((t_ns[:, None] + steps[None, :]).ravel())
    xy = np.stack([ahead["x"], ahead["y"]], -1).reshape(len(t_ns), 40, 2)
    ego = SE2(now["x"][:, None], now["y"][:, None], now["yaw"][:, None]).inverse().apply(xy)
    psi = ahead["yaw"].reshape(len(t_ns), 40) - now["yaw"][:, None]
    valid = ahead["valid"].reshape(len(t_ns), 40) & ((t_ns[:, None] + steps) <= tr.t_ns[-1])
    gt = np.concatenate([ego, psi[..., None]], -1).astype(np.float32)
    gt[~valid] = np.nan
    return gt, valid


def shifted(gt: np.ndarray, dy) -> np.ndarray:
    """The ground truth (N, T, 3) drifting sideways: ``dy`` (a number or (N,)) metres at 1 s and after,
    growing linearly from 0 before, so its error at 1 s is |dy| and its mean over 0.2 ... 1 s is 0.6 |dy|.
    Steps without a ground truth hold its last known pose."""
    out = gt.copy()
    for i in range(out.shape[0]):
        ok = np.isfinite(out[i, :, 0])
        last = np.zeros(3, np.float32) if not ok.any() else out[i, np.flatnonzero(ok)[-1]]
        out[i, ~ok] = last
    ramp = np.minimum(1.0, np.arange(1, out.shape[1] + 1) / 5.0)
    out[..., 1] += (np.asarray(dy, np.float32).reshape(-1, 1) * ramp).astype(np.float32)
    return out


def anchor_sets(k: int = ANCHOR_K) -> dict[str, np.ndarray]:
    """K straight anchors per head fanning from -35 to +35 degrees at 1.2 m/s: {head: (K, T, 3)} float32."""
    from mimic_core.eval.contract import HEAD_STEPS

    out = {}
    bearings = np.radians(np.linspace(-35, 35, k))
    for head in ("I", "S", "M", "L"):
        t = np.arange(1, HEAD_STEPS[head] + 1) * 0.2
        d = 1.2 * t
        out[head] = np.stack(
            [np.cos(bearings)[:, None] * d, np.sin(bearings)[:, None] * d, np.repeat(bearings[:, None], len(t), 1)], -1
        ).astype(np.float32)
    return out


def write_anchors(path, anchors: dict[str, np.ndarray]):
    """An anchors.safetensors as the policy writes it (heads, counts, metadata)."""
    from safetensors.numpy import save_file

    tensors = {h: np.ascontiguousarray(a, np.float32) for h, a in anchors.items()}
    tensors.update({f"{h}.count": np.full(len(a), 5, np.int64) for h, a in anchors.items()})
    k = len(next(iter(anchors.values())))
    save_file(tensors, str(path), metadata={"format": "mimic-anchors", "horizons": "[5, 10, 20, 40]", "k": str(k)})
    return path


def write_policy_files(
    log_path, out_dir, frames=None, spike: int | None = None, spike_m: float = 2.0, final_scores=None
):
    """PREDICTIONS (final + I, S, M, L, QF), SAMPLES, per-sample errors and anchors for one log.

    ``frames``: the camera frames that are samples (default every 4th, 5 Hz).
    The final modes are the recorded future drifting sideways by
    :data:`FINAL_MODES`' offsets (:func:`shifted`: the best is 0.3 m off at
    1 s); at the sample of index ``spike`` every final mode drifts ``spike_m``
    further (a failure); ``final_scores`` (N, 3) replaces their scores (ties,
    say). Each anchor head has :data:`HEAD_K` such modes, QF one. Returns
    ``(PolicyInputs, sample frame numbers)``.
    """
    from pathlib import Path

    from mimic_core.eval.contract import HEAD_STEPS, prediction_rows, read_eval_inputs, write_predictions, write_samples
    from mimic_core.eval.metrics import write_per_sample
    from mimic_core.io import open_log
    from mimic_viz.predictions import PolicyInputs

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open_log(log_path) as log:
            k = np.arange(0, len(log.frames), 4) if frames is None else np.asarray(frames, np.int64)
            t = log.frames.t_ns[k].astype(np.int64)
            gt, valid = ego_future(log, t)
    n = len(k)
    ids = np.array([f"{Path(log_path).stem}:{int(f)}" for f in k], dtype=object)
    logs = np.array([Path(log_path).name] * n, dtype=object)
    samples = write_samples(
        out_dir / "SAMPLES.parquet",
        {
            "sample_id": ids,
            "log": logs,
            "t_ns": t,
            "frame": k,
            "split": ["test"] * n,
            "subset": ["regular" if i % 3 else "recovery" for i in range(n)],
            "behavior": ["straight"] * n,
            "gt": gt,
            "valid": valid,
        },
        {"catalog_hash": "viz"},
    )
    frames_ = []
    extra = np.zeros(n, np.float32)
    if spike is not None:
        extra[spike] = spike_m
    final = np.stack([shifted(gt, dy + np.sign(dy) * extra) for _, dy in FINAL_MODES], 1)
    scores = np.tile([s for s, _ in FINAL_MODES], (n, 1)) if final_scores is None else final_scores
    frames_.append(prediction_rows("final", ids, logs, t, final, scores))
    for head in ("I", "S", "M", "L"):
        traj = np.stack([shifted(gt, dy)[:, : HEAD_STEPS[head]] for dy in (0.0, 0.8, -0.8)], 1)
        frames_.append(
            prediction_rows(
                head, ids, logs, t, traj, np.tile([0.7, 0.2, 0.1], (n, 1)), anchor=np.tile(np.arange(HEAD_K), (n, 1))
            )
        )
    frames_.append(prediction_rows("QF", ids, logs, t, shifted(gt, 0.1)[:, None, :10], np.ones((n, 1))))
    import polars as pl

    preds = write_predictions(
        out_dir / "PREDICTIONS.parquet", pl.concat(frames_), {"config_hash": "viz", "catalog_hash": "viz"}
    )
    s, p = read_eval_inputs(preds, samples, heads=["final"], max_modes=6)
    errors = write_per_sample(out_dir / "errors.parquet", s, p)
    anchors = write_anchors(out_dir / "anchors.safetensors", anchor_sets())
    return PolicyInputs(preds, samples, errors, anchors), k
