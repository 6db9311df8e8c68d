"""Cost of one closed-loop step: render + policy + control of ``cpu-small``, against rendering alone.

A step at 5 Hz renders the camera from the robot's pose (480x270 by default,
JPEG round trip, resized to the policy's input), runs the policy once
(streaming: one new frame through the backbone, the decoder, NMS) and runs
four 20 Hz control ticks with the outcome checks. The policy is ``cpu-small``
(randomly initialised decoder on the packaged efficientnet-lite0 weights, or
``--run`` a trained run / checkpoint directory), on one thread
(``torch.set_num_threads(1)``). Figures:

- ``closed_loop.step_ms``: mean wall ms per step over ``--routes`` short routes
  (the runner's own clock), with its parts ``render_ms``, ``policy_ms``,
  ``control_ms``; goal: at most 100 ms (``goal_ms``), i.e. well under real time (200 ms);
- ``closed_loop.step_ms.reference``: rendering alone (render, JPEG, resize)
  from the same poses in the same run;
- ``closed_loop.step_cpu_ms`` and ``closed_loop.step_cpu_ms.reference``: the
  same as process CPU time per step (everything runs on one thread, so this is
  the cost on one core, whatever else the machine is doing).

    python benchmarks/bench_closed_loop.py [--routes 2] [--size 480x270] [--run RUN_DIR]

The machine is shared: times move with its load (the load average is printed alongside).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import warnings

import torch
from _common import figure, timer

from mimic_core.eval.closed_loop import RobotCamera, make_policy, make_route, run_route
from mimic_core.parsing import parse_size


def cpu_small_checkpoint(directory: str) -> str:
    from mimic_core.model import PRESETS, MimicPolicy
    from mimic_core.model.checkpoint import save_checkpoint
    from mimic_core.model.synthetic import synthetic_anchors

    cfg = PRESETS["cpu-small"]
    torch.manual_seed(0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        policy = MimicPolicy(cfg, synthetic_anchors(cfg, seed=0, n=400)).eval()
    return str(save_checkpoint(os.path.join(directory, "cpu_small"), policy))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--routes", type=int, default=2)
    ap.add_argument("--size", default="480x270")
    ap.add_argument("--run", default=None, help="a trained run or checkpoint directory (default: cpu-small, untrained)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    size = parse_size(args.size, what="--size")
    camera = RobotCamera(size)
    with tempfile.TemporaryDirectory() as d:
        policy = make_policy(args.run or cpu_small_checkpoint(d), threads=1)
        warm = make_route(0, 0, "short")
        run_route(policy, warm, camera=camera)  # numba, torch and caches warm
        parts = {"render": [], "policy": [], "control": []}
        steps, render_alone, cpu, cpu_ref = [], [], 0.0, 0.0
        for i in range(1, args.routes + 1):
            route = make_route(0, i, "short")
            c0 = time.process_time()
            res = run_route(policy, route, camera=camera)
            cpu += time.process_time() - c0
            for k in parts:
                parts[k].append(res.timing_ms[k] * res.steps)
            steps.append(res.steps)
            # the reference: rendering alone, from the poses the robot had at its 5 Hz steps
            from mimic_core.eval.closed_loop.vehicle import RobotState

            c0 = time.process_time()
            for t_s, x, y, yaw in res.poses[::4]:
                t0 = timer()
                jpeg = camera.capture(route.scene, RobotState(x, y, yaw), route.scene.t0_ns + int(t_s * 1e9))
                camera.policy_image(jpeg, policy.image_size)
                render_alone.append((timer() - t0) * 1e3)
            cpu_ref += time.process_time() - c0
    n = sum(steps)
    mean = {k: sum(v) / n for k, v in parts.items()}
    load = [round(v, 2) for v in os.getloadavg()]
    figure(
        "closed_loop.step_ms",
        sum(mean.values()),
        "ms",
        "mean render + policy + control per 5 Hz step, cpu-small, 1 thread",
        render_ms=round(mean["render"], 3),
        policy_ms=round(mean["policy"], 3),
        control_ms=round(mean["control"], 3),
        steps=n,
        size=args.size,
        goal_ms=100.0,
        load=load,
    )
    figure(
        "closed_loop.step_ms.reference",
        statistics.fmean(render_alone),
        "ms",
        "rendering alone (render, JPEG, resize) from the same poses",
        median=round(statistics.median(render_alone), 3),
        steps=len(render_alone),
        size=args.size,
        load=load,
    )
    figure(
        "closed_loop.step_cpu_ms",
        cpu * 1e3 / n,
        "ms",
        "process CPU time per 5 Hz step (the runner's whole loop), cpu-small, 1 thread",
        steps=n,
        goal_ms=100.0,
    )
    figure(
        "closed_loop.step_cpu_ms.reference",
        cpu_ref * 1e3 / len(render_alone),
        "ms",
        "process CPU time of rendering alone per step",
        steps=len(render_alone),
    )


if __name__ == "__main__":
    main()
