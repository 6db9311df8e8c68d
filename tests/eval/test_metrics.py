"""The metrics on a worked example computed by hand, and against the plain-Python reference."""

from __future__ import annotations

import numpy as np
import pytest
from evalfiles import write_pair

from mimic_core.eval import reference
from mimic_core.eval.contract import read_eval_inputs
from mimic_core.eval.metrics import (
    average_precision,
    evaluate,
    first_true_positives,
    mean_average_precision,
    per_sample_table,
    sample_errors,
    step_index,
    summarize,
)

# Every ground truth runs straight ahead, 1 m per step; a mode "dy" is the ground truth shifted sideways by dy,
# so its error is |dy| at every step. GROW is a mode whose error grows 0.4 m per step (0.4, 0.8, ..., 2.0 at 1 s).
GROW = 0.4 * np.arange(1, 41)

WORKED = [
    # A, straight: hits (<= 1 m at 1 s) are modes 0 and 1; the first by score, mode 0, is the TP.
    {"id": "A", "behavior": "straight", "subset": "regular", "modes": [(0.9, 0.5), (0.6, 0.2), (0.3, GROW)]},
    # B, straight: only mode 2 (0.8 m) hits; it is the TP although two modes score higher.
    {"id": "B", "behavior": "straight", "subset": "regular", "modes": [(0.8, 1.5), (0.7, 3.0), (0.5, 0.8)]},
    # C, turn_left, two modes (the others pad): mode 1 is the TP.
    {"id": "C", "behavior": "turn_left", "subset": "regular", "modes": [(0.4, 2.0), (0.35, 0.1)]},
    # D, turn_left: ground truth valid for 0.2-0.6 s only: counts for minADE_1s (over 3 steps), nothing else.
    {"id": "D", "behavior": "turn_left", "subset": "recovery", "valid": 3, "modes": [(0.95, 0.3)]},
    # E, stopped: valid to 4 s: everything but L2_8s; its one mode is exact, a TP.
    {"id": "E", "behavior": "stopped", "subset": "recovery", "valid": 20, "modes": [(0.1, 0.0)]},
]

# By hand, per sample (minADE_1s, minFDE_1s, L2 of the best-scoring mode):
#   A: min(0.5, 0.2, mean(0.4..2.0)=1.2) = 0.2; minFDE min(0.5, 0.2, 2.0) = 0.2; best mode 0 -> L2 0.5
#   B: 0.8; 0.8; best mode 0 -> L2 1.5
#   C: 0.1; 0.1; best mode 0 -> L2 2.0
#   D: 0.3 (steps 1-3); left out of minFDE and L2 (invalid at 1 s and after)
#   E: 0.0; 0.0; L2 0 at 1, 2, 4 s; left out of L2_8s
# all:  minADE_1s = (0.2 + 0.8 + 0.1 + 0.3 + 0) / 5 = 0.28
#       minFDE_1s = (0.2 + 0.8 + 0.1 + 0) / 4 = 0.275
#       L2_1s = L2_2s = L2_4s = (0.5 + 1.5 + 2.0 + 0) / 4 = 1.0;  L2_8s = (0.5 + 1.5 + 2.0) / 3 = 4/3
# AP per class:
#   straight (A, B; 2 positives), pairs by descending score:
#       0.9 TP, 0.8 FP, 0.7 FP, 0.6 FP, 0.5 TP, 0.3 FP
#       (recall, precision): (0.5, 1), (0.5, 1/2), (0.5, 1/3), (0.5, 1/4), (1, 2/5), (1, 2/6)
#       envelope: 1 up to recall 0.5, then 0.4 -> AP = 0.5 * 1 + 0.5 * 0.4 = 0.7
#   turn_left (C only: D has no valid 1 s ground truth; 1 positive):
#       0.4 FP (r 0, p 0), 0.35 TP (r 1, p 0.5) -> AP = 1 * 0.5 = 0.5
#   stopped (E; 1 positive): 0.1 TP (r 1, p 1) -> AP = 1
#   mAP = (0.7 + 0.5 + 1) / 3 = 0.7333...
# regular (A, B, C): minADE (0.2+0.8+0.1)/3, minFDE the same, L2 (0.5+1.5+2)/3 = 4/3, mAP (0.7 + 0.5) / 2 = 0.6
# recovery (D, E): minADE (0.3 + 0) / 2 = 0.15, minFDE 0 (E only), L2_1s 0, L2_8s NaN (no sample), mAP 1 (stopped;
#   turn_left is not present: D takes no part)
EXPECTED = {
    "all": {
        "samples": 5,
        "minADE_1s": 0.28,
        "minFDE_1s": 0.275,
        "mAP": 2.2 / 3,
        "L2_1s": 1.0,
        "L2_2s": 1.0,
        "L2_4s": 1.0,
        "L2_8s": 4 / 3,
    },
    "regular": {
        "samples": 3,
        "minADE_1s": 1.1 / 3,
        "minFDE_1s": 1.1 / 3,
        "mAP": 0.6,
        "L2_1s": 4 / 3,
        "L2_2s": 4 / 3,
        "L2_4s": 4 / 3,
        "L2_8s": 4 / 3,
    },
    "recovery": {
        "samples": 2,
        "minADE_1s": 0.15,
        "minFDE_1s": 0.0,
        "mAP": 1.0,
        "L2_1s": 0.0,
        "L2_2s": 0.0,
        "L2_4s": 0.0,
        "L2_8s": float("nan"),
    },
}


@pytest.fixture(scope="module")
def worked(tmp_path_factory):
    return read_eval_inputs(*write_pair(tmp_path_factory.mktemp("worked"), WORKED))


def _approx(d: dict) -> dict:
    return {k: pytest.approx(v, abs=1e-6, nan_ok=True) for k, v in d.items()}


def test_worked_example_by_hand(worked):
    samples, preds = worked
    got = evaluate(samples, preds)
    assert list(got) == ["regular", "recovery", "all"]
    for subset, want in EXPECTED.items():
        assert got[subset]["final"] == _approx(want), subset


def test_worked_example_true_positives_and_per_class_ap(worked):
    samples, preds = worked
    e = sample_errors(preds.heads["final"], samples.gt, samples.valid)
    # TP slots: A mode 0, B mode 2, C mode 1, D none (invalid at 1 s), E mode 0
    assert e.tp.tolist() == [
        [True, False, False],
        [False, False, True],
        [False, True, False],
        [False, False, False],
        [True, False, False],
    ]
    assert e.eligible.tolist() == [True, True, True, False, True]
    _, aps = mean_average_precision(e.score, e.mask, e.tp, samples.behavior, e.eligible)
    assert aps == _approx({"straight": 0.7, "turn_left": 0.5, "stopped": 1.0})


def test_per_sample_table(worked):
    samples, preds = worked
    t = per_sample_table(samples, preds)
    assert t["sample_id"].to_list() == ["A", "B", "C", "D", "E"]
    assert t["minADE_1s"].to_list() == pytest.approx([0.2, 0.8, 0.1, 0.3, 0.0], abs=1e-6)
    assert t["minFDE_1s"].to_list()[3] is None and t["L2_8s"].to_list()[3:] == [None, None]
    assert t["L2_1s"].to_list()[:3] == pytest.approx([0.5, 1.5, 2.0], abs=1e-6)
    assert t["tp_1s"].to_list() == [True, True, True, None, True]
    assert t["best_mode"].to_list() == [0, 0, 0, 0, 0]
    assert t.columns[:7] == ["sample_id", "log", "t_ns", "frame", "subset", "split", "behavior"]


def test_per_head_metrics_only_where_the_horizon_covers_them(tmp_path):
    specs = [
        # I (1 s): two modes; QF (2 s): one mode; both scored like the final head
        {
            "id": "A",
            "behavior": "straight",
            "modes": [(0.9, 0.5)],
            "heads": {"I": [(0.2, 0.3), (0.8, 1.2)], "QF": [(1.0, 0.6)]},
        },
        {"id": "B", "behavior": "straight", "modes": [(0.9, 0.5)], "heads": {"I": [(0.5, 0.1)], "QF": [(1.0, 2.0)]}},
    ]
    samples, preds = read_eval_inputs(*write_pair(tmp_path, specs))
    got = evaluate(samples, preds, heads=["I", "QF"])["all"]
    assert set(got["I"]) == {"samples", "minADE_1s", "minFDE_1s", "mAP", "L2_1s"}
    assert set(got["QF"]) == {"samples", "minADE_1s", "minFDE_1s", "mAP", "L2_1s", "L2_2s"}
    # I: A min(0.3, 1.2) = 0.3, B 0.1; best-scoring: A mode 1 (1.2), B mode 0 (0.1).
    # TPs: A's best-scoring mode misses, its mode 0 (0.2) hits; B's only mode hits. Straight, 2 positives:
    #   0.8 FP (r 0, p 0), 0.5 TP (r 0.5, p 0.5), 0.2 TP (r 1, p 2/3) -> envelope 2/3 on both steps -> AP 2/3
    assert got["I"] == _approx({"samples": 2, "minADE_1s": 0.2, "minFDE_1s": 0.2, "mAP": 2 / 3, "L2_1s": 0.65})
    # QF: single mode; A hits (0.6), B misses (2.0): 1.0 TP, 1.0 FP tied -> (r 0.5, p 0.5) -> AP 0.25
    assert got["QF"] == _approx(
        {"samples": 2, "minADE_1s": 1.3, "minFDE_1s": 1.3, "mAP": 0.25, "L2_1s": 1.3, "L2_2s": 1.3}
    )


def test_ties_enter_together_whatever_their_order():
    # one positive, a TP and an FP at the same score: one point (recall 1, precision 1/2) -> AP 0.5 either way
    assert average_precision(np.array([0.5, 0.5]), np.array([True, False]), 1) == pytest.approx(0.5)
    assert average_precision(np.array([0.5, 0.5]), np.array([False, True]), 1) == pytest.approx(0.5)
    assert np.isnan(average_precision(np.array([0.5]), np.array([False]), 0))
    assert average_precision(np.zeros(0), np.zeros(0, bool), 3) == 0.0


def test_only_the_first_hit_of_a_sample_is_a_true_positive():
    traj = np.zeros((1, 3, 5, 3), np.float32)
    gt = np.zeros((1, 40, 3), np.float32)
    score = np.array([[0.2, 0.9, 0.5]], np.float32)
    tp = first_true_positives(traj, score, np.ones((1, 3), bool), gt, np.ones((1, 40), bool))
    assert tp.tolist() == [[False, True, False]]  # all three hit; the highest score is the TP
    # a hit at exactly 1 m counts; just beyond does not
    traj[0, :, 4, 1] = [1.0, 1.0 + 1e-4, 1.0 + 1e-4]
    tp = first_true_positives(traj, score, np.ones((1, 3), bool), gt, np.ones((1, 40), bool))
    assert tp.tolist() == [[True, False, False]]


def test_step_index():
    assert [step_index(t) for t in (0.2, 1, 2, 4, 8)] == [0, 4, 9, 19, 39]


def _random_specs(rng, n):
    specs = []
    for i in range(n):
        k = int(rng.integers(1, 7))
        # scores on a coarse grid so that ties within and across samples occur
        modes = [(float(rng.integers(0, 8)) / 8, rng.normal(0, 1.0, 40) * rng.random()) for _ in range(k)]
        specs.append(
            {
                "id": f"r{i}",
                "behavior": str(rng.choice(["straight", "turn_left", "stopped"])),
                "subset": str(rng.choice(["regular", "recovery"])),
                "valid": int(rng.choice([40, 40, 40, 20, 7, 3, 0])),
                "modes": modes,
            }
        )
    return specs


def _reference_samples(samples, modes, sel):
    out = []
    for i in np.flatnonzero(sel):
        m = [
            (float(modes.score[i, k]), modes.traj[i, k].tolist())
            for k in range(modes.mask.shape[1])
            if modes.mask[i, k]
        ]
        out.append(
            {
                "modes": m,
                "gt": samples.gt[i].tolist(),
                "valid": samples.valid[i].tolist(),
                "behavior": samples.behavior[i],
            }
        )
    return out


def test_vectorised_metrics_equal_the_plain_python_reference(tmp_path):
    rng = np.random.default_rng(7)
    samples, preds = read_eval_inputs(*write_pair(tmp_path, _random_specs(rng, 120)))
    modes = preds.heads["final"]
    e = sample_errors(modes, samples.gt, samples.valid)
    for subset in ("regular", "recovery"):
        sel = samples.subset == subset
        want = reference.evaluate(_reference_samples(samples, modes, sel))
        got = summarize(e, samples.behavior, sel)
        assert got == {k: pytest.approx(v, rel=1e-9, abs=1e-9, nan_ok=True) for k, v in want.items()}, subset
