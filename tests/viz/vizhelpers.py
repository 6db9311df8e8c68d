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
    return pl.DataFrame({
        "log": [log_path.name] * len(k), "t_ns": t, "frame": k,
        "behavior": beh, "abnormal": wrong, "abnormal_kind": ["gps_jump" if w else None for w in wrong],
        "keep": ~wrong, "weight": np.where(wrong, 0.0, 1.0),
        # the goal 6 m ahead of the robot along its heading
        "goal_x": st["x"][k] + 6 * np.cos(st["yaw"][k]), "goal_y": st["y"][k] + 6 * np.sin(st["yaw"][k]),
        "v": st["v"][k],
    })
