"""The policy released in models/: it loads like any checkpoint, gives its golden outputs, and drives.

A change that alters what the released policy computes fails the golden check; one that breaks its
driving (the renderer, the controller, the streaming policy, the checkpoint format) fails the drive.
"""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from mimic_core.model import load_checkpoint
from mimic_core.model.release import GOLDEN_FILE, GOLDEN_TOLERANCE, RELEASE_FILE, closed_loop_check, golden_outputs

RELEASED = Path(__file__).resolve().parents[2] / "models" / "cpu-small-online"


def test_released_policy_loads_and_gives_its_golden_outputs():
    policy, _anchors, extra = load_checkpoint(RELEASED)
    record = json.loads((RELEASED / RELEASE_FILE).read_text())
    assert record["format"] == "mimic.release/1" and record["config_hash"] == policy.config.config_hash()
    assert sum(f.stat().st_size for f in RELEASED.iterdir()) < 15e6
    stored = json.loads((RELEASED / GOLDEN_FILE).read_text())
    got = golden_outputs(policy)
    assert np.allclose(got["trajs"], stored["trajs"], atol=GOLDEN_TOLERANCE)
    assert np.allclose(got["scores"], stored["scores"], atol=GOLDEN_TOLERANCE)


@pytest.mark.usefixtures("one_torch_thread")
def test_released_policy_drives_its_turns_and_crossings():
    """The release's own check: the first three short routes of route seed 0 (a crossing and two turns,
    without people: how it does among people is the table's), rendered as it was trained; at least two
    reached."""
    torch.set_num_threads(1)
    stored = json.loads((RELEASED / GOLDEN_FILE).read_text())["closed_loop"]
    assert len(stored["routes"]) == 3 and not stored["pedestrians"]
    drives = closed_loop_check(RELEASED, routes=3, seed=stored["seed"], pedestrians=False)
    reached = [d for d in drives if d["outcome"] == "reached"]
    assert len(reached) >= 2, drives
