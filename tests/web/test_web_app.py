"""The web UI through its Python API: frames, layers, the served folder's bounds, shutdown."""

from __future__ import annotations

import os
import socket

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_viz.web import RootError, ServedRoot, ServeOptions, WebApp, is_loopback
from mimic_viz.web.layers import LAYER_KEYS


@pytest.fixture
def app(web_root, web_catalog):
    with WebApp(web_root, ServeOptions(catalog=web_catalog, port=0)) as a:
        yield a


def test_a_log_alone_shows_what_it_has(web_root):
    """No catalog, no policy: the frames, the cloud, the future; no goal, no modes, no failure browser."""
    with WebApp(web_root, ServeOptions(port=0)) as a:
        assert a.log_name == "drive/log_000.mcap" and a.root.logs == ["drive/log_000.mcap", "short/log_001.mcap"]
        assert len(a.scene) == 320 and a.frame == 0  # 16 s at 20 Hz
        assert a.layers.shown("cloud") and a.layers.shown("future") and a.layers.shown("path")
        assert not a.layers.shown("goal") and not a.layers.shown("modes/best") and a.failures is None
        assert "no labels" not in a.panel.info.content  # the simulator's truth is in the log
        assert "truth:" in a.panel.info.content and "catalog:" not in a.panel.info.content


def test_state_after_a_frame_change(app):
    scene = app.scene
    before = app.panel.image.image.copy()
    app.set_frame(80)
    assert app.frame == 80 and app.panel.slider.value == 80
    pose = scene.pose(80)
    assert np.allclose(app.layers.ego.position[:2], [pose.x, pose.y])
    # following the robot: the world is moved so the robot sits at the origin facing +x
    c, s = np.cos(-pose.yaw), np.sin(-pose.yaw)
    assert np.allclose(
        [
            c * pose.x - s * pose.y + app.layers.world.position[0],
            s * pose.x + c * pose.y + app.layers.world.position[1],
        ],
        0.0,
        atol=1e-6,
    )
    pts, cols = scene.cloud(80)
    cloud = app.layers.nodes["cloud"]
    assert cloud.points.dtype == np.float32 and len(cloud.points) == len(pts) > 1000
    assert np.array_equal(cloud.points, pts) and np.array_equal(cloud.colors, cols)
    assert (pts[:, 2] > 0).all() and np.abs(pts).max() < 30  # camera frame, metres: in front, near
    future = app.layers.nodes["future"].points
    assert np.allclose(future[0, 0, :2], [pose.x, pose.y], atol=0.05)  # the future starts at the robot
    assert np.linalg.norm(future[-1, 1, :2] - future[0, 0, :2]) > 3  # ... and leads 8 s ahead
    assert "4.00 s" in app.panel.info.content and "frame 81 / 320" in app.panel.info.content
    assert not np.array_equal(app.panel.image.image, before)
    assert app.layers.shown("goal")  # the catalog's goal of the sample
    app.step(+1)
    assert app.frame == 81
    app.set_frame(10_000)
    assert app.frame == 319  # clamped


def test_playback_moves_on_and_stops_at_the_end(app):
    app.set_frame(310)
    app.set_speed(4.0)
    app.play()
    for _ in range(100):
        if not app.playing:
            break
        import time

        time.sleep(0.05)
    assert app.frame == 319 and not app.playing


def test_layer_toggles(app):
    app.set_frame(40)
    app.set_layer("cloud", False)
    assert not app.layers.nodes["cloud"].visible and app.panel.layer_boxes["cloud"].value is False
    stale = app.layers.nodes["cloud"].points.copy()
    app.set_frame(41)
    assert np.array_equal(app.layers.nodes["cloud"].points, stale)  # a hidden cloud is not sent
    app.set_layer("cloud", True)
    assert app.layers.nodes["cloud"].visible
    assert np.array_equal(app.layers.nodes["cloud"].points, app.scene.cloud(41)[0])
    for key in ("future", "path", "robot", "grid"):
        app.set_layer(key, False)
    assert not any(app.layers.shown(n) for n in ("future", "path", "body", "frustum", "grid"))
    app.open_log("short/log_001.mcap")  # a toggle holds for the next log too
    assert not app.layers.shown("future") and app.layers.shown("cloud")
    with pytest.raises(ConfigError, match="unknown layer 'clouds'"):
        app.set_layer("clouds", True)
    assert set(app.panel.layer_boxes) == set(LAYER_KEYS)


def test_the_served_folder_confines_what_can_be_opened(web_root, tmp_path):
    outside = web_root.parent / "outside" / "elsewhere.mcap"
    outside.parent.mkdir(exist_ok=True)
    outside.write_bytes((web_root / "short" / "log_001.mcap").read_bytes())
    link = web_root / "short" / "link.mcap"
    os.symlink(outside, link)
    try:
        root = ServedRoot(web_root)
        assert root.logs == ["drive/log_000.mcap", "short/log_001.mcap"]  # the link out is not listed
        for bad in (
            "../outside/elsewhere.mcap",
            str(outside),
            "short/link.mcap",
            "short/../../outside/elsewhere.mcap",
            "/etc/passwd",
            "drive/missing.mcap",
        ):
            with pytest.raises(RootError):
                root.resolve(bad)
        assert root.resolve("short/../drive/log_000.mcap") == (web_root / "drive" / "log_000.mcap").resolve()
        with WebApp(web_root, ServeOptions(port=0)) as a:
            with pytest.raises(RootError, match="outside the served folder"):
                a.open_log("../outside/elsewhere.mcap")
            assert a.log_name == "drive/log_000.mcap"  # still the log that was open
            a.open_log("short/log_001.mcap")
            assert a.log_name == "short/log_001.mcap" and len(a.scene) == 80
    finally:
        link.unlink()
        outside.unlink()


def test_a_log_that_cannot_be_opened_is_said_in_the_panel(web_root, tmp_path):
    import shutil

    shutil.copy(web_root / "short" / "log_001.mcap", tmp_path / "good.mcap")
    (tmp_path / "bad.mcap").write_bytes(b"not an mcap file at all")
    with WebApp(tmp_path / "good.mcap", ServeOptions(port=0)) as a:
        assert a.root.logs == ["bad.mcap", "good.mcap"] and a.log_name == "good.mcap"
        a.panel.log_picker.value = "bad.mcap"  # what picking it in the browser does
        assert a.log_name == "good.mcap" and a.panel.log_picker.value == "good.mcap"
        assert "cannot open it" in a.panel.info.content and "bad.mcap" in a.panel.info.content
        a.set_frame(5)
        assert a.frame == 5


def test_shutdown_frees_the_port(web_root):
    a = WebApp(web_root / "short" / "log_001.mcap", ServeOptions(port=0))
    port = a.port
    assert a.url == f"http://127.0.0.1:{port}" and port > 0
    with socket.socket() as probe:
        assert probe.connect_ex(("127.0.0.1", port)) == 0  # serving
    a.stop()
    a.stop()  # a second stop does nothing
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))  # free again


def test_loopback_hosts():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1") and is_loopback("127.0.1.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.20") and not is_loopback("example.org")


def test_the_log_opened_at_start_is_the_first_sessions(web_root):
    """An hour-long log is not opened twice: the first session takes the reader and scene the server opened to
    check it; a later session (or one after the file changed) opens its own."""
    with WebApp(web_root, ServeOptions(port=0)) as a:
        path, _signature, log, scene = a._initial
        session = a.session
        assert session.scene is scene and session.log is log
        assert a._initial is None
        assert a.take_initial(path, _signature) is None  # taken once
