"""The closed loop itself: a policy drives the simulated robot along one route (:func:`run_route`).

Every 0.2 s (5 Hz) the camera frame is rendered from the robot's *actual*
pose (wherever the previous actions took it) at the current scene time,
JPEG-encoded and decoded as a logged frame is, and resized to the policy's
S x S with area averaging, as the training frame cache does; the policy gets it
with the ego state ``[v, w, x, y, yaw]`` (true speed, yaw rate and pose), the
current route waypoint as its goal ``(d, cos phi, sin phi)`` in the ego frame,
and the camera vector of the simulator's camera and mount. Its best mode is
handed to the pure-pursuit controller, which drives the unicycle for four
20 Hz ticks; the outcome checks (:mod:`.outcomes`) run after every tick.

Routes start with the robot on the route's first pose, already cruising at
the nominal speed (as if in the middle of a drive), so that the baselines that
extrapolate the current motion have motion to extrapolate.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from mimic_core.curation.route_goals import current_waypoint
from mimic_core.errors import ConfigError
from mimic_core.eval.closed_loop.logs import RouteLog
from mimic_core.eval.closed_loop.outcomes import GOAL_RADIUS_M, Progress, time_limit_s
from mimic_core.eval.closed_loop.pedestrians import NOMINAL_SPEED
from mimic_core.eval.closed_loop.policies import ClosedLoopPolicy
from mimic_core.eval.closed_loop.routes import Route
from mimic_core.eval.closed_loop.vehicle import CONTROL_HZ, PurePursuit, RobotState, step_unicycle
from mimic_core.geometry import coco_front_camera
from mimic_core.semantics import CLASS_NAMES
from mimic_core.sim.scene import Scene
from mimic_core.sim.scene_render import SceneRenderer
from mimic_core.sim.simulate import default_mount, encode_jpeg

POLICY_HZ = 5
TICKS_PER_STEP = CONTROL_HZ // POLICY_HZ
STEP_NS = 1_000_000_000 // POLICY_HZ
TICK_NS = 1_000_000_000 // CONTROL_HZ
DEFAULT_RENDER_SIZE = (480, 270)


class RobotCamera:
    """The simulator's front camera on its mount: renders, encodes and prepares the policy's image."""

    def __init__(self, size: tuple[int, int] = DEFAULT_RENDER_SIZE, jpeg_quality: int = 85):
        from mimic_core.train.data import camera_vector

        self.camera = coco_front_camera(int(size[0]), int(size[1]))
        self.mount = default_mount()
        self.renderer = SceneRenderer(self.camera, self.mount)
        self.vector = camera_vector(self.camera, self.mount)
        self.jpeg_quality = int(jpeg_quality)

    def capture(self, scene: Scene, st: RobotState, t_ns: int) -> bytes:
        """JPEG bytes of the view from the robot's pose at ``t_ns``."""
        return self.capture_all(scene, st, t_ns)[0]

    def capture_all(self, scene: Scene, st: RobotState, t_ns: int) -> tuple[bytes, np.ndarray, np.ndarray]:
        """The view from the robot's pose at ``t_ns``: JPEG bytes, and the same view's depth (H, W) camera-z
        metres and semantic classes (H, W) uint8, as the simulator writes them (one render gives all three)."""
        rgb, depth, sem = self.renderer.render_images(scene, (st.x, st.y, st.yaw), int(t_ns))
        return encode_jpeg(rgb, self.jpeg_quality), depth, sem

    @staticmethod
    def policy_image(jpeg: bytes, size: int) -> np.ndarray:
        """(3, S, S) uint8 RGB, decoded and resized with area averaging."""
        bgr = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
        rgb = cv2.cvtColor(cv2.resize(bgr, (size, size), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
        return np.ascontiguousarray(rgb.transpose(2, 0, 1))


def goal_in_ego(st: RobotState, goal_xy: np.ndarray) -> np.ndarray:
    """(3,) ``[d, cos phi, sin phi]`` of a world point in the robot's ego frame."""
    c, s = math.cos(st.yaw), math.sin(st.yaw)
    dx, dy = float(goal_xy[0]) - st.x, float(goal_xy[1]) - st.y
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    d = math.hypot(ex, ey)
    return np.array([d, ex / d, ey / d] if d > 1e-6 else [0.0, 1.0, 0.0], np.float32)


@dataclass
class RouteResult:
    """What happened on one route (``describe()`` is its results.json entry)."""

    route: dict
    outcome: str
    detail: str | None
    time_s: float
    distance_m: float
    shortest_m: float
    steps: int
    interventions: list = field(default_factory=list)
    encounters: list = field(default_factory=list)  # per crossing pedestrian: {"pedestrian", "s", "met", "hit"}
    person_collisions: int = 0
    timing_ms: dict = field(default_factory=dict)
    poses: np.ndarray | None = None  # (N, 4) t s since the start, x, y, yaw per control tick (not in describe())

    @property
    def success(self) -> bool:
        return self.outcome == "reached"

    @property
    def spl(self) -> float:
        return float(self.shortest_m / max(self.distance_m, self.shortest_m)) if self.success else 0.0

    def describe(self) -> dict:
        return {
            "route": self.route,
            "outcome": self.outcome,
            "detail": self.detail,
            "time_s": round(self.time_s, 3),
            "distance_m": round(self.distance_m, 3),
            "shortest_m": round(self.shortest_m, 3),
            "spl": round(self.spl, 4),
            "steps": self.steps,
            "interventions": self.interventions,
            "encounters": self.encounters,
            "person_collisions": self.person_collisions,
            "timing_ms": self.timing_ms,
        }


class _Clock:
    """Per-step wall time of rendering, the policy and control (milliseconds, summed)."""

    def __init__(self):
        self.total = {"render": 0.0, "policy": 0.0, "control": 0.0}
        self.steps = 0

    def add(self, part: str, t0: float) -> float:
        now = time.perf_counter()
        self.total[part] += (now - t0) * 1e3
        return now

    def means(self) -> dict:
        n = max(self.steps, 1)
        return {k: round(v / n, 3) for k, v in self.total.items()}


def run_route(
    policy: ClosedLoopPolicy,
    route: Route,
    camera: RobotCamera | None = None,
    log: RouteLog | None = None,
    interventions: bool | None = None,
) -> RouteResult:
    """Drive ``route`` with ``policy``; ``log``: a :class:`~.logs.RouteLog` to record into, or None.

    interventions: put the robot back and go on after a failure (default: for
    long routes) instead of ending the route.
    """
    try:
        return _run(
            policy, route, camera, log, route.length_class == "long" if interventions is None else bool(interventions)
        )
    except BaseException:
        if log is not None:
            log.abort()
        raise


def _run(
    policy: ClosedLoopPolicy, route: Route, camera: RobotCamera | None, log: RouteLog | None, intervene: bool
) -> RouteResult:
    """One drive: a policy step every 0.2 s until the route ends (reached, or failed without
    interventions) or its time limit runs out."""
    drive = _Drive(policy, route, camera, log, intervene)
    for k in range(drive.n_steps):
        t_ns = drive.t0_ns + k * STEP_NS
        tic = drive.plan(k, t_ns)
        ended = drive.follow_plan(t_ns)
        drive.clock.add("control", tic)
        drive.clock.steps += 1
        drive.result.steps = k + 1
        if ended:
            break
    return drive.finish()


class _Drive:
    """One route's drive in progress: the robot's state, its progress along the route, the controller,
    the pedestrians met, and the :class:`RouteResult` being filled in (``log``: a RouteLog or None)."""

    def __init__(
        self, policy: ClosedLoopPolicy, route: Route, camera: RobotCamera | None, log: RouteLog | None, intervene: bool
    ):
        self.need_frames = policy.needs_image or log is not None
        if self.need_frames and camera is None:
            camera = RobotCamera()
        self.policy, self.route, self.camera, self.log, self.intervene = policy, route, camera, log, intervene
        self.t0_ns = int(route.scene.t0_ns)
        self.st = RobotState(*route.start_pose, v=NOMINAL_SPEED)
        self.progress = Progress(route.path)
        self.controller = PurePursuit()
        policy.reset(route)
        limit_s = time_limit_s(route.length, NOMINAL_SPEED)
        self.n_steps = int(math.ceil(limit_s * POLICY_HZ))
        self.clock = _Clock()
        self.distance = 0.0
        self.wp = 0
        self.result = RouteResult(
            route=route.describe(),
            outcome="time_out",
            detail=None,
            time_s=limit_s,
            distance_m=0.0,
            shortest_m=route.length,
            steps=0,
        )
        self.encounters = {
            i: {"pedestrian": i, "s": round(s, 3), "met": False, "hit": False} for i, s in route.crossing_pedestrians
        }
        self.poses = [(0.0, self.st.x, self.st.y, self.st.yaw)]
        if log is not None:
            assert camera is not None  # made above: a log needs frames
            log.begin(route, policy, camera, self.st, self.t0_ns)

    def plan(self, k: int, t_ns: int) -> float:
        """Step ``k`` of the policy at ``t_ns``: render, ask the policy, hand its best mode to the
        controller; returns the clock's time after the policy (the control time is measured from it)."""
        route, st, camera = self.route, self.st, self.camera
        tic = time.perf_counter()
        self.wp = _current_waypoint(route, self.progress, st, self.wp)
        goal = goal_in_ego(st, route.waypoints[self.wp])
        image: np.ndarray | None = None
        jpeg: bytes | None = None
        depth: np.ndarray | None = None
        sem: np.ndarray | None = None
        if self.need_frames:
            assert camera is not None  # __init__ makes one whenever frames are needed
            if self.log is not None and self.log.scene_images:
                jpeg, depth, sem = camera.capture_all(route.scene, st, t_ns)
            else:
                jpeg = camera.capture(route.scene, st, t_ns)
            if self.policy.needs_image:
                size = self.policy.image_size
                if size is None:
                    raise ConfigError(f"closed loop: policy {self.policy.name} reads images but has no image_size")
                image = camera.policy_image(jpeg, size)
        tic = self.clock.add("render", tic)
        camera_vector = camera.vector if camera is not None else np.zeros(16, np.float32)
        trajs, scores = self.policy.step(image, t_ns, st.ego(), goal, camera_vector)
        tic = self.clock.add("policy", tic)
        best = int(np.argmax(scores))
        self.controller.set_plan(trajs[best], st)
        if self.log is not None:
            assert jpeg is not None  # a log needs frames (need_frames)
            self.log.step(
                t_ns, k, jpeg, st, goal, route.waypoints[self.wp], trajs, scores, best, depth=depth, semantic=sem
            )
        return tic

    def follow_plan(self, t_ns: int) -> bool:
        """The controller's ticks until the next policy step; True when the route ended. After an
        intervention the remaining ticks are skipped: a fresh policy step from the new pose."""
        for j in range(TICKS_PER_STEP):
            t_tick = t_ns + (j + 1) * TICK_NS
            t_s = (t_tick - self.t0_ns) * 1e-9
            event, detail = self._tick(t_tick, t_s)
            if event is None:
                continue
            if event == "reached" or not self.intervene:
                self.result.outcome, self.result.detail, self.result.time_s = event, detail, t_s
                return True
            self._intervention(event, detail, t_tick, t_s)
            return False
        return False

    def _tick(self, t_tick: int, t_s: float) -> tuple[str | None, str | None]:
        """One 20 Hz control tick: move, update progress and encounters; (outcome or None, detail)."""
        v_cmd, w_cmd = self.controller.command(self.st)
        nxt = step_unicycle(self.st, v_cmd, w_cmd)
        self.distance += math.hypot(nxt.x - self.st.x, nxt.y - self.st.y)
        st = self.st = nxt
        self.progress.update(st.x, st.y, t_s)
        event, detail, ped = _event(self.route, st, t_tick, self.progress, t_s)
        for i, s_c in self.route.crossing_pedestrians:
            if self.progress.s >= s_c:
                self.encounters[i]["met"] = True
        if ped is not None:
            self.result.person_collisions += 1
            if ped in self.encounters:
                self.encounters[ped]["met"] = self.encounters[ped]["hit"] = True
        self.poses.append((t_s, st.x, st.y, st.yaw))
        if self.log is not None:
            self.log.tick(t_tick, st)
        return event, detail

    def _intervention(self, event: str, detail: str | None, t_tick: int, t_s: float) -> None:
        """Put the robot back on the safe path (:func:`_intervene`), record why, restart the policy."""
        st = self.st = _intervene(self.route, self.progress, self.st, t_tick)
        self.result.interventions.append(
            {"t_s": round(t_s, 3), "cause": event, "detail": detail, "s": round(self.progress.s, 3)}
        )
        self.progress.restart_clock(t_s)
        self.controller = PurePursuit()
        self.policy.reset(self.route)
        self.poses.append((t_s + 1e-9, st.x, st.y, st.yaw))
        if self.log is not None:
            self.log.event(t_tick, {"intervention": event, "detail": detail, "t_s": round(t_s, 3)})
            self.log.tick(t_tick + 1, st)

    def finish(self) -> RouteResult:
        result = self.result
        result.distance_m = self.distance
        result.encounters = list(self.encounters.values())
        result.timing_ms = self.clock.means()
        result.poses = np.array(self.poses, np.float64)
        if self.log is not None:
            self.log.finish(result, self.t0_ns + int(round(result.time_s * 1e9)) + 1)
        return result


def _current_waypoint(route: Route, progress: Progress, st: RobotState, wp: int) -> int:
    """The waypoint to head for (:func:`~mimic_core.curation.route_goals.current_waypoint`)."""
    return current_waypoint(progress.s, st.x, st.y, route.waypoints, route.waypoint_s, wp)


def _event(route: Route, st: RobotState, t_ns: int, progress: Progress, t_s: float):
    """(outcome or None, detail, index of a pedestrian hit or None) after one tick."""
    kind, ped = route.collider.hit(st.x, st.y, st.yaw, t_ns)
    if kind is not None:
        return "collision", kind, ped
    if not bool(route.collider.walkable(st.x, st.y)):
        cls = int(route.scene.ground_class(st.x, st.y))
        return "left_walkable", CLASS_NAMES.get(cls, str(cls)).lower(), None
    goal = route.goal
    if math.hypot(goal[0] - st.x, goal[1] - st.y) <= GOAL_RADIUS_M:
        return "reached", None, None
    if progress.stalled(t_s):
        return "stalled", None, None
    return None, None, None


def _intervene(route: Route, progress: Progress, st: RobotState, t_ns: int) -> RobotState:
    """The nearest safe-path pose at or after the robot's, clear of people now, moving at the nominal
    speed again (as at the start: a policy that extrapolates its motion would never move off rest)."""
    path = route.path
    i = path.project(st.x, st.y, progress.index)
    for j in range(i, len(path.xy), 5):
        x, y = path.xy[j]
        if route.collider.person_hit(float(x), float(y), float(path.yaw[j]), t_ns) is None:
            i = j
            break
    progress.index = i
    return RobotState(float(path.xy[i, 0]), float(path.xy[i, 1]), float(path.yaw[i]), v=NOMINAL_SPEED, w=0.0)


__all__ = ["DEFAULT_RENDER_SIZE", "POLICY_HZ", "RobotCamera", "RouteResult", "goal_in_ego", "run_route"]
