"""Online corrections: the policy's own closed-loop states, relabelled by the privileged expert
(DAgger-style; ``mimic collect-online``, :func:`collect_online`).

Offline data only ever shows a policy the states a teleoperator drove
through; in the closed loop it meets its own (a drift towards a walker, a
corner taken wide), and nothing taught it what to do there. Here the policy
drives seeded routes with pedestrians (interventions on, so a failure puts it
back on the safe path and the drive goes on), and at every 5 Hz step the
:class:`~.expert.ExpertDriver` labels the state it is in: the 8 s the expert
would drive from there. The labels are *privileged* (the expert reads the
people's future positions from the scene), and the routes' worlds are the
collection seed's, which must not be a seed the closed loop reports on.

``beta``: each step, with this probability, the expert's label is what the
robot follows instead of the policy's best mode (DAgger's mixing; 0: the
policy drives throughout). ``expert_yields``: the expert also drives every step
where it yields to someone (its label slows for a person within 2 s), as a
safety driver who takes over to let people pass would (HG-DAgger's gating), so
the drives hold the states of waiting for someone and of setting off again,
which a policy that never stops does not reach. ``expert_foresight``: what
the expert knows of the people (:mod:`.expert`): their true future
(``"truth"``), or only how they move now (``"observed"``), so that its decision
to yield is one the policy could make from what it sees. ``crossing_share``:
the share of the short routes with someone crossing the robot's path (the
closed-loop suites' half by default; all of them to meet twice the crossers in
the same drives).

Layout of ``OUT``::

    OUT/collect.json          what was collected: policy, checkpoint, seed, routes, settings, outcomes
    OUT/index.parquet         one row per sample: id, route, step, segment, path, t_ns, expert_drove, yielding
    OUT/drives/route_NNN.npz  one route's steps (K of them), every array plain numpy:

- ``images_jpeg`` (B,) uint8 / ``images_jpeg_offsets`` (K + 1,) int64: the
  (S, S) RGB image the policy read at each step, as JPEG (quality 95);
- ``t_ns`` (K,) int64; ``ego`` (K, 5) float64 ``[v, w, x, y, yaw]`` (the
  robot's true state, world frame); ``goal`` (K, 3) float32 ``[d, cos, sin]``
  in the ego frame; ``camera`` (16,) float32;
- ``segment`` (K,) int32: the policy's history restarts at an intervention
  (a new segment), so a sample's history frames are its segment's (the
  first repeated before there are T_h of them, as the stream does);
- ``future`` (K, 40, 3) float32: the expert's label ``[x, y, psi]`` at 0.2 s
  steps in each step's ego frame; ``expert_drove`` (K,) bool; ``yielding`` (K,)
  bool: the label slows for someone within its first 2 s (the behaviour
  ``yield``, which training weighs as a class of its own).

:class:`mimic_core.train.online.OnlineSamples` reads it for ``mimic train --online OUT``.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.errors import ConfigError, MimicError
from mimic_core.eval.closed_loop.expert import FORESIGHTS, ExpertDriver
from mimic_core.eval.closed_loop.pedestrians import CROSSING_SHARE, PEOPLE_VERSION
from mimic_core.eval.closed_loop.policies import ClosedLoopPolicy, make_policy
from mimic_core.eval.closed_loop.routes import Route
from mimic_core.eval.closed_loop.runner import DEFAULT_RENDER_SIZE, RobotCamera, run_route
from mimic_core.eval.closed_loop.suite import check_suite, suite_route
from mimic_core.eval.closed_loop.vehicle import RobotState
from mimic_core.expansion.dataset import encode_images, write_npz_atomic
from mimic_core.io.atomic import atomic_write_text
from mimic_core.parallel import map_logs
from mimic_core.train.online import ONLINE_FORMAT
from mimic_core.train.predict import resolve_checkpoint

JPEG_QUALITY = 95


@dataclass(frozen=True)
class CollectConfig:
    """What :func:`collect_online` drives: ``routes`` routes of ``length`` of route seed ``seed`` with
    pedestrians, rendered at ``size``; ``beta``: the expert's share of the steps driven; ``expert_yields``:
    the expert drives the steps where it yields too; ``expert_foresight``: what the expert knows of the
    people, ``"truth"`` or ``"observed"``; ``crossing_share``: the share of short routes with a crossing
    pedestrian (see the module docstring)."""

    routes: int = 40
    length: str = "short"
    seed: int = 500
    size: tuple[int, int] = DEFAULT_RENDER_SIZE
    beta: float = 0.0
    threads: int = 1
    expert_yields: bool = False
    expert_foresight: str = "truth"
    crossing_share: float = CROSSING_SHARE

    def __post_init__(self) -> None:
        check_suite(self.routes, self.length, self.seed, "collect-online")
        if not 0.0 <= float(self.beta) <= 1.0:
            raise ConfigError(f"collect-online: beta must be in [0, 1], got {self.beta!r}")
        if self.expert_foresight not in FORESIGHTS:
            raise ConfigError(
                f"collect-online: expert foresight must be one of {', '.join(FORESIGHTS)}, "
                f"got {self.expert_foresight!r}"
            )
        if not 0.0 <= float(self.crossing_share) <= 1.0:
            raise ConfigError(f"collect-online: crossing share must be in [0, 1], got {self.crossing_share!r}")

    def to_dict(self) -> dict:
        d = asdict(self)
        d["size"] = list(self.size)
        # left out at their defaults, as collections made before they existed recorded their settings
        if not self.expert_yields:
            del d["expert_yields"]
        if self.expert_foresight == "truth":
            del d["expert_foresight"]
        if self.crossing_share == CROSSING_SHARE:
            del d["crossing_share"]
        d["people_version"] = PEOPLE_VERSION
        return d


class RelabellingPolicy:
    """Wraps the policy that drives: records each step's inputs with the expert's label of the state.

    With probability ``beta`` per step, and with ``expert_yields`` at every step where the expert yields,
    the robot follows the expert's label instead of the policy's best mode (the policy still steps, so
    its history stays its own)."""

    needs_image = True

    def __init__(
        self,
        policy: ClosedLoopPolicy,
        beta: float = 0.0,
        seed: int = 0,
        expert_yields: bool = False,
        expert_foresight: str = "truth",
    ):
        if not policy.needs_image or policy.image_size is None:
            raise ConfigError(
                f"collect-online: {policy.name} reads no camera image; online corrections are for a trained policy"
            )
        self.policy = policy
        self.name = policy.name
        self.image_size = int(policy.image_size)
        self.beta = float(beta)
        self.expert_yields = bool(expert_yields)
        self.expert_foresight = expert_foresight
        self.rng = np.random.default_rng(seed)
        self.expert: ExpertDriver | None = None
        self.segment = -1
        self.steps: list[dict] = []

    def reset(self, route: Route | None = None) -> None:
        self.policy.reset(route)
        if route is not None:
            self.expert = ExpertDriver(route, foresight=self.expert_foresight)
        self.segment += 1

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.expert is None:
            raise RuntimeError("collect-online: reset(route) before step()")
        assert image is not None  # needs_image: the runner renders one
        v, w, x, y, yaw = (float(e) for e in np.asarray(ego, np.float64))
        label = self.expert.label(RobotState(x, y, yaw, v, w), int(t_ns))
        trajs, scores = self.policy.step(image, t_ns, ego, goal, camera)
        expert = bool(self.rng.random() < self.beta) or (self.expert_yields and self.expert.last_yield)
        self.steps.append(
            {
                "image": np.ascontiguousarray(np.asarray(image).transpose(1, 2, 0)),
                "t_ns": int(t_ns),
                "ego": np.asarray(ego, np.float64),
                "goal": np.asarray(goal, np.float32),
                "camera": np.asarray(camera, np.float32),
                "segment": self.segment,
                "future": label,
                "yielding": self.expert.last_yield,
                "expert_drove": expert,
            }
        )
        if expert:
            return label[None].astype(np.float64), np.ones(1)
        return trajs, scores


@dataclass(frozen=True)
class _RouteJob:
    policy: str
    index: int
    cfg: CollectConfig
    out: str


def _collect_route(job: _RouteJob) -> dict:
    """Drive one route with the relabelling wrapper; write its steps; its index rows and outcome."""
    cfg = job.cfg
    policy = make_policy(job.policy, threads=cfg.threads)
    wrapper = RelabellingPolicy(
        policy,
        cfg.beta,
        seed=cfg.seed * 100_003 + job.index,
        expert_yields=cfg.expert_yields,
        expert_foresight=cfg.expert_foresight,
    )
    route = suite_route(cfg.seed, job.index, cfg.length, pedestrians=True, crossing_share=cfg.crossing_share)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = run_route(wrapper, route, camera=RobotCamera(cfg.size), interventions=True)
    steps = wrapper.steps
    if not steps:
        raise MimicError(f"route {job.index}: the drive made no policy step")
    rel = Path("drives") / f"route_{job.index:03d}.npz"
    arrays = {
        **encode_images(np.stack([s["image"] for s in steps]), JPEG_QUALITY),
        "t_ns": np.array([s["t_ns"] for s in steps], np.int64),
        "ego": np.stack([s["ego"] for s in steps]),
        "goal": np.stack([s["goal"] for s in steps]),
        "camera": steps[0]["camera"],
        "segment": np.array([s["segment"] for s in steps], np.int32),
        "future": np.stack([s["future"] for s in steps]),
        "expert_drove": np.array([s["expert_drove"] for s in steps], bool),
        "yielding": np.array([s["yielding"] for s in steps], bool),
    }
    write_npz_atomic(Path(job.out) / rel, arrays)
    rows = [
        {
            "id": f"online_s{cfg.seed}_r{job.index:03d}_{k:04d}",
            "route": job.index,
            "step": k,
            "segment": int(s["segment"]),
            "path": str(rel),
            "t_ns": int(s["t_ns"]),
            "expert_drove": bool(s["expert_drove"]),
            "yielding": bool(s["yielding"]),
        }
        for k, s in enumerate(steps)
    ]
    outcome = {
        "route": job.index,
        "outcome": result.outcome,
        "interventions": len(result.interventions),
        "causes": [iv["cause"] + (f":{iv['detail']}" if iv["detail"] else "") for iv in result.interventions],
        "steps": len(steps),
        "length_m": round(route.length, 2),
    }
    return {"rows": rows, "outcome": outcome}


def collect_online(
    policy: str | os.PathLike[str],
    out: str | os.PathLike[str],
    cfg: CollectConfig | None = None,
    *,
    workers: int = 1,
    progress: Callable[[int, int, dict], None] | None = None,
) -> dict:
    """Drive ``cfg.routes`` routes with ``policy`` (a run or checkpoint directory), relabel every step
    by the expert and write ``out`` (see the module docstring); returns ``collect.json``'s document.

    progress(done, total, the route's outcome)."""
    cfg = cfg or CollectConfig()
    out = Path(out)
    checkpoint = resolve_checkpoint(policy)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [_RouteJob(str(policy), i, cfg, str(out)) for i in range(cfg.routes)]
    rows: list[dict] = []
    outcomes: list[dict] = []
    for o in map_logs(_collect_route, jobs, workers=workers, name=lambda j: f"route {j.index}"):
        if not o.ok:
            raise MimicError(f"collect-online {out}: {o.error}")
        got = o.value
        assert got is not None  # an ok outcome has its value
        rows += got["rows"]
        outcomes.append(got["outcome"])
        if progress is not None:
            progress(len(outcomes), cfg.routes, got["outcome"])
    outcomes.sort(key=lambda r: r["route"])
    index = pl.DataFrame(rows).sort("route", "step")
    index.write_parquet(out / "index.parquet")
    metres = sum(r["length_m"] for r in outcomes)
    doc = {
        "format": ONLINE_FORMAT,
        "policy": str(policy),
        "checkpoint": str(checkpoint),
        "settings": cfg.to_dict(),
        "privileged": True,
        "samples": index.height,
        "expert_steps": int(index["expert_drove"].sum()),
        "yielding_steps": int(index["yielding"].sum()),
        "summary": {
            "reached_without_intervention": sum(r["outcome"] == "reached" and not r["interventions"] for r in outcomes),
            "routes": len(outcomes),
            "interventions": sum(r["interventions"] for r in outcomes),
            "interventions_per_400m": round(400.0 * sum(r["interventions"] for r in outcomes) / max(metres, 1e-9), 2),
        },
        "routes": outcomes,
    }
    atomic_write_text(out / "collect.json", json.dumps(doc, indent=1) + "\n")
    return doc


__all__ = ["ONLINE_FORMAT", "CollectConfig", "RelabellingPolicy", "collect_online"]
