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
from mimic_core.eval.closed_loop.outcomes import GOAL_RADIUS_M, Progress, time_limit_s
from mimic_core.eval.closed_loop.pedestrians import NOMINAL_SPEED
from mimic_core.eval.closed_loop.routes import Route
from mimic_core.eval.closed_loop.vehicle import CONTROL_HZ, PurePursuit, RobotState, step_unicycle

POLICY_HZ = 5
TICKS_PER_STEP = CONTROL_HZ // POLICY_HZ
STEP_NS = 1_000_000_000 // POLICY_HZ
TICK_NS = 1_000_000_000 // CONTROL_HZ
DEFAULT_RENDER_SIZE = (480, 270)


class RobotCamera:
    """The simulator's front camera on its mount: renders, encodes and prepares the policy's image."""

    def __init__(self, size: tuple[int, int] = DEFAULT_RENDER_SIZE, jpeg_quality: int = 85):
        from mimic_core.geometry import coco_front_camera
        from mimic_core.sim.scene_render import SceneRenderer
        from mimic_core.sim.simulate import default_mount
        from mimic_core.train.data import camera_vector

        self.camera = coco_front_camera(int(size[0]), int(size[1]))
        self.mount = default_mount()
        self.renderer = SceneRenderer(self.camera, self.mount)
        self.vector = camera_vector(self.camera, self.mount)
        self.jpeg_quality = int(jpeg_quality)

    def capture(self, scene, st: RobotState, t_ns: int) -> bytes:
        """JPEG bytes of the view from the robot's pose at ``t_ns``."""
        from mimic_core.sim.simulate import encode_jpeg

        rgb, _depth, _sem = self.renderer.render_images(scene, (st.x, st.y, st.yaw), int(t_ns))
        return encode_jpeg(rgb, self.jpeg_quality)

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
    policy, route: Route, camera: RobotCamera | None = None, log=None, interventions: bool | None = None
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


def _run(policy, route: Route, camera: RobotCamera | None, log, intervene: bool) -> RouteResult:
    need_frames = policy.needs_image or log is not None
    if need_frames and camera is None:
        camera = RobotCamera()
    t0_ns = int(route.scene.t0_ns)
    st = RobotState(*route.start_pose, v=NOMINAL_SPEED)
    progress = Progress(route.path)
    controller = PurePursuit()
    policy.reset(route)
    limit_s = time_limit_s(route.length, NOMINAL_SPEED)
    n_steps = int(math.ceil(limit_s * POLICY_HZ))
    clock = _Clock()
    distance = 0.0
    wp = 0
    result = RouteResult(
        route=route.describe(),
        outcome="time_out",
        detail=None,
        time_s=limit_s,
        distance_m=0.0,
        shortest_m=route.length,
        steps=0,
    )
    enc = {i: {"pedestrian": i, "s": round(s, 3), "met": False, "hit": False} for i, s in route.crossing_pedestrians}
    if log is not None:
        log.begin(route, policy, camera, st, t0_ns)
    poses = [(0.0, st.x, st.y, st.yaw)]
    done = False
    for k in range(n_steps):
        t_ns = t0_ns + k * STEP_NS
        tic = time.perf_counter()
        wp = _current_waypoint(route, progress, st, wp)
        goal = goal_in_ego(st, route.waypoints[wp])
        image, jpeg = None, None
        if need_frames:
            jpeg = camera.capture(route.scene, st, t_ns)
            if policy.needs_image:
                image = camera.policy_image(jpeg, policy.image_size)
        tic = clock.add("render", tic)
        trajs, scores = policy.step(
            image, t_ns, st.ego(), goal, camera.vector if camera is not None else np.zeros(16, np.float32)
        )
        tic = clock.add("policy", tic)
        best = int(np.argmax(scores))
        controller.set_plan(trajs[best], st)
        if log is not None:
            log.step(t_ns, k, jpeg, st, goal, route.waypoints[wp], trajs, scores, best)
        for j in range(TICKS_PER_STEP):
            v_cmd, w_cmd = controller.command(st)
            nxt = step_unicycle(st, v_cmd, w_cmd)
            distance += math.hypot(nxt.x - st.x, nxt.y - st.y)
            st = nxt
            t_tick = t_ns + (j + 1) * TICK_NS
            t_s = (t_tick - t0_ns) * 1e-9
            progress.update(st.x, st.y, t_s)
            event, detail, ped = _event(route, st, t_tick, progress, t_s)
            for i, s_c in route.crossing_pedestrians:
                if progress.s >= s_c:
                    enc[i]["met"] = True
            if ped is not None:
                result.person_collisions += 1
                if ped in enc:
                    enc[ped]["met"] = enc[ped]["hit"] = True
            poses.append((t_s, st.x, st.y, st.yaw))
            if log is not None:
                log.tick(t_tick, st)
            if event is None:
                continue
            if event == "reached" or not intervene:
                result.outcome, result.detail, result.time_s = event, detail, t_s
                done = True
                break
            st = _intervene(route, progress, st, t_tick)
            result.interventions.append(
                {"t_s": round(t_s, 3), "cause": event, "detail": detail, "s": round(progress.s, 3)}
            )
            progress.restart_clock(t_s)
            controller = PurePursuit()
            policy.reset(route)
            poses.append((t_s + 1e-9, st.x, st.y, st.yaw))
            if log is not None:
                log.event(t_tick, {"intervention": event, "detail": detail, "t_s": round(t_s, 3)})
                log.tick(t_tick + 1, st)
            break  # a fresh policy step from the new pose
        clock.add("control", tic)
        clock.steps += 1
        result.steps = k + 1
        if done:
            break
    result.distance_m = distance
    result.encounters = list(enc.values())
    result.timing_ms = clock.means()
    result.poses = np.array(poses, np.float64)
    if log is not None:
        log.finish(result, t0_ns + int(round(result.time_s * 1e9)) + 1)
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
        from mimic_core.semantics import CLASS_NAMES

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
