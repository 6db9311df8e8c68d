"""Fixtures shared across test folders."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import pytest

# the fleet tests' hand-written index (tests/fleet/fleethelpers.py) serves the query, report and web tests too:
# importable from every folder, whichever test files this run collects
sys.path.insert(0, str(Path(__file__).parent / "fleet"))


@pytest.fixture(scope="session")
def two_log_catalog(tmp_path_factory):
    """catalog.parquet over logs/log_000.mcap and logs/log_001.mcap: two 60 s simulated logs (64x36), the main
    job's two-log case, with enough samples for every split of the policy (time blocks within each log)."""
    from mimic_core.curation import curate
    from mimic_core.sim.simulate import simulate_logs

    d = tmp_path_factory.mktemp("two_logs")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        simulate_logs(d / "logs", 2, 60.0, seed=2, size=(64, 36))
        curate([d / "logs"], d / "catalog.parquet")
    return d / "catalog.parquet"


@pytest.fixture(scope="session")
def local_ray():
    """A local Ray with 2 CPUs for the whole session (starting one costs seconds), shut down at its end;
    `--ray` without an address, and ``backend="ray"``, use it instead of starting their own."""
    from mimic_core.parallel_ray import ray_session

    with ray_session(num_cpus=2) as backend:
        yield backend


@pytest.fixture()
def one_torch_thread():
    """Tiny models run fastest on one thread, and do not fight the machine's other jobs for cores
    (use it with ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


#: the two-camera ROS 2 log of :func:`ros2_two_camera_log`: camera name -> (image topic, calibration topic, size)
ROS2_CAMERAS = {
    "front": ("/front_camera/image_raw/compressed", "/front_camera/camera_info", (64, 48)),
    "left": ("/left_camera/image_raw/compressed", "/left_camera/camera_info", (80, 60)),
}


@pytest.fixture(scope="session")
def ros2_cameras():
    """:data:`ROS2_CAMERAS`, for test modules (``from conftest import`` may find another folder's conftest)."""
    return ROS2_CAMERAS


@pytest.fixture(scope="session")
def ros2_two_camera_log(tmp_path_factory):
    """A 2 s ROS 2 log written by another writer than the toolkit's (``mcap_ros2.writer.Writer``) with two
    cameras named as a ROS 2 robot names them (:data:`ROS2_CAMERAS`: CompressedImage at 10 Hz, a CameraInfo
    at 1 Hz each, plumb-bob front, equidistant left) and nav_msgs/Odometry at 20 Hz. No real file of another
    writer with several cameras is available (the external logs have no camera at all)."""
    import cv2
    import numpy as np
    from mcap_ros2.writer import Writer

    from mimic_core.io.layout import ROS2_MSGDEFS

    path = tmp_path_factory.mktemp("ros2_cameras") / "two_cameras.mcap"
    t0 = 1_700_000_000 * 10**9
    with open(path, "wb") as f:
        w = Writer(f)
        schemas = {
            n: w.register_msgdef(n, ROS2_MSGDEFS[n])
            for n in ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/CameraInfo", "nav_msgs/msg/Odometry")
        }
        for k in range(40):  # 2 s at 20 Hz
            t = t0 + k * 50_000_000
            stamp = {"sec": t // 10**9, "nanosec": t % 10**9}
            if k % 2 == 0:
                for i, (name, (image, info, (width, height))) in enumerate(ROS2_CAMERAS.items()):
                    frame_id = f"{name}_camera_optical_frame"
                    img = np.zeros((height, width, 3), np.uint8)
                    img[..., i] = 60 + 4 * k  # front reddish (BGR blue), left green: each camera its own picture
                    img[: height // 2, :, 2 - i] = 200
                    ok, jpg = cv2.imencode(".jpg", img)
                    assert ok
                    header = {"stamp": stamp, "frame_id": frame_id}
                    msg = {"header": header, "format": "jpeg", "data": jpg.tobytes()}
                    w.write_message(image, schemas["sensor_msgs/msg/CompressedImage"], msg, t, t)
                    if k % 20 == 0:
                        fx = 0.6 * width
                        cal = {
                            "header": header,
                            "height": height,
                            "width": width,
                            "distortion_model": "plumb_bob" if name == "front" else "equidistant",
                            "d": [0.0] * (5 if name == "front" else 4),
                            "k": [fx, 0.0, width / 2, 0.0, fx, height / 2, 0.0, 0.0, 1.0],
                            "r": [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
                            "p": [fx, 0.0, width / 2, 0.0, 0.0, fx, height / 2, 0.0, 0.0, 0.0, 1.0, 0.0],
                            "binning_x": 0,
                            "binning_y": 0,
                            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
                        }
                        w.write_message(info, schemas["sensor_msgs/msg/CameraInfo"], cal, t, t)
            odo = {
                "header": {"stamp": stamp, "frame_id": "odom"},
                "child_frame_id": "base_link",
                "pose": {
                    "pose": {
                        "position": {"x": 0.05 * k, "y": 0.0, "z": 0.0},
                        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                    },
                    "covariance": [0.0] * 36,
                },
                "twist": {
                    "twist": {"linear": {"x": 1.0, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                    "covariance": [0.0] * 36,
                },
            }
            w.write_message("/odom", schemas["nav_msgs/msg/Odometry"], odo, t, t)
        w.finish()
    return path


@pytest.fixture(scope="session")
def sim_cameras_log(tmp_path_factory):
    """A 4 s simulated log at 64x36 with the four cameras (``mimic simulate --cameras front,left,right,rear``),
    the camera at 5 Hz."""
    from mimic_core.sim.simulate import SimConfig, simulate_log

    cfg = SimConfig(seconds=4.0, seed=1, width=64, height=36, camera_hz=5, cameras=("front", "left", "right", "rear"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return simulate_log(tmp_path_factory.mktemp("sim_cameras") / "cameras.mcap", cfg).path
