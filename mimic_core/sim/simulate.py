"""Synthetic teleoperation logs: :func:`simulate_log` and :func:`simulate_logs`.

One log = one scene (:func:`~mimic_core.sim.world.generate_scene`), one drive
(:func:`~mimic_core.sim.driver.drive`), the pedestrians' sidesteps round the
driven robot (:func:`~mimic_core.sim.clearance.keep_clear`) and one render per camera frame, written
with :class:`~mimic_core.io.writer.LogWriter`:

- fisheye JPEG 20 Hz and its calibration (1 Hz), depth and semantic images
  (optional), odometry 20 Hz (recorded heading, with its quirks), GPS 5 Hz;
- metadata ``mimic.sim`` (robot, camera, mount, seed, world, quirk rates);
- ``/sim/scene``: the scene JSON once at the first frame (re-render with
  ``Scene.from_json`` and :func:`~mimic_core.sim.scene_render.render_scene_images`);
- ``/sim/truth``: one JSON per camera frame at the image time: ``t_ns``,
  ``frame``, ``behavior``, ``abnormal``, ``abnormal_kind``, ``quirks`` (all
  active), ``pose`` (true ego pose in the scene frame, which is also the odometry
  frame: x, y, z, yaw; roll = pitch = 0), ``v``,
  ``w`` (true), ``scene_topic``; its schema and reader are in :mod:`mimic_core.io.truth`.

Deterministic: the same config gives the same bytes of image data.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.geometry import SE3, CameraMount, LocalENU, coco_front_camera
from mimic_core.io import Log, open_log
from mimic_core.io.layout import SCENE_TOPIC
from mimic_core.io.truth import TRUTH_SCHEMA, TRUTH_TOPIC
from mimic_core.parallel import map_logs
from mimic_core.parsing import parse_size
from mimic_core.semantics import CLASS_NAMES
from mimic_core.sim.clearance import keep_clear
from mimic_core.sim.driver import DT_NS, QuirkConfig, SimulatedDrive, behavior_labels, drive
from mimic_core.sim.scene import LIGHTINGS, Scene
from mimic_core.sim.scene_render import SceneRenderer
from mimic_core.sim.world import generate_scene

SIM_VERSION = "9"
"""Part of every log's fingerprint: a log made by an older version is regenerated, not skipped.
2: the camera mounting is also written as metadata "camera_mount"; 3: the reversing quirk covers
every frame of the manoeuvre that moves backwards (the braking back to zero included); 4: the
reported GPS 1-sigma inflates during jumps, lit windows at night are tone-mapped; 6: pedestrians
step aside to keep clear of the robot (:mod:`~mimic_core.sim.clearance`); 7: a ray that meets raised
ground below the raised plane is drawn on the face it enters (a curb ramp's side and back walls
included, found by walking the ground raster), not where it crosses that plane; 8: two to four people per
world walk to and fro across a route leg's sidewalk (yard side to curb), so drives yield to people crossing
their path as the closed loop's routes ask; 9: their walk along the yard side runs along the wall
where a building fronts the sidewalk (:func:`~mimic_core.sim.crossers.crossing_walk`), not inside it."""
ENCODINGS = ("protobuf", "ros2")
START_NS = 1_718_000_000 * 10**9
"""Wall-clock time of the first frame of seed 0 (2024-06-10); each seed (mod 8760) starts an hour later."""


def default_mount() -> CameraMount:
    """The sim robot's front camera: 0.3 m ahead of the centre, Coco height, 3 degrees down."""
    return CameraMount(x=0.3, y=0.0, z=0.456, roll=0.0, pitch=math.radians(3.0), yaw=0.0)


#: the cameras the simulator can write, front first
CAMERAS = ("front", "left", "right", "rear")


def side_mount(name: str, front: CameraMount | None = None) -> CameraMount:
    """The sim robot's camera ``name`` (:data:`CAMERAS`): the front mount's height and tilt, turned to its side
    (left +90 degrees of yaw, right -90, rear 180) at the robot's edge (0.2 m out to the sides, 0.3 m back)."""
    f = front if front is not None else default_mount()
    if name == "front":
        return f
    x, y, yaw = {"left": (0.0, 0.2, math.pi / 2), "right": (0.0, -0.2, -math.pi / 2), "rear": (-0.3, 0.0, math.pi)}[
        name
    ]
    return CameraMount(x=x, y=y, z=f.z, roll=f.roll, pitch=f.pitch, yaw=yaw)


def parse_cameras(text: str) -> tuple[str, ...]:
    """``"front,left"`` -> ("front", "left"): names of :data:`CAMERAS`, each once, the front among them."""
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    bad = [n for n in names if n not in CAMERAS]
    if bad or not names or len(set(names)) != len(names) or "front" not in names:
        raise ConfigError(
            f"cameras: expected a comma-separated list of {', '.join(CAMERAS)} (each once, front among them), "
            f"got {text!r}"
        )
    return tuple(n for n in CAMERAS if n in names)


@dataclass(frozen=True)
class SimConfig:
    """One synthetic log. Validates itself; the bad value is quoted.

    seconds: log length; seed: everything random; encoding: ``protobuf``
    (Foxglove) or ``ros2``; width x height: image size (Coco fisheye scaled);
    lighting: ``day``, ``dusk`` or ``night``; depth: also write depth and
    semantic images; quirks: rates of the real-log quirks; camera_hz: the
    camera's (and depth's, semantics') rate, a divisor of 20 (the state is
    always written at 20 Hz): 5 renders only what the policy's 5 Hz samples
    read, a quarter of the work of the Coco camera's 20. cameras: the cameras
    written (:data:`CAMERAS`, the front among them): each its own image and
    calibration topic and mount (:func:`side_mount`; metadata ``camera_mount:NAME``);
    depth and semantics are the front camera's only.
    """

    seconds: float = 60.0
    seed: int = 0
    encoding: str = "protobuf"
    width: int = 480
    height: int = 270
    lighting: str = "day"
    depth: bool = True
    quirks: QuirkConfig = field(default_factory=QuirkConfig)
    mount: CameraMount = field(default_factory=default_mount)
    jpeg_quality: int = 85
    camera_hz: int = 20
    cameras: tuple[str, ...] = ("front",)

    def __post_init__(self) -> None:
        if not (isinstance(self.seconds, (int, float)) and math.isfinite(self.seconds) and 0 < self.seconds <= 3600):
            raise ConfigError(f"SimConfig: seconds must be in (0, 3600], got {self.seconds!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"SimConfig: seed must be an integer >= 0, got {self.seed!r}")
        if self.encoding not in ENCODINGS:
            raise ConfigError(f"SimConfig: encoding must be one of {ENCODINGS}, got {self.encoding!r}")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not isinstance(v, int) or not 16 <= v <= 4096:
                raise ConfigError(f"SimConfig: {name} must be an integer in [16, 4096], got {v!r}")
        if self.lighting not in LIGHTINGS:
            raise ConfigError(f"SimConfig: lighting must be one of {LIGHTINGS}, got {self.lighting!r}")
        if (
            isinstance(self.camera_hz, bool)
            or not isinstance(self.camera_hz, int)
            or self.camera_hz < 1
            or 20 % self.camera_hz
        ):
            raise ConfigError(f"SimConfig: camera_hz must divide 20 (1, 2, 4, 5, 10 or 20), got {self.camera_hz!r}")
        if (
            not isinstance(self.cameras, tuple)
            or not self.cameras
            or self.cameras[0] != "front"
            or any(c not in CAMERAS for c in self.cameras)
            or len(set(self.cameras)) != len(self.cameras)
        ):
            raise ConfigError(
                f"SimConfig: cameras must be front first, then any of left, right, rear, got {self.cameras!r}"
            )
        if not 1 <= int(self.jpeg_quality) <= 100:
            raise ConfigError(f"SimConfig: jpeg_quality must be in [1, 100], got {self.jpeg_quality!r}")

    @property
    def n_frames(self) -> int:
        """State frames (20 Hz)."""
        return int(round(self.seconds * 1e9 / DT_NS))

    @property
    def camera_frames(self) -> int:
        """Camera frames (``camera_hz``)."""
        every = 20 // self.camera_hz
        return (self.n_frames + every - 1) // every

    @property
    def t0_ns(self) -> int:
        return START_NS + (self.seed % 8760) * 3600 * 10**9

    def fingerprint(self) -> dict[str, str]:
        """What identifies the log's content (kept in its metadata; used to skip complete logs)."""
        return {
            "sim_version": SIM_VERSION,
            "seed": str(self.seed),
            "seconds": repr(float(self.seconds)),
            "encoding": self.encoding,
            "size": f"{self.width}x{self.height}",
            "lighting": self.lighting,
            "depth": str(bool(self.depth)).lower(),
            "quirks": json.dumps(self.quirks.to_dict(), sort_keys=True),
            "mount": json.dumps(self.mount.to_dict(), sort_keys=True),
            "jpeg_quality": str(int(self.jpeg_quality)),
            **({"camera_hz": str(self.camera_hz)} if self.camera_hz != 20 else {}),
            **({"cameras": ",".join(self.cameras)} if self.cameras != ("front",) else {}),
        }

    def mounts(self) -> dict[str, CameraMount]:
        """Each camera's mount (the front's is ``mount``)."""
        return {name: side_mount(name, self.mount) for name in self.cameras}


@dataclass
class SimResult:
    """What :func:`simulate_log` made (or found complete)."""

    path: Path
    frames: int
    skipped: bool
    scene: Scene | None = None
    trajectory: SimulatedDrive | None = None


def encode_jpeg(rgb: np.ndarray, quality: int = 85) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 RGB image (OpenCV's libjpeg, 4:2:0, baseline).

    cv2.cvtColor makes the BGR copy OpenCV wants in a fraction of the time
    ``rgb[..., ::-1]`` takes (a negative-stride view cv2 copies slowly); the
    bytes are the same.
    """
    ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:  # pragma: no cover - cv2 failure
        raise ConfigError("JPEG encoding failed")
    return jpg.tobytes()


def build(config: SimConfig) -> tuple[Scene, SimulatedDrive]:
    """The scene and the drive of a config, without rendering (cheap)."""
    scene = generate_scene(
        config.seed, lighting=config.lighting, route_length_m=config.seconds * 1.7 + 60.0, t0_ns=config.t0_ns
    )
    traj = drive(scene, config.seconds, config.seed, config.quirks)
    keep_clear(scene, traj)  # the people step round the robot as it was driven
    return scene, traj


def truth_messages(scene: Scene, traj: SimulatedDrive) -> list[dict]:
    """The ``/sim/truth`` message of every frame."""
    labels = behavior_labels(traj)
    out = []
    names = list(traj.flags)
    for k in range(len(traj)):
        kind = traj.abnormal_kind(k)
        out.append(
            {
                "t_ns": int(traj.t_ns[k]),
                "frame": k,
                "behavior": labels[k],
                "abnormal": kind is not None,
                "abnormal_kind": kind,
                "quirks": [n for n in names if traj.flags[n][k]],
                "pose": {
                    "x": round(float(traj.x[k]), 5),
                    "y": round(float(traj.y[k]), 5),
                    "z": round(float(traj.z[k]), 5),
                    "yaw": round(float(traj.yaw[k]), 6),
                    "roll": 0.0,
                    "pitch": 0.0,
                },
                "v": round(float(traj.v[k]), 5),
                "w": round(float(traj.w[k]), 5),
                "scene_topic": SCENE_TOPIC,
            }
        )
    return out


def true_pose(traj: SimulatedDrive, k: int) -> SE3:
    """T_world_ego of frame ``k`` (what the image was rendered from)."""
    c, s = math.cos(traj.yaw[k]), math.sin(traj.yaw[k])
    return SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.array([traj.x[k], traj.y[k], traj.z[k]]))


def _is_complete(path: Path, config: SimConfig) -> bool:
    if not path.is_file():
        return False
    try:
        from mcap.reader import make_reader

        with open(path, "rb") as f:
            for md in make_reader(f).iter_metadata():
                if md.name == "mimic.sim":
                    want = config.fingerprint()
                    # the camera rate sits in the fingerprint only when it is not 20 Hz
                    got_hz = md.metadata.get("camera_hz", "20")
                    got_cams = md.metadata.get("cameras", "front")  # so are the cameras, when more than the front
                    return (
                        got_hz == str(config.camera_hz)
                        and got_cams == ",".join(config.cameras)
                        and all(md.metadata.get(k) == v for k, v in want.items())
                    )
    except Exception:
        return False
    return False


def simulate_log(
    path: str | os.PathLike,
    config: SimConfig,
    progress: Callable[[int, int], None] | None = None,
    overwrite: bool = False,
) -> SimResult:
    """Write one synthetic log to ``path`` (atomically); skip it if already complete.

    progress(frames_done, frames_total) is called as frames are written.
    """
    from mimic_core.io.writer import LogWriter

    path = Path(path)
    if not overwrite and _is_complete(path, config):
        return SimResult(path, config.camera_frames, True)
    path.parent.mkdir(parents=True, exist_ok=True)
    scene, traj = build(config)
    camera = coco_front_camera(config.width, config.height)
    renderer = SceneRenderer(camera, config.mount)
    mounts = config.mounts()
    others = {name: SceneRenderer(camera, m) for name, m in mounts.items() if name != "front"}
    truth = truth_messages(scene, traj)
    # odometry and truth share the scene frame; its geodetic origin is in the metadata (origin_lat/lon/alt)
    enu = LocalENU(*scene.geo_origin)
    lat, lon, alt = enu.to_geodetic(traj.gps_enu[:, 0], traj.gps_enu[:, 1], traj.z[traj.gps_idx])
    N = len(traj)
    meta = {
        "robot": "coco-sim",
        "generator": "mimic_core.sim",
        "camera_model": "kannala_brandt",
        "camera": json.dumps(camera.to_dict(), sort_keys=True),
        "camera_height_m": repr(config.mount.z),
        "fps": str(config.camera_hz),
        "world": json.dumps(scene.layout, sort_keys=True),
        "geo_origin": json.dumps(list(scene.geo_origin)),
        "classes": json.dumps(CLASS_NAMES, sort_keys=True),
        "depth_kind": "camera_z_m",
        "events": json.dumps(traj.events),
        "origin_lat": repr(scene.geo_origin[0]),
        "origin_lon": repr(scene.geo_origin[1]),
        "origin_alt": repr(scene.geo_origin[2]),
        "pedestrians": str(len(scene.pedestrians)),
        **config.fingerprint(),
    }
    gps_at = {int(k): i for i, k in enumerate(traj.gps_idx)}
    every = 20 // config.camera_hz
    with LogWriter(path, layout=config.encoding) as w:
        w.add_metadata("mimic.sim", meta)
        # the reader takes the mounting from "camera_mount"; without it a sim log read as the Coco default mount
        w.add_metadata("camera_mount", {k: repr(float(v)) for k, v in config.mount.to_dict().items()})
        for name in others:  # each other camera's mount, read back by Log.mount_of
            w.add_metadata(f"camera_mount:{name}", {k: repr(float(v)) for k, v in mounts[name].to_dict().items()})
        w.write_json(SCENE_TOPIC, int(traj.t_ns[0]), scene.to_dict(), "mimic.sim.Scene")
        for k in range(N):
            t = int(traj.t_ns[k])
            if k % 20 == 0:
                w.write_calibration(t, camera)
                for name in others:
                    w.write_calibration(t, camera, name)
            if k % every == 0:
                rgb, depth, sem = renderer.render_images(scene, true_pose(traj, k), t)
                w.write_image(t, encode_jpeg(rgb, config.jpeg_quality))
                if config.depth:
                    w.write_depth(t, depth)
                    w.write_semantic(t, sem)
                for name, other in others.items():
                    side_rgb = other.render_images(scene, true_pose(traj, k), t)[0]
                    w.write_image(t, encode_jpeg(side_rgb, config.jpeg_quality), camera=name)
            w.write_odometry(
                t,
                float(traj.x[k]),
                float(traj.y[k]),
                float(traj.yaw_rec[k]),
                float(traj.v[k]),
                float(traj.w_rec[k]),
                z=float(traj.z[k]),
            )
            i = gps_at.get(k)
            if i is not None:
                w.write_gps(t, float(lat[i]), float(lon[i]), float(alt[i]), float(traj.gps_std[i]))
            w.write_json(TRUTH_TOPIC, t, truth[k], "mimic.sim.Truth", TRUTH_SCHEMA)
            if progress is not None:
                progress(k + 1, N)
    return SimResult(path, config.camera_frames, False, scene, traj)


def log_seed(seed: int, index: int) -> int:
    """The seed of log ``index`` of a batch made with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0] % 1_000_000_007)


def _simulate_one(job: tuple[str, SimConfig]) -> SimResult:
    """One log in a worker process (the scene and drive stay there: the caller gets the path and count)."""
    res = simulate_log(job[0], job[1])
    return SimResult(res.path, res.frames, res.skipped)


def simulate_logs(
    out_dir: str | os.PathLike,
    n: int,
    seconds: float,
    seed: int = 0,
    encoding: str = "protobuf",
    size: str | tuple[int, int] = (480, 270),
    lighting: str = "day",
    depth: bool = True,
    quirks: QuirkConfig | None = None,
    progress: Callable[[int, int, int], None] | None = None,
    camera_hz: int = 20,
    workers: int = 1,
    cameras: tuple[str, ...] = ("front",),
) -> list[SimResult]:
    """Write ``n`` logs ``out_dir/log_000.mcap`` ... (deterministic in ``seed``).

    lighting: ``day``, ``dusk``, ``night`` or ``mixed`` (a seeded mix). Logs
    already complete with the same settings are skipped. camera_hz: see
    :class:`SimConfig`. workers: logs rendered at once in worker processes (each
    log is the same whatever the number; with several, progress is reported per
    finished log). cameras: see :class:`SimConfig`.
    progress(log_index, frames_done, frames_total).
    """
    if not isinstance(n, int) or n < 1:
        raise ConfigError(f"simulate_logs: n must be an integer >= 1, got {n!r}")
    if lighting not in LIGHTINGS + ("mixed",):
        raise ConfigError(f"simulate_logs: lighting must be day, dusk, night or mixed, got {lighting!r}")
    w, h = parse_size(size) if isinstance(size, str) else size
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mix = np.random.default_rng(np.random.SeedSequence([int(seed), 0x11A7]))
    configs = []
    for i in range(n):
        light = lighting if lighting != "mixed" else str(mix.choice(LIGHTINGS, p=[0.5, 0.25, 0.25]))
        configs.append(
            SimConfig(
                seconds=seconds,
                seed=log_seed(seed, i),
                encoding=encoding,
                width=w,
                height=h,
                lighting=light,
                depth=depth,
                quirks=quirks if quirks is not None else QuirkConfig(),
                camera_hz=camera_hz,
                cameras=tuple(cameras),
            )
        )
    if workers > 1 and n > 1:
        results: list = [None] * n
        jobs = [(str(out / f"log_{i:03d}.mcap"), cfg) for i, cfg in enumerate(configs)]
        for o in map_logs(_simulate_one, jobs, workers=int(workers), name=lambda j: j[0]):
            if not o.ok:
                raise ConfigError(o.error)
            results[o.index] = o.value
            if progress is not None:
                progress(o.index, o.value.frames, o.value.frames)
        return results
    results = []
    for i, cfg in enumerate(configs):
        cb = None if progress is None else (lambda d, t, i=i: progress(i, d, t))
        results.append(simulate_log(out / f"log_{i:03d}.mcap", cfg, cb))
    return results


def load_scene(source: str | os.PathLike | Log) -> Scene:
    """The scene stored in a simulated log's ``/sim/scene`` topic; ``source``: a log's path or an open Log.

    Read through the toolkit's reader, so a damaged log gives its scene if that message survived.
    """
    if not isinstance(source, Log):
        with open_log(source) as log:
            return load_scene(log)
    f = source.file
    ids = [c.id for c in source.channels if c.topic == SCENE_TOPIC]
    for m in f.iter_messages(ids):
        try:
            return Scene.from_json(bytes(m.data).decode("utf-8"))
        except (UnicodeDecodeError, ValueError, KeyError, TypeError) as e:
            raise ConfigError(f"{source.path}: the {SCENE_TOPIC} message does not parse ({type(e).__name__})") from None
    raise ConfigError(f"{source.path}: no readable {SCENE_TOPIC} message (not a simulated log?)")


__all__ = [
    "CAMERAS",
    "SimConfig",
    "SimResult",
    "build",
    "default_mount",
    "encode_jpeg",
    "load_scene",
    "log_seed",
    "parse_cameras",
    "side_mount",
    "simulate_log",
    "simulate_logs",
    "true_pose",
    "truth_messages",
    "SCENE_TOPIC",
]
