import pytest

from mimic_core.eval.mode_rank import mode_ramp


def test_best_mode_and_the_others_on_the_ramp():
    r = mode_ramp([0.1, 0.5, 0.3])
    assert r[1] is None and r[0] == 0.0 and r[2] == pytest.approx(0.5)
    assert mode_ramp([0.4, 0.4]) == [None, 1.0]  # a tie: the lower index is the best
    assert mode_ramp([]) == []
