"""Released policies: the checkpoint without the packaged backbone loads like any other, gives the same
outputs, refuses other backbone weights; golden outputs recompute."""

import json

import numpy as np
import pytest
import torch

from mimic_core.model import PRESETS, CheckpointError, load_checkpoint, save_checkpoint
from mimic_core.model.build import build_policy
from mimic_core.model.checkpoint import CONFIG_FILE, MODEL_FILE
from mimic_core.model.golden import lattice_anchors
from mimic_core.model.release import GOLDEN_FILE, GOLDEN_TOLERANCE, RELEASE_FILE, golden_outputs, write_release


@pytest.fixture(scope="module")
def cpu_small_checkpoint(tmp_path_factory):
    config = PRESETS["cpu-small"]
    torch.manual_seed(0)
    policy = build_policy(config, lattice_anchors(config), load_pretrained=True)
    ck = tmp_path_factory.mktemp("ck") / "step_00000005"
    save_checkpoint(ck, policy, extra={"step": 5})
    return ck


def test_release_leaves_out_the_packaged_backbone_and_loads_the_same(tmp_path, cpu_small_checkpoint):
    out = write_release(cpu_small_checkpoint, tmp_path / "rel", check_routes=0)
    full = (cpu_small_checkpoint / MODEL_FILE).stat().st_size
    small = (out / MODEL_FILE).stat().st_size
    assert small < full / 3, (small, full)
    a, _, _ = load_checkpoint(cpu_small_checkpoint)
    b, _, extra = load_checkpoint(out)
    assert extra["step"] == 5 and extra["released_from"] == str(cpu_small_checkpoint)
    ga, gb = golden_outputs(a), golden_outputs(b)
    assert np.allclose(ga["trajs"], gb["trajs"], atol=1e-6) and np.allclose(ga["scores"], gb["scores"], atol=1e-6)
    rec = json.loads((out / RELEASE_FILE).read_text())
    assert rec["format"] == "mimic.release/1" and rec["config_hash"] == PRESETS["cpu-small"].config_hash()
    stored = json.loads((out / GOLDEN_FILE).read_text())
    assert np.allclose(stored["trajs"], gb["trajs"], atol=GOLDEN_TOLERANCE)


def test_release_with_other_backbone_weights_is_refused(tmp_path, cpu_small_checkpoint):
    out = write_release(cpu_small_checkpoint, tmp_path / "rel", check_routes=0)
    doc = json.loads((out / CONFIG_FILE).read_text())
    doc["backbone_weights"]["digest"] = "0" * 16
    (out / CONFIG_FILE).write_text(json.dumps(doc))
    with pytest.raises(CheckpointError, match="weights differ"):
        load_checkpoint(out)


def test_release_refuses_a_folder_that_is_not_one(tmp_path, cpu_small_checkpoint):
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("mine")
    with pytest.raises(Exception, match="not a release folder"):
        write_release(cpu_small_checkpoint, tmp_path / "other", check_routes=0)
    assert (tmp_path / "other" / "notes.txt").read_text() == "mine"
