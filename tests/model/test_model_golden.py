"""Golden outputs of the cpu-small policy (regenerate: python -m mimic_core.model.golden --write)."""

import json

import torch
from safetensors.torch import load_file

from mimic_core.model import PRESETS
from mimic_core.model.golden import GOLDEN_DIR, META_FILE, OUTPUTS_FILE, golden_outputs

REGEN = "python -m mimic_core.model.golden --write"


def test_cpu_small_matches_its_golden_outputs():
    meta = json.loads((GOLDEN_DIR / META_FILE).read_text())
    saved = load_file(str(GOLDEN_DIR / OUTPUTS_FILE))
    assert meta["config_hash"] == PRESETS["cpu-small"].config_hash(), f"the cpu-small preset changed: {REGEN}"
    tensors, now = golden_outputs()
    assert sorted(tensors) == sorted(saved)
    tol = meta["tolerance"]
    for name, value in tensors.items():
        if value.dtype.is_floating_point:
            err = (value - saved[name]).abs().max().item()
            assert err <= tol, f"{name} differs from the golden output by {err:.2e} (if meant: {REGEN})"
        else:
            assert torch.equal(value, saved[name]), f"{name} differs from the golden output (if meant: {REGEN})"
    assert abs(now["loss"] - meta["loss"]) <= tol
