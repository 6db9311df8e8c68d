import pytest

from mimic_core.eval.mode_rank import best_last, best_mode, mode_ramp


def test_best_mode_and_the_others_on_the_ramp():
    r = mode_ramp([0.1, 0.5, 0.3])
    assert r[1] is None and r[0] == 0.0 and r[2] == pytest.approx(0.5)
    assert mode_ramp([0.4, 0.4]) == [None, 1.0]  # a tie: the lower index is the best
    assert mode_ramp([]) == []


def test_the_best_mode_ties_to_the_lower_index_and_is_drawn_last():
    assert best_mode([0.1, 0.5, 0.3]) == 1
    assert best_mode([0.2, 0.7, 0.7]) == 1 and best_mode([0.3, 0.3, 0.3]) == 0
    assert best_mode([0.5]) == 0
    assert best_last([0.2, 0.7, 0.7]) == [0, 2, 1]
    assert best_last([0.9, 0.1]) == [1, 0]
    assert best_last([]) == []
    for scores in ([0.1, 0.5, 0.3], [0.4, 0.4], [0.2, 0.7, 0.7]):  # the ramp and the pick agree
        assert mode_ramp(scores).index(None) == best_mode(scores) == best_last(scores)[-1]
