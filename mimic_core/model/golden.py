"""Golden outputs of the ``cpu-small`` policy: a fixed model on a fixed input.

The model: the ``cpu-small`` preset (efficientnet-lite0 with its packaged
ImageNet weights) with the rest initialised from ``torch.manual_seed(0)``,
lattice anchors (arcs, no K-means, so nothing depends on scikit-learn's
numerics) and the seeded synthetic batch of two samples. The outputs (final
modes, every head's last-layer scores, head L's trajectories, each layer's
query-free trajectory) and the loss are stored under ``tests/model/golden/``;
the test recomputes and compares them. Any change to the architecture,
initialisation, normalisation or NMS shows up there; if the change is meant,
regenerate:

    python -m mimic_core.model.golden --write
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from ..io.atomic import atomic_write, atomic_write_text
from .anchors import Anchors
from .config import HEAD_NAMES, PRESETS, ModelConfig
from .loss import policy_loss
from .policy import MimicPolicy
from .synthetic import arc_futures, synthetic_batch

GOLDEN_DIR = Path(__file__).resolve().parents[2] / "tests" / "model" / "golden"
OUTPUTS_FILE = "cpu_small_outputs.safetensors"
META_FILE = "cpu_small_meta.json"
PRESET = "cpu-small"
TOLERANCE = 1e-4  # absolute, on metres, radians and probabilities


def lattice_anchors(config: ModelConfig) -> Anchors:
    """K arcs on a speed x turn-rate lattice (4 speeds from 0.4 to 1.6 m/s, K/4 turn rates in
    +/-0.5 rad/s), cut to each horizon."""
    k = config.anchors_per_horizon
    speeds = np.linspace(0.4, 1.6, 4)
    turns = np.linspace(-0.5, 0.5, max(k // 4, 1))
    pairs = [(v, w) for w in turns for v in speeds][:k]
    while len(pairs) < k:
        pairs.append((1.0, 0.0))
    rows = []
    for v, w in pairs:
        rows.append(arc_futures(1, config.future_steps, 0, speed=(v, v), turn=(w, w))[0])
    full = torch.from_numpy(np.stack(rows))
    return Anchors({name: full[:, :steps].clone() for name, steps in config.head_steps.items()})


def golden_outputs() -> tuple[dict[str, torch.Tensor], dict]:
    """Recompute the golden tensors and metadata."""
    config = PRESETS[PRESET]
    anchors = lattice_anchors(config)
    torch.manual_seed(0)
    policy = MimicPolicy(config, anchors).eval()
    batch = synthetic_batch(config, batch_size=2, seed=0)
    with torch.no_grad():
        out = policy(batch)
        loss, parts = policy_loss(out, batch, anchors, config)
        trajs, scores, idx = policy.final_modes(out)
    tensors = {"final_trajs": trajs, "final_scores": scores, "final_anchor": idx, "trajs_L": out.last.trajs["L"]}
    for name in HEAD_NAMES:
        tensors[f"scores_{name}"] = out.last.scores[name]
    for i, layer in enumerate(out.layers):
        tensors[f"qf_layer{i}"] = layer.qf
    meta = {
        "preset": PRESET,
        "config_hash": config.config_hash(),
        "torch": torch.__version__,
        "tolerance": TOLERANCE,
        "loss": float(loss),
        "parts": parts,
    }
    return {k: v.contiguous() for k, v in tensors.items()}, meta


def write(directory: Path = GOLDEN_DIR) -> None:
    from safetensors.torch import save_file

    tensors, meta = golden_outputs()
    directory.mkdir(parents=True, exist_ok=True)
    with atomic_write(directory / OUTPUTS_FILE) as tmp:
        save_file(tensors, tmp)
    atomic_write_text(directory / META_FILE, json.dumps(meta, indent=2) + "\n")
    print(f"wrote {directory / OUTPUTS_FILE} and {directory / META_FILE} (loss {meta['loss']:.6f})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", action="store_true", help="regenerate the golden files")
    parser.add_argument("--out", type=Path, default=GOLDEN_DIR, help="directory (default: tests/model/golden)")
    args = parser.parse_args(argv)
    if not args.write:
        parser.print_help()
        return 2
    write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
