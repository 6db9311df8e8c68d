"""A closed-loop route as an MCAP log in the toolkit's layout (``--save-logs``): :class:`RouteLog`.

What it holds (protobuf layout, see docs/log-layout.md for the standard topics):

- ``/camera/front/image`` at 5 Hz: the frames the policy saw, as rendered from
  the robot's actual pose (JPEG); ``/camera/front/calibration`` at 1 Hz;
- ``/camera/front/depth`` (16UC1 millimetres along the optical axis) and
  ``/camera/front/semantic`` (mono8 class ids) at 5 Hz, the same render's, in
  the simulator's layout (metadata ``depth_kind = camera_z_m``), so that
  ``mimic index`` measures the scene of a drive as of a simulated log
  (``scene_images=False``, and logs saved before they were added, have none:
  their index rows have null scene columns);
- ``/robot/odometry`` at 20 Hz: the robot's true pose, speed and yaw rate,
  where the controller put it (an intervention shows as a jump);
- ``/sim/scene`` once: the route's world with its people, so the log re-renders;
- ``/closed_loop/step`` (JSON) per policy step: ``step``, ``t_ns``, ``pose``
  ``[x, y, yaw]``, ``ego`` (the 5 inputs), ``goal`` (``[d, cos phi, sin phi]``
  in the ego frame) and ``goal_xy`` (world), ``modes`` (M, T, 3) every final
  mode in that step's ego frame, ``scores`` (M,), ``chosen`` (the mode followed);
- ``/closed_loop/event`` (JSON): each intervention;
- ``/closed_loop/outcome`` (JSON) once at the end: the route's results entry;
- metadata ``mimic.closed_loop`` (policy, route as JSON), ``mimic.closed_loop.outcome``
  (outcome, detail, time, distance, SPL, interventions, ``end_ns``: the outcome's
  log time) and ``camera_mount``.

The file is written atomically; a route that fails midway leaves no file.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mimic_core.io.layout import EVENT_TOPIC, OUTCOME_TOPIC, SCENE_TOPIC, STEP_TOPIC
from mimic_core.semantics import CLASS_NAMES

if TYPE_CHECKING:
    from mimic_core.eval.closed_loop.policies import ClosedLoopPolicy
    from mimic_core.eval.closed_loop.routes import Route
    from mimic_core.eval.closed_loop.runner import RobotCamera, RouteResult
    from mimic_core.eval.closed_loop.vehicle import RobotState
    from mimic_core.io.log import Log
    from mimic_core.io.writer import LogWriter

STEP_SCHEMA = {
    "type": "object",
    "properties": {
        "step": {"type": "integer"},
        "t_ns": {"type": "integer"},
        "pose": {"type": "array", "items": {"type": "number"}},
        "ego": {"type": "array", "items": {"type": "number"}},
        "goal": {"type": "array", "items": {"type": "number"}},
        "goal_xy": {"type": "array", "items": {"type": "number"}},
        "modes": {"type": "array"},
        "scores": {"type": "array", "items": {"type": "number"}},
        "chosen": {"type": "integer"},
    },
}


def _r(a: npt.ArrayLike, nd: int = 4) -> Any:
    return np.round(np.asarray(a, np.float64), nd).tolist()


class RouteLog:
    """Records one route into ``path`` (see the module docstring); the runner calls it. ``scene_images``:
    also the depth and semantic images of every frame (the runner renders them with the frame)."""

    def __init__(self, path: str | Path, scene_images: bool = True):
        self.path = Path(path)
        self.scene_images = bool(scene_images)
        self._w: LogWriter | None = None
        self._last_calib: int | None = None

    def _writer(self) -> LogWriter:
        if self._w is None:
            raise RuntimeError(f"{self.path}: the route log is not open (begin() first, and not after finish())")
        return self._w

    def begin(self, route: Route, policy: ClosedLoopPolicy, camera: RobotCamera, st: RobotState, t0_ns: int) -> None:
        from mimic_core.io.writer import LogWriter

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._camera = camera
        self._scene = route.scene
        self._w = w = LogWriter(self.path, layout="protobuf")
        w.add_metadata(
            "mimic.closed_loop",
            {
                "generator": "mimic_core.eval.closed_loop",
                "policy": str(policy.name),
                "route": json.dumps(route.describe()),
                "fps": "5",
                "odometry_hz": "20",
                "depth": str(self.scene_images).lower(),
                "depth_kind": "camera_z_m",
                "classes": json.dumps(CLASS_NAMES, sort_keys=True),
            },
        )
        w.add_metadata("camera_mount", {k: repr(float(v)) for k, v in camera.mount.to_dict().items()})
        w.write_json(SCENE_TOPIC, int(t0_ns), route.scene.to_dict(), "mimic.sim.Scene")
        self.tick(int(t0_ns), st)

    def step(
        self,
        t_ns: int,
        k: int,
        jpeg: bytes,
        st: RobotState,
        goal: np.ndarray,
        goal_xy: np.ndarray,
        trajs: np.ndarray,
        scores: np.ndarray,
        chosen: int,
        *,
        depth: np.ndarray | None = None,
        semantic: np.ndarray | None = None,
    ) -> None:
        w = self._writer()
        if self._last_calib is None or t_ns - self._last_calib >= 1_000_000_000:
            w.write_calibration(t_ns, self._camera.camera)
            self._last_calib = t_ns
        w.write_image(t_ns, jpeg)
        if self.scene_images and depth is not None and semantic is not None:
            w.write_depth(t_ns, depth)
            w.write_semantic(t_ns, semantic)
        w.write_json(
            STEP_TOPIC,
            t_ns,
            {
                "step": int(k),
                "t_ns": int(t_ns),
                "pose": _r([st.x, st.y, st.yaw], 5),
                "ego": _r(st.ego(), 5),
                "goal": _r(goal),
                "goal_xy": _r(goal_xy),
                "modes": _r(trajs),
                "scores": _r(scores, 5),
                "chosen": int(chosen),
            },
            "mimic.closed_loop.Step",
            STEP_SCHEMA,
        )

    def tick(self, t_ns: int, st: RobotState) -> None:
        w = self._writer()
        z = float(self._scene.ground_height(st.x, st.y))
        w.write_odometry(int(t_ns), st.x, st.y, st.yaw, st.v, st.w, z=z)

    def event(self, t_ns: int, obj: dict[str, Any]) -> None:
        self._writer().write_json(EVENT_TOPIC, int(t_ns), obj, "mimic.closed_loop.Event")

    def finish(self, result: RouteResult, t_end_ns: int) -> None:
        w = self._writer()
        d = result.describe()
        w.write_json(OUTCOME_TOPIC, int(t_end_ns), d, "mimic.closed_loop.Outcome")
        w.add_metadata(
            "mimic.closed_loop.outcome",
            {
                "outcome": result.outcome,
                "detail": str(result.detail),
                "time_s": repr(round(result.time_s, 3)),
                "distance_m": repr(round(result.distance_m, 3)),
                "spl": repr(round(result.spl, 4)),
                "interventions": str(len(result.interventions)),
                "end_ns": str(int(t_end_ns)),
            },
        )
        w.close()
        self._w = None

    def abort(self) -> None:
        if self._w is not None:
            self._w.abort()
            self._w = None


def read_steps(log: Log) -> list[dict[str, Any]]:
    """The ``/closed_loop/step`` messages of an open :class:`~mimic_core.io.Log`, in time order."""
    ids = [c.id for c in log.channels if c.topic == STEP_TOPIC]
    return [json.loads(bytes(m.data)) for m in log.file.iter_messages(ids)]


def read_outcome(log: Log) -> dict[str, Any] | None:
    """The ``/closed_loop/outcome`` message of an open log (None if the log has none)."""
    ids = [c.id for c in log.channels if c.topic == OUTCOME_TOPIC]
    for m in log.file.iter_messages(ids):
        return json.loads(bytes(m.data))
    return None


__all__ = ["EVENT_TOPIC", "OUTCOME_TOPIC", "RouteLog", "STEP_TOPIC", "read_outcome", "read_steps"]
