"""Does the policy stop where the expert stops? A replay of ``mimic collect-online`` drives.

"Why does my policy drive into people?" has two answers that look alike in a
closed-loop table: the policy predicts a stop but the controller follows
another mode (a scoring problem), or it never predicts one (a learning or
input problem). :func:`replay_drives` tells them apart. It steps a policy
through collected drives (:mod:`mimic_core.eval.closed_loop.online`) with the
inputs the driving policy read at each step (its S x S image, the true ego
state, the goal, the camera; the history restarted at each intervention, as
the stream was), and records per step the expert's label beside the policy's
modes: how far each goes in 1 s and 2 s, the best mode's (the one the
controller follows, :func:`~mimic_core.eval.mode_rank.best_mode`) and the
slowest mode's, and the best anchor of each shorter head (I, S, M at 1 s) of
the last decoder layer. It is open loop on the drives' states: the replayed
policy need not be the one that drove.

:func:`summarize_stops` counts, over the steps where the expert's label goes
less than ``stop_m`` in 2 s (it stops or nearly, for someone: the ``yield``
steps), how often the best mode also does, how often any mode does, and the
median 1 s displacement of the label, the best mode and each head. A policy
that learned to yield has its best mode stop there; "any mode but not the
best" points at the scores; "no mode" at what the policy learned from its
inputs.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.eval.mode_rank import best_mode
from mimic_core.expansion.dataset import decode_images

#: a label or mode that goes less than this in 2 s counts as stopping (m)
STOP_M = 0.8
#: plan steps of 0.2 s: index 4 is 1 s ahead, 9 is 2 s ahead
AT_1S, AT_2S = 4, 9
#: the shorter heads whose best anchor's 1 s displacement is recorded (the final modes are head L's)
SHORT_HEADS = ("I", "S", "M")
#: the columns of :func:`replay_drives`' rows
COLUMNS = (
    "route",
    "step",
    "yielding",
    "v",
    "label_1s",
    "label_2s",
    "best_1s",
    "best_2s",
    "slowest_2s",
    "best_score",
    "slowest_score",
    *(f"head_{h}_1s" for h in SHORT_HEADS),
)


def drive_paths(folder: str | os.PathLike, routes: int | None = None) -> list[Path]:
    """The drives of a collect-online folder (``drives/route_NNN.npz``, in route order); ``routes``: the first N."""
    found = sorted((Path(folder) / "drives").glob("route_*.npz"))
    if not found:
        raise ConfigError(
            f"{folder}: no collect-online drives (drives/route_NNN.npz; make them with mimic collect-online)"
        )
    return found if routes is None else found[:routes]


def _dist(traj: np.ndarray, k: int) -> float:
    return float(np.hypot(traj[min(k, len(traj) - 1), 0], traj[min(k, len(traj) - 1), 1]))


def replay_drives(
    source: str | os.PathLike,
    folder: str | os.PathLike,
    *,
    routes: int | None = None,
    only_yielding_routes: bool = True,
    threads: int | None = 1,
    frozen_history: bool = False,
) -> list[dict]:
    """One row (:data:`COLUMNS`) per step of the drives of ``folder`` replayed through the policy of
    ``source`` (a run or checkpoint directory). ``routes``: the first N drives only;
    ``only_yielding_routes``: skip drives without a yielding step (they hold no stop to check).
    Distances in metres from the step's pose; scores the sigmoid probabilities of the final modes.
    ``frozen_history``: every history frame shows the step's own image (times and ego states kept), so the
    policy sees no motion in its images: how much its answers change says how much it reads from them."""
    from mimic_core.eval.closed_loop.policies import CheckpointPolicy

    policy = CheckpointPolicy(source, threads=threads)
    policy.stream.history_images = not frozen_history
    rows: list[dict] = []
    for path in drive_paths(folder, routes):
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
        if only_yielding_routes and not d["yielding"].any():
            continue
        route = int(path.stem.split("_")[-1])
        images = decode_images(d["images_jpeg"], d["images_jpeg_offsets"], where=path)
        segment = None
        for k in range(len(d["t_ns"])):
            if d["segment"][k] != segment:
                policy.reset(None)
                segment = d["segment"][k]
            image = np.ascontiguousarray(images[k].transpose(2, 0, 1))
            trajs, scores = policy.step(image, int(d["t_ns"][k]), d["ego"][k], d["goal"][k], d["camera"])
            out = policy.stream.last_output.last
            b = best_mode(scores)
            moved = np.hypot(trajs[:, AT_2S, 0], trajs[:, AT_2S, 1])
            slow = int(np.argmin(moved))
            label = d["future"][k]
            row: dict[str, bool | int | float | None] = {
                "route": route,
                "step": k,
                "yielding": bool(d["yielding"][k]),
                "v": float(d["ego"][k][0]),
                "label_1s": _dist(label, AT_1S),
                "label_2s": _dist(label, AT_2S),
                "best_1s": _dist(trajs[b], AT_1S),
                "best_2s": _dist(trajs[b], AT_2S),
                "slowest_2s": float(moved[slow]),
                "best_score": float(scores[b]),
                "slowest_score": float(scores[slow]),
            }
            for h in SHORT_HEADS:
                if h in out.scores:
                    a = int(out.scores[h][0].argmax())
                    row[f"head_{h}_1s"] = _dist(out.trajs[h][0, a].cpu().numpy(), AT_1S)
                else:
                    row[f"head_{h}_1s"] = None
            rows.append(row)
    return rows


def _median(values: list[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def summarize_stops(rows: list[dict], stop_m: float = STOP_M) -> dict:
    """Over the steps whose label goes less than ``stop_m`` in 2 s: how many, and of them how many the
    best mode stops on too (``best_stops``), how many some mode does (``any_stops``), the median score of
    the best and of the slowest mode, and median 1 s displacements (label, best mode, each short head);
    the same medians over the other steps for comparison."""
    if not stop_m > 0:
        raise ConfigError(f"stop distance must be > 0 m, got {stop_m!r}")
    stops = [r for r in rows if r["label_2s"] < stop_m]
    others = [r for r in rows if r["label_2s"] >= stop_m]

    def medians(rs: list[dict]) -> dict:
        return {
            "label_1s": _median([r["label_1s"] for r in rs]),
            "best_1s": _median([r["best_1s"] for r in rs]),
            **{f"head_{h}_1s": _median([r[f"head_{h}_1s"] for r in rs]) for h in SHORT_HEADS},
        }

    return {
        "steps": len(rows),
        "yielding_steps": sum(r["yielding"] for r in rows),
        "stop_m": stop_m,
        "stops": len(stops),
        "best_stops": sum(r["best_2s"] < stop_m for r in stops),
        "any_stops": sum(r["slowest_2s"] < stop_m for r in stops),
        "best_score": _median([r["best_score"] for r in stops]),
        "slowest_score": _median([r["slowest_score"] for r in stops]),
        "at_stops": medians(stops),
        "elsewhere": medians(others),
    }


def reading(summary: dict) -> str:
    """One sentence: what the counts say (see the module docstring)."""
    n, best, some = summary["stops"], summary["best_stops"], summary["any_stops"]
    if n == 0:
        return "the expert never stops on these drives: nothing to check"
    if best >= 0.8 * n:
        return "the policy stops where the expert does"
    if some - best >= 0.3 * n:
        return "a stopping mode is often there but scored below another: look at the scores"
    return "the policy rarely predicts a stop where the expert stops: it has not learned when to yield"


__all__ = [
    "AT_1S",
    "AT_2S",
    "COLUMNS",
    "SHORT_HEADS",
    "STOP_M",
    "drive_paths",
    "reading",
    "replay_drives",
    "summarize_stops",
]
