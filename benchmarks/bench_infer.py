"""Inference speed of the policy: streaming steps vs recomputing the history, PyTorch and onnxruntime.

The ``paper`` preset (randomly initialised DINOv3-S, 16 frames of 256 x 256,
4 decoder layers of 512) by default. For one thread and for two: the median ms
of a streaming step (one new frame through the backbone + the decoder + NMS)
against, as the reference in the same run, recomputing all 16 frames for the
same step; then onnxruntime's ms per streaming step on the exported graphs.
Goal: at most 200 ms per streaming step.

    python benchmarks/bench_infer.py [--preset paper] [--steps 12] [--recompute-repeats 2]

The machine is shared: medians move with its load, so each figure also carries its minimum.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import warnings

import numpy as np
import torch
from _common import figure, timer

from mimic_core.model import PRESETS, MimicPolicy
from mimic_core.model.streaming import StreamingPolicy
from mimic_core.model.synthetic import synthetic_anchors

STEP_NS = 200_000_000


def stream_inputs(config, n, seed=0):
    rng = np.random.default_rng(seed)
    for k in range(n):
        image = rng.integers(0, 256, (3, config.image_size, config.image_size), dtype=np.uint8)
        yield image, k * STEP_NS, np.array([1.2, 0.1, 0.24 * k, 0.0, 0.02 * k]), [8.0, 1.0, 0.0], np.zeros(16)


def time_streaming(step, config, steps: int) -> tuple[float, float]:
    """(median, min) ms of ``steps`` steps after the history is full (the start-up steps are warm-up)."""
    times = []
    for k, (image, t_ns, ego, goal, camera) in enumerate(stream_inputs(config, config.history + steps)):
        t0 = timer()
        step(image, t_ns, ego, goal, camera)
        if k >= config.history:
            times.append((timer() - t0) * 1e3)
    return statistics.median(times), min(times)


def time_recompute(policy, config, repeats: int) -> tuple[float, float]:
    """(median, min) ms of one forward pass over all ``T_h`` frames + final modes (batch of one)."""
    rng = np.random.default_rng(1)
    th, s = config.history, config.image_size
    batch = {
        "images": torch.from_numpy(rng.integers(0, 256, (1, th, 3, s, s), dtype=np.uint8)),
        "frame_dt": -0.2 * torch.arange(th - 1, -1, -1, dtype=torch.float32)[None],
        "ego": torch.zeros(1, th, 4),
        "goal": torch.tensor([[8.0, 1.0, 0.0]]),
        "camera": torch.zeros(1, 16),
    }
    times = []
    with torch.no_grad():
        for _ in range(repeats + 1):
            t0 = timer()
            policy.final_modes(policy(batch, all_layers=False))
            times.append((timer() - t0) * 1e3)
    return statistics.median(times[1:]), min(times[1:])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper", choices=sorted(PRESETS))
    parser.add_argument("--steps", type=int, default=12, help="timed streaming steps per setting")
    parser.add_argument("--recompute-repeats", type=int, default=2)
    parser.add_argument("--threads", default="1,2")
    parser.add_argument("--no-onnx", action="store_true")
    args = parser.parse_args()

    config = PRESETS[args.preset]
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the random-weights warning: expected here
        policy = MimicPolicy(config, synthetic_anchors(config, n=max(1300, 20 * config.anchors_per_horizon))).eval()
    counts = policy.parameter_counts()
    figure(
        f"infer.{args.preset}.parameters",
        counts["total"] / 1e6,
        "M",
        what="all parameters",
        backbone_m=round(counts["backbone"] / 1e6, 3),
        decoder_m=round(counts["decoder"] / 1e6, 3),
    )
    threads = [int(t) for t in args.threads.split(",")]
    for n in threads:
        torch.set_num_threads(n)
        stream = StreamingPolicy(policy)
        ms, best = time_streaming(stream.step, config, args.steps)
        ref, ref_best = time_recompute(policy, config, args.recompute_repeats)
        figure(
            f"infer.{args.preset}.stream_step.threads{n}",
            ms,
            "ms",
            what="PyTorch streaming step (median): 1 new frame + decoder + NMS",
            goal_ms=200,
            min_ms=round(best, 1),
        )
        figure(
            f"infer.{args.preset}.stream_step.threads{n}.reference",
            ref,
            "ms",
            what=f"PyTorch recompute of all {config.history} frames + decoder + NMS (median)",
            ratio=round(ref / ms, 2),
            min_ms=round(ref_best, 1),
        )
    if args.no_onnx:
        return
    from mimic_core.model.onnx_export import OnnxStreamingPolicy, export_onnx

    with tempfile.TemporaryDirectory(prefix="bench-onnx-") as tmp:
        t0 = timer()
        export_onnx(policy, tmp)
        figure(f"infer.{args.preset}.onnx_export", timer() - t0, "s", what="export both graphs")
        for n in threads:
            ort_stream = OnnxStreamingPolicy(tmp, threads=n)
            ms, best = time_streaming(ort_stream.step, config, args.steps)
            figure(
                f"infer.{args.preset}.onnx_stream_step.threads{n}",
                ms,
                "ms",
                what="onnxruntime streaming step (median; frame encoder + decoder graphs)",
                goal_ms=200,
                min_ms=round(best, 1),
            )


if __name__ == "__main__":
    main()
