"""Several cameras in one log: each image topic a camera, paired with its calibration, one of them selected."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.io import open_log
from mimic_core.io.layout import TOPICS
from mimic_core.io.roles import CameraStream, TopicInfo, detect_cameras, detect_roles

JPEG, RAW, CAL = "sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image", "sensor_msgs/msg/CameraInfo"


def _topics(*pairs, count: int = 10) -> list[TopicInfo]:
    return [TopicInfo(t, s, count, True) for t, s in pairs]


def test_a_ros2_robot_of_four_cameras():
    topics = _topics(
        *[(f"/{side}_camera/image_raw/compressed", JPEG) for side in ("rear", "left", "front", "right")],
        *[(f"/{side}_camera/camera_info", CAL) for side in ("left", "right", "front", "rear")],
        ("/odom", "nav_msgs/msg/Odometry"),
    )
    cams = detect_cameras(topics)
    assert cams == [
        CameraStream(side, f"/{side}_camera/image_raw/compressed", f"/{side}_camera/camera_info")
        for side in ("front", "left", "right", "rear")
    ]
    roles = detect_roles(topics)
    assert (
        roles["camera"] == "/front_camera/image_raw/compressed" and roles["calibration"] == "/front_camera/camera_info"
    )
    assert roles["camera:rear"] == "/rear_camera/image_raw/compressed"
    assert roles["calibration:left"] == "/left_camera/camera_info"
    left = detect_roles(topics, camera="left")
    assert left["camera"] == "/left_camera/image_raw/compressed" and left["calibration"] == "/left_camera/camera_info"
    assert left["odometry"] == "/odom"


def test_the_toolkits_own_layouts_pair_by_prefix():
    for layout in ("protobuf", "ros2"):
        t = TOPICS[layout]
        topics = _topics(
            (t["camera"], JPEG),
            (t["calibration"], CAL),
            (t["camera"].replace("front", "left"), JPEG),
            (t["calibration"].replace("front", "left"), CAL),
            (t["depth"], RAW),
            (t["semantic"], RAW),
        )
        assert [(c.name, c.image, c.calibration) for c in detect_cameras(topics)] == [
            ("front", t["camera"], t["calibration"]),
            ("left", t["camera"].replace("front", "left"), t["calibration"].replace("front", "left")),
        ]
        assert {"depth", "semantic"} <= set(detect_roles(topics))
        # the front camera's depth and semantics do not fit the left camera's frames
        left = detect_roles(topics, camera="left")
        assert "depth" not in left and "semantic" not in left
        assert detect_roles(topics, camera="front") == detect_roles(topics)


def test_single_camera_logs_keep_their_roles():
    """The plain roles of a log of one camera are what they were before cameras had names."""
    cases = [
        # (topics, camera, calibration, name)
        ([("/camera/front/image", JPEG), ("/camera/front/calibration", CAL)], "/camera/front/image", "front"),
        ([("/cam/image", JPEG), ("/info", CAL)], "/cam/image", "cam"),  # one and one: theirs, whatever the names
        ([("/image_raw", RAW), ("/image_raw/compressed", JPEG), ("/camera_info", CAL)], "/image_raw/compressed", None),
        ([("/usb_cam/image_raw", RAW)], "/usb_cam/image_raw", "usb_cam"),
    ]
    for pairs, camera, name in cases:
        topics = _topics(*pairs)
        roles = detect_roles(topics)
        assert roles["camera"] == camera, pairs
        cams = detect_cameras(topics)
        assert len(cams) == 1 and cams[0].image == camera, cams
        if name is not None:
            assert cams[0].name == name
        assert roles[f"camera:{cams[0].name}"] == camera
        cal = [t for t, s in pairs if s == CAL]
        assert roles.get("calibration") == (cal[0] if cal else None) == cams[0].calibration


def test_a_calibration_of_another_side_is_not_paired():
    topics = _topics(("/camera/front/image", JPEG), ("/camera/left/image", JPEG), ("/camera/front/calibration", CAL))
    cams = {c.name: c for c in detect_cameras(topics)}
    assert cams["front"].calibration == "/camera/front/calibration" and cams["left"].calibration is None
    left = detect_roles(topics, camera="left")
    assert left["camera"] == "/camera/left/image" and "calibration" not in left  # not the front's


def test_names_without_a_side_word_and_clashes():
    topics = _topics(("/cam_a/image", JPEG), ("/cam_b/image", JPEG), ("/x/front/image", JPEG), ("/y/front/image", JPEG))
    assert [c.name for c in detect_cameras(topics)] == ["cam_a", "cam_b", "x_front", "y_front"]


def test_an_unknown_camera_is_an_error_naming_the_cameras():
    topics = _topics(("/camera/front/image", JPEG), ("/camera/rear/image", JPEG))
    with pytest.raises(ConfigError, match=r"no camera 'top' \(cameras: front, rear\)"):
        detect_roles(topics, camera="top")
    with pytest.raises(ConfigError, match=r"no camera 'front' \(cameras: none\)"):
        detect_roles(_topics(("/odom", "nav_msgs/msg/Odometry")), camera="front")


def test_a_cameras_own_role_can_be_overridden():
    topics = _topics(("/camera/front/image", JPEG), ("/camera/left/image", JPEG), ("/other", JPEG))
    assert detect_roles(topics, {"camera:left": "/other"})["camera:left"] == "/other"
    with pytest.raises(ConfigError, match="unknown topic role"):
        detect_roles(topics, {"camera:": "/other"})


def test_a_two_camera_log_of_another_writer(ros2_two_camera_log, ros2_cameras):
    with open_log(ros2_two_camera_log) as log:
        assert log.file.header_library != "mimic-toolkit"
        assert [(c.name, c.image, c.calibration) for c in log.cameras] == [
            (name, image, info) for name, (image, info, _) in ros2_cameras.items()
        ]
        assert log.camera_name == "front" and log.other_cameras == ["left"]
        for name, (_, _, (width, height)) in ros2_cameras.items():
            cam = log.camera_of(name)
            assert (cam.width, cam.height) == (width, height)
            assert len(log.frames_of(name)) == 20
        assert log.camera_of("front").model == "pinhole" and log.camera_of("left").model == "kannala_brandt"
        # no mount recorded: the Coco default, a side camera turned to its side
        assert log.mount_of("front").yaw == 0.0 and log.mount_of("left").yaw == pytest.approx(math.pi / 2)
        front, left = log.frames_of("front").image(5), log.frames_of("left").image(5)
        assert front.shape == (48, 64, 3) and left.shape == (60, 80, 3)
    with open_log(ros2_two_camera_log, camera="left") as log:
        assert log.roles["camera"] == "/left_camera/image_raw/compressed" and log.camera_name == "left"
        assert log.camera.width == 80 and log.mount.yaw == pytest.approx(math.pi / 2)
        assert np.array_equal(log.frames.image(5), left)
        assert log.other_cameras == ["front"]
    with pytest.raises(ConfigError, match=rf"^{ros2_two_camera_log}: no camera 'rear' \(cameras: front, left\)$"):
        open_log(ros2_two_camera_log, camera="rear")
