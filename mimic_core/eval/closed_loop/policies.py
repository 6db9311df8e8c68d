"""One per-step policy interface for the closed loop, and its adapters.

A closed-loop policy has ``name``, ``needs_image`` and ``image_size`` (the
square size S of the camera image it reads; None if it reads none) and:

- ``reset(route)``: a new route begins (or an intervention moved the robot):
  forget the history. Learned and analytic policies ignore ``route``; the test
  policies below read it (they are scripted, not learned).
- ``step(image, t_ns, ego, goal, camera) -> (trajs (M, T, 3), scores (M,))``:
  the inputs exactly as :class:`~mimic_core.model.streaming.StreamingPolicy`
  takes them (image (3, S, S) uint8 or None; ego (5,) ``[v, w, x, y, yaw]``;
  goal (3,) ``[d, cos phi, sin phi]`` in the ego frame; camera (16,)); the
  modes are ``[x, y, psi]`` at 0.2 s steps in the current ego frame, and the
  controller follows the one with the highest score.

Adapters (:func:`make_policy`): a run or checkpoint directory (anything
:func:`~mimic_core.model.checkpoint.load_checkpoint` loads, stepped through
``StreamingPolicy``; with ``speed_head`` its final modes keep their paths but
take their speed over the first steps from a shorter head, :func:`retime`);
the analytic baselines ``cv`` and ``goal-line`` (:mod:`mimic_core.eval.baselines`,
from the robot's own speed and yaw rate);
and the test policies ``oracle`` (follows the route's safe path at the
nominal speed), ``expert`` (the privileged expert of :mod:`.expert`: the oracle's
path, yielding to people it sees ahead in the scene, knowing their true future),
``expert-observed`` (the same expert knowing only how people move now: the
labeller of ``collect-online --expert-foresight observed``), ``straight``
(straight ahead at the nominal speed whatever the route) and ``stationary`` (stays put).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Protocol

import numpy as np

from mimic_core.errors import ConfigError, ShapeError
from mimic_core.eval.baselines import constant_velocity, goal_line
from mimic_core.eval.closed_loop.expert import ExpertDriver
from mimic_core.eval.closed_loop.pedestrians import NOMINAL_SPEED
from mimic_core.eval.closed_loop.routes import Route
from mimic_core.eval.closed_loop.vehicle import RobotState
from mimic_core.eval.mode_rank import best_mode

STEPS = 40
STEP_S = 0.2
#: the heads a trained policy's speed can come from (``speed_head``): 1, 2 and 4 s
SPEED_HEADS = ("I", "S", "M")
#: the plan step 2 s ahead (0.2 s steps): where :func:`cautious` compares how far the modes go
AT_2S = 9


class ClosedLoopPolicy(Protocol):
    """What the closed loop drives with (see the module docstring): :class:`CheckpointPolicy`, the analytic
    and test policies here, or any object with the same attributes and methods."""

    @property
    def name(self) -> str: ...

    @property
    def needs_image(self) -> bool: ...

    @property
    def image_size(self) -> int | None: ...

    def reset(self, route: Route | None = None) -> None: ...

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]: ...


def retime(path: np.ndarray, pace: np.ndarray) -> np.ndarray:
    """``path`` (T, 3) ``[x, y, psi]`` at 0.2 s steps, re-timed to go as far along itself at each of the
    first T_p steps as ``pace`` (T_p, 3), another plan, goes along its own (arc length from the origin),
    then on at ``path``'s own speed: the path's points are kept, only when the robot reaches them
    changes. Arc lengths never decrease and stop at the path's end; psi follows the path (unwrapped)."""
    path = np.asarray(path, np.float64).reshape(-1, 3)
    pace = np.asarray(pace, np.float64).reshape(-1, 3)[: len(path)]
    pts = np.concatenate([[[0.0, 0.0, 0.0]], path])
    s_path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts[:, :2], axis=0).T))])[1:]
    p = np.concatenate([[[0.0, 0.0]], pace[:, :2]])
    s_pace = np.cumsum(np.hypot(*np.diff(p, axis=0).T))
    k = len(s_pace)
    want = s_path.copy()
    if k:
        want[:k] = s_pace
        want[k:] = s_pace[-1] + (s_path[k:] - s_path[k - 1])
    want = np.clip(np.maximum.accumulate(want), 0.0, s_path[-1] if len(s_path) else 0.0)
    s_all = np.concatenate([[0.0], s_path])
    psi = np.unwrap(pts[:, 2])
    return np.stack([np.interp(want, s_all, pts[:, i]) for i in (0, 1)] + [np.interp(want, s_all, psi)], axis=1)


def check_caution(caution: float | None, what: object) -> float | None:
    """``caution`` as a float in (0, 1], None kept; else a one-line :class:`ConfigError` naming ``what``."""
    if caution is None:
        return None
    if not isinstance(caution, (int, float)) or not 0.0 < float(caution) <= 1.0:
        raise ConfigError(f"{what}: --cautious must be a score ratio in (0, 1], got {caution!r}")
    return float(caution)


def cautious(modes: np.ndarray, scores: np.ndarray, ratio: float) -> np.ndarray:
    """``modes`` (M, T, 3) with the best mode (the highest score, :func:`~mimic_core.eval.mode_rank.best_mode`)
    re-timed (:func:`retime`) to the pace of the slowest mode, by distance covered at 2 s, among those whose
    score is at least ``ratio`` times the best's; the other modes as they are. ``scores`` (M,) non-negative."""
    best = best_mode(scores)
    ok = np.flatnonzero(np.asarray(scores) >= ratio * scores[best])
    k = min(AT_2S, modes.shape[1] - 1)
    slow = int(ok[np.argmin(np.hypot(modes[ok, k, 0], modes[ok, k, 1]))])
    if slow == best:
        return modes
    out = modes.copy()
    out[best] = retime(modes[best], modes[slow])
    return out


class CheckpointPolicy:
    """A trained policy (run or checkpoint directory) stepped through ``StreamingPolicy``.

    ``speed_head``: None (the final modes as they are) or a shorter head of the MIMIC decoder (``I``,
    ``S`` or ``M``, 1, 2 or 4 s): every final mode is re-timed (:func:`retime`) to that head's best
    anchor's pace over its horizon, so the robot takes its path from the 8 s modes and its near-term
    speed from the head that scores near-term displacement directly.

    ``caution``: None (follow the best mode as predicted) or R in (0, 1]: the best mode (the one the
    controller follows) is re-timed to the pace of the slowest final mode, by distance covered in 2 s, among
    those scoring at least R times the best. The path stays the best mode's; only how fast it is driven
    comes from a plausible slower mode, so a stop the policy predicts but scores second is taken."""

    needs_image = True

    def __init__(
        self,
        source: str | os.PathLike[str],
        threads: int | None = None,
        speed_head: str | None = None,
        caution: float | None = None,
    ):
        import torch

        from mimic_core.model.checkpoint import load_checkpoint
        from mimic_core.model.streaming import StreamingPolicy
        from mimic_core.train.predict import resolve_checkpoint

        if threads is not None:
            torch.set_num_threads(int(threads))
        self.checkpoint = resolve_checkpoint(source)
        policy, _anchors, extra = load_checkpoint(self.checkpoint)
        self.stream = StreamingPolicy(policy)
        self.image_size = int(policy.config.image_size)
        self.name = str(Path(source))
        self.config_hash = policy.config.config_hash()
        self.step_count = int(extra.get("step", -1)) if isinstance(extra.get("step"), int) else None
        heads = tuple(getattr(policy.config, "loss_heads", ())) if policy.config.architecture == "mimic" else ()
        if speed_head is not None and (speed_head not in SPEED_HEADS or speed_head not in heads):
            raise ConfigError(
                f"{source}: no head {speed_head!r} to take the speed from (the MIMIC policy's shorter heads: "
                f"{', '.join(SPEED_HEADS)})"
            )
        self.speed_head = speed_head
        self.caution = check_caution(caution, source)

    def reset(self, route: Route | None = None) -> None:
        self.stream.reset()

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if image is None:
            raise ShapeError(f"closed loop: {self.name} reads the camera image, and none was given")
        trajs, scores, _idx = self.stream.step(image, int(t_ns), ego, goal, camera)
        modes = trajs.cpu().numpy().astype(np.float64)
        if self.speed_head is not None:
            out = self.stream.last_output.last
            best = int(out.scores[self.speed_head][0].argmax())
            pace = out.trajs[self.speed_head][0, best].cpu().numpy()
            modes = np.stack([retime(m, pace) for m in modes])
        scores_np = scores.cpu().numpy().astype(np.float64)
        if self.caution is not None:
            modes = cautious(modes, scores_np, self.caution)
        return modes, scores_np


class _NoImage:
    needs_image = False
    image_size = None

    def reset(self, route: Route | None = None) -> None:
        self.route = route


class ConstantVelocityPolicy(_NoImage):
    """The unicycle arc at the robot's current speed and yaw rate."""

    name = "cv"

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        ego = np.asarray(ego, np.float64)
        return constant_velocity(ego[:1], ego[1:2]), np.ones(1)


class GoalLinePolicy(_NoImage):
    """A straight line to the current goal at the nominal speed, stopping at the goal.

    Open loop, the goal line runs at the recorded speed; here the robot's speed
    is the policy's own doing (the controller slows in turns), and feeding it
    back would slow the line a little more at every turn until it stalls. So it
    runs at the routes' cruise speed, or faster if the robot is faster.
    """

    name = "goal-line"

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        ego, goal = np.asarray(ego, np.float64), np.asarray(goal, np.float64)
        v = np.maximum(np.abs(ego[:1]), NOMINAL_SPEED)
        return goal_line(v, goal[:1], goal[1:2], goal[2:3]), np.ones(1)


class StraightPolicy(_NoImage):
    """Straight ahead at the nominal speed, whatever the route does (fails every turn)."""

    name = "straight"

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        t = STEP_S * np.arange(1, STEPS + 1)
        return np.stack([NOMINAL_SPEED * t, 0 * t, 0 * t], -1)[None], np.ones(1)


class StationaryPolicy(_NoImage):
    """Stays where it is."""

    name = "stationary"

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((1, STEPS, 3)), np.ones(1)


class OraclePolicy(_NoImage):
    """Scripted: the route's safe path ahead of the robot at the nominal speed, stopping at the goal.

    It sees the route (not the camera or the people), so it succeeds wherever
    the route is drivable and people keep out of its way.
    """

    name = "oracle"

    def __init__(self, speed: float = NOMINAL_SPEED):
        self.speed = float(speed)
        self.route: Route | None = None
        self._near: int | None = None

    def reset(self, route: Route | None = None) -> None:
        self.route = route
        self._near = None

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if self.route is None:
            raise RuntimeError("oracle: reset(route) before step()")
        path = self.route.path
        x, y, yaw = (float(v) for v in np.asarray(ego, np.float64)[2:5])
        self._near = path.project(x, y, self._near)
        plan = path.plan_ahead(x, y, yaw, float(path.s[self._near]), self.speed, STEPS, STEP_S)
        return plan[None], np.ones(1)


class ExpertPolicy(_NoImage):
    """The privileged expert (:class:`~.expert.ExpertDriver`): the oracle's safe path, slowing and
    stopping for people it reads from the scene; its plan is the label online corrections train on."""

    name = "expert"

    def __init__(self, speed: float = NOMINAL_SPEED, foresight: str = "truth"):
        self.speed = float(speed)
        self.foresight = foresight
        if foresight != "truth":
            self.name = f"expert-{foresight}"
        self.route: Route | None = None
        self._expert: ExpertDriver | None = None
        self._near: int | None = None

    def reset(self, route: Route | None = None) -> None:
        self.route = route
        self._expert = None if route is None else ExpertDriver(route, self.speed, self.foresight)
        self._near = None

    def step(
        self, image: np.ndarray | None, t_ns: int, ego: np.ndarray, goal: np.ndarray, camera: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        if self._expert is None:
            raise RuntimeError("expert: reset(route) before step()")
        v, w, x, y, yaw = (float(e) for e in np.asarray(ego, np.float64))
        plan, self._near = self._expert.plan(RobotState(x, y, yaw, v, w), int(t_ns), self._near)
        return plan[None], np.ones(1)


#: the built-in policies by name (``make_policy``'s specs besides a run or checkpoint directory)
_BUILTINS: dict[str, Callable[[], ClosedLoopPolicy]] = {
    "cv": ConstantVelocityPolicy,
    "goal-line": GoalLinePolicy,
    "oracle": OraclePolicy,
    "expert": ExpertPolicy,
    "expert-observed": lambda: ExpertPolicy(foresight="observed"),
    "straight": StraightPolicy,
    "stationary": StationaryPolicy,
}
BUILTIN_POLICIES = tuple(_BUILTINS)


def make_policy(
    spec: str | os.PathLike[str],
    threads: int | None = None,
    speed_head: str | None = None,
    caution: float | None = None,
) -> ClosedLoopPolicy:
    """The policy named ``spec``: one of ``BUILTIN_POLICIES`` or a run / checkpoint directory (``speed_head``,
    ``caution``: see :class:`CheckpointPolicy`; refused for a built-in policy)."""
    if str(spec) in _BUILTINS:
        if speed_head is not None:
            raise ConfigError(f"{spec}: --speed-from is for a trained policy, {spec} has no heads")
        if caution is not None:
            raise ConfigError(f"{spec}: --cautious is for a trained policy, {spec} has one mode")
        return _BUILTINS[str(spec)]()
    return CheckpointPolicy(spec, threads=threads, speed_head=speed_head, caution=caution)


__all__ = [
    "BUILTIN_POLICIES",
    "CheckpointPolicy",
    "ClosedLoopPolicy",
    "ConstantVelocityPolicy",
    "ExpertPolicy",
    "GoalLinePolicy",
    "OraclePolicy",
    "SPEED_HEADS",
    "StationaryPolicy",
    "StraightPolicy",
    "cautious",
    "make_policy",
    "retime",
]
