"""Greedy NMS on endpoints: suppression, fill-up to a fixed count, and final modes from head L."""

import torch

from mimic_core.model.nms import greedy_nms
from mimic_core.model.policy import final_modes


def test_greedy_nms_hand_made_case():
    # endpoints: 0 and 1 are 0.5 m apart, 2 is far left, 3 far right, 4 is 1.9 m from 2
    ends = torch.tensor([[[8.0, 0.0], [8.0, 0.5], [6.0, 4.0], [6.0, -4.0], [6.0, 2.1]]])
    scores = torch.tensor([[0.9, 0.8, 0.3, 0.2, 0.5]])
    assert greedy_nms(ends, scores, 3, threshold_m=2.0).tolist() == [[0, 4, 3]]
    # 4 suppressed 2 (1.9 m apart); with a 1 m threshold 2 survives, 1 still does not (0.5 m from 0)
    assert greedy_nms(ends, scores, 4, threshold_m=1.0).tolist() == [[0, 4, 2, 3]]
    # fewer survivors than asked for: the best suppressed ones fill up, no index twice
    assert greedy_nms(ends, scores, 5, threshold_m=2.0).tolist() == [[0, 4, 3, 1, 2]]
    # threshold 0: plain top-k by score
    assert greedy_nms(ends, scores, 5, threshold_m=0.0).tolist() == [[0, 1, 4, 2, 3]]


def test_batched_rows_are_independent():
    ends = torch.tensor([[[0.0, 0.0], [0.1, 0.0], [5.0, 0.0]], [[0.0, 0.0], [3.0, 0.0], [6.0, 0.0]]])
    scores = torch.tensor([[0.5, 0.6, 0.1], [0.5, 0.6, 0.1]])
    assert greedy_nms(ends, scores, 2, 1.0).tolist() == [[1, 2], [1, 0]]


def test_final_modes_gathers_trajectories_and_probabilities():
    trajs = torch.zeros(1, 4, 40, 3)
    trajs[0, :, -1, 1] = torch.tensor([0.0, 0.3, 5.0, -5.0])  # endpoint y
    logits = torch.tensor([[2.0, 1.0, -1.0, 0.0]])
    out_trajs, probs, idx = final_modes(logits, trajs, 3, 2.0)
    assert idx.tolist() == [[0, 3, 2]]
    assert torch.allclose(probs, torch.sigmoid(logits)[:, [0, 3, 2]])
    assert torch.equal(out_trajs[0, 1], trajs[0, 3])
