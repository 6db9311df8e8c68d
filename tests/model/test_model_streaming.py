"""Streaming inference equals recomputing the whole history; ONNX equals PyTorch."""

import math
import warnings

import numpy as np
import pytest
import torch

from mimic_core.errors import ShapeError
from mimic_core.model import PRESETS, MimicPolicy, ViTConfig
from mimic_core.model.backbones import RandomWeightsWarning
from mimic_core.model.streaming import StreamingPolicy
from mimic_core.model.synthetic import synthetic_anchors

STEP_NS = 200_000_000


def drive(n, image_size, seed=0):
    """A stream of n frames: images, times, odometry states [v, w, x, y, yaw] of a robot on an arc
    starting at a world pose away from the origin."""
    rng = np.random.default_rng(seed)
    v, w = 1.2, 0.3
    frames = []
    for k in range(n):
        yaw = 0.7 + w * 0.2 * k
        x = 5.0 + v / w * (math.sin(yaw) - math.sin(0.7))
        y = -2.0 - v / w * (math.cos(yaw) - math.cos(0.7))
        image = rng.integers(0, 256, (3, image_size, image_size), dtype=np.uint8)
        frames.append((image, 10**12 + k * STEP_NS, np.array([v, w, x, y, yaw])))
    return frames


def recompute_batch(frames, k, config, goal, camera):
    """The batch for step k built from scratch: the last T_h frames (the first repeated at start-up),
    poses in the current ego frame."""
    th = config.history
    idx = [max(0, k - th + 1 + i) for i in range(th)]
    now = frames[k][2]
    rows, dts = [], []
    for i in idx:
        _, t, e = frames[i]
        dx, dy = e[2] - now[2], e[3] - now[3]
        rows.append(
            [e[0], e[1], math.cos(now[4]) * dx + math.sin(now[4]) * dy, -math.sin(now[4]) * dx + math.cos(now[4]) * dy]
        )
        dts.append((t - frames[k][1]) * 1e-9)
    return {
        "images": torch.from_numpy(np.stack([frames[i][0] for i in idx]))[None],
        "frame_dt": torch.tensor([dts], dtype=torch.float32),
        "ego": torch.tensor([rows], dtype=torch.float32),
        "goal": torch.tensor([goal], dtype=torch.float32),
        "camera": torch.tensor([camera], dtype=torch.float32),
    }


TINY_DINO = PRESETS["tiny"].replace(
    backbone="dinov3",
    vit=ViTConfig(hidden_size=32, num_layers=2, num_heads=2, intermediate_size=64, patch_size=8, num_register_tokens=4),
)
CONFIGS = [
    PRESETS["tiny"],
    PRESETS["cpu-small"],
    TINY_DINO,
    PRESETS["tiny"].replace(coarse_grid=2),
    PRESETS["tiny"].replace(coarse_grid=2, coarse_grid_channels=4),
]
CONFIG_IDS = ["small-cnn", "efficientnet-lite0", "dinov3", "coarse-grid", "narrow-coarse-grid"]


def build(config):
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RandomWeightsWarning)
        policy = MimicPolicy(config, synthetic_anchors(config, n=400)).eval()
    if config.coarse_grid:  # it starts at zero; weights that read the grid, so that a lost grid shows
        torch.nn.init.normal_(policy.frame_encoder.coarse_grid_proj[-1].weight, std=0.2)
    return policy


@pytest.mark.parametrize("config", CONFIGS, ids=CONFIG_IDS)
def test_streaming_equals_recomputing(config):
    policy = build(config)
    frames = drive(config.history + 4, config.image_size)
    goal, camera = [6.0, 0.8, 0.6], list(np.linspace(0, 1, 16))
    stream = StreamingPolicy(policy)
    for k, (image, t_ns, ego) in enumerate(frames):
        trajs, scores, idx = stream.step(torch.from_numpy(image), t_ns, ego, goal, camera)
        with torch.no_grad():
            ref = policy.final_modes(policy(recompute_batch(frames, k, config, goal, camera)))
        assert torch.allclose(trajs, ref[0][0], atol=1e-5)
        assert torch.allclose(scores, ref[1][0], atol=1e-6)
        assert torch.equal(idx, ref[2][0])
    assert stream.frames_encoded == len(frames)  # one backbone run per step
    stream.reset()
    assert not stream.stream.frames


def test_streaming_rejects_bad_steps(tiny_policy, tiny_config):
    stream = StreamingPolicy(tiny_policy)
    image = torch.zeros(3, tiny_config.image_size, tiny_config.image_size, dtype=torch.uint8)
    with pytest.raises(ShapeError, match="ego expected"):
        stream.step(image, 0, [1.0, 0.0, 0.0, 0.0], [1, 1, 0], np.zeros(16))
    with pytest.raises(ShapeError, match="image expected"):
        stream.step(image.float(), 0, np.zeros(5), [1, 1, 0], np.zeros(16))
    stream.step(image, 5, np.zeros(5), [1, 1, 0], np.zeros(16))
    with pytest.raises(ShapeError, match="not after the previous"):
        stream.step(image, 5, np.zeros(5), [1, 1, 0], np.zeros(16))


@pytest.mark.parametrize("config", CONFIGS, ids=CONFIG_IDS)
def test_onnx_streaming_matches_pytorch(config, tmp_path):
    from mimic_core.model.onnx_export import IO_FILE, OnnxStreamingPolicy, export_onnx

    policy = build(config)
    export_onnx(policy, tmp_path / "onnx")
    assert (tmp_path / "onnx" / IO_FILE).is_file()
    torch_stream, onnx_stream = StreamingPolicy(policy), OnnxStreamingPolicy(tmp_path / "onnx")
    goal, camera = [6.0, 0.8, 0.6], np.linspace(0, 1, 16)
    for image, t_ns, ego in drive(config.history + 2, config.image_size, seed=1):
        t_trajs, t_scores, t_idx = torch_stream.step(torch.from_numpy(image), t_ns, ego, goal, camera)
        o_trajs, o_scores, o_idx = onnx_stream.step(image, t_ns, ego, goal, camera)
        assert np.abs(t_trajs.numpy() - o_trajs).max() < 1e-4
        assert np.abs(t_scores.numpy() - o_scores).max() < 1e-4
        assert np.array_equal(t_idx.numpy(), o_idx)
    # every head of the last layer comes out too
    out = onnx_stream.last_output
    for h, steps in config.head_steps.items():
        assert out[f"trajs_{h}"].shape == (1, config.anchors_per_horizon, steps, 3)
        assert np.abs(out[f"trajs_{h}"] - torch_stream.last_output.last.trajs[h].numpy()).max() < 1e-4
    assert np.abs(out["qf"] - torch_stream.last_output.last.qf.numpy()).max() < 1e-4
