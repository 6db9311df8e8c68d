"""`SimConfig(cameras=...)`: side and rear fisheyes beside the front one, each its topics, frame and mount."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.geometry import coco_front_camera
from mimic_core.io import adapters, open_log
from mimic_core.sim.scene_render import SceneRenderer
from mimic_core.sim.simulate import SimConfig, build, parse_cameras, side_mount, simulate_log, true_pose

CFG = {"seconds": 4.0, "seed": 1, "width": 64, "height": 36, "camera_hz": 5}


def test_the_default_is_the_front_camera_alone():
    cfg = SimConfig()
    assert cfg.cameras == ("front",) and "cameras" not in cfg.fingerprint()
    assert SimConfig(cameras=("front", "rear")).fingerprint()["cameras"] == "front,rear"
    assert parse_cameras("rear, front,left") == ("front", "left", "rear")
    for bad in ("left", "front,front", "front,top", ""):
        with pytest.raises(ConfigError, match="cameras"):
            parse_cameras(bad)
    with pytest.raises(ConfigError, match="cameras must be front first"):
        SimConfig(cameras=("left", "front"))


def test_each_camera_has_its_topics_calibration_frame_and_mount(sim_cameras_log):
    with open_log(sim_cameras_log) as log:
        assert [c.name for c in log.cameras] == ["front", "left", "right", "rear"]
        for c in log.cameras:
            assert c.image == f"/camera/{c.name}/image" and c.calibration == f"/camera/{c.name}/calibration"
            assert len(log.frames_of(c.name)) == 20  # 4 s at 5 Hz
            assert log.channel(c.calibration).message_count == 4  # 1 Hz
            _, cal = next(iter(log.messages(c.calibration)))
            _, img = next(iter(log.messages(c.image)))
            assert adapters.frame_id(cal) == adapters.frame_id(img) == f"camera_{c.name}"
            cam = log.camera_of(c.name)
            assert (cam.model, cam.width, cam.height) == ("kannala_brandt", 64, 36)
        yaws = {c.name: log.mount_of(c.name).yaw for c in log.cameras}
        assert yaws == pytest.approx({"front": 0.0, "left": math.pi / 2, "right": -math.pi / 2, "rear": math.pi})
        assert log.metadata["camera_mount:left"]["yaw"] == repr(math.pi / 2)
        assert log.mount_of("front") == log.mount  # the front's, from "camera_mount" as before
        assert {r for r in log.roles if r in ("depth", "semantic")} == {"depth", "semantic"}  # the front's only
        assert log.roles["depth"] == "/camera/front/depth"
        assert log.mount_of("rear").z == log.mount.z and log.mount_of("rear").pitch == log.mount.pitch


def test_a_side_camera_sees_the_world_through_its_own_mount(sim_cameras_log):
    """The left camera's frame is the scene rendered from the left mount, not the front's picture."""
    scene, traj = build(SimConfig(**CFG, cameras=("front", "left", "right", "rear")))
    camera = coco_front_camera(64, 36)
    k = 8  # camera frame 8 = state frame 32 at 5 Hz
    state = 4 * k
    renders = {
        name: SceneRenderer(camera, side_mount(name)).render_images(scene, true_pose(traj, state), traj.t_ns[state])[0]
        for name in ("front", "left")
    }
    with open_log(sim_cameras_log) as log:
        got = {name: log.frames_of(name).image(k).astype(np.float64) for name in ("front", "left", "rear")}
        assert int(log.frames_of("left").t_ns[k]) == int(traj.t_ns[state])

    def err(a, b):
        return float(np.abs(a - b.astype(np.float64)).mean())

    assert err(got["left"], renders["left"]) < 6.0  # JPEG noise
    assert err(got["left"], renders["front"]) > 3 * err(got["left"], renders["left"])
    assert err(got["front"], got["left"]) > 10.0 and err(got["rear"], got["left"]) > 10.0


def test_the_ros2_layout_names_cameras_as_the_front(tmp_path):
    path = simulate_log(
        tmp_path / "ros2.mcap",
        SimConfig(seconds=1.0, seed=2, width=32, height=18, encoding="ros2", depth=False, cameras=("front", "left")),
    ).path
    with open_log(path) as log:
        assert [(c.name, c.image, c.calibration) for c in log.cameras] == [
            ("front", "/camera/front/image/compressed", "/camera/front/camera_info"),
            ("left", "/camera/left/image/compressed", "/camera/left/camera_info"),
        ]
        _, cal = next(iter(log.messages("/camera/left/camera_info")))
        assert cal.header.frame_id == "camera_left" and cal.distortion_model == "equidistant"
        assert len(log.frames_of("left")) == len(log.frames) == 20


def test_a_log_of_other_cameras_is_not_taken_for_complete(tmp_path):
    path = tmp_path / "log.mcap"
    simulate_log(path, SimConfig(seconds=0.5, seed=3, width=32, height=18, depth=False))
    assert simulate_log(path, SimConfig(seconds=0.5, seed=3, width=32, height=18, depth=False)).skipped
    again = simulate_log(
        path, SimConfig(seconds=0.5, seed=3, width=32, height=18, depth=False, cameras=("front", "rear"))
    )
    assert not again.skipped
    with open_log(path) as log:
        assert [c.name for c in log.cameras] == ["front", "rear"]
