"""The web UI over logs of several cameras: a frustum with its image per camera, each image in the panel."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from mimic_core.errors import ConfigError
from mimic_core.io.synthetic import write_synthetic_log
from mimic_viz.web import ServeOptions, WebApp


@pytest.fixture(scope="module")
def cameras_root(tmp_path_factory, sim_cameras_log, ros2_two_camera_log):
    root = tmp_path_factory.mktemp("web_cameras")
    shutil.copy(sim_cameras_log, root / "a_four.mcap")
    shutil.copy(ros2_two_camera_log, root / "b_two.mcap")
    write_synthetic_log(root / "c_one.mcap", 2.0)
    return root


def test_every_camera_has_a_frustum_with_its_image(cameras_root):
    with WebApp(cameras_root, ServeOptions(port=0)) as app:
        assert app.log_name == "a_four.mcap" and app.scene.other_cameras == ["left", "right", "rear"]
        app.set_frame(10)
        t = int(app.scene.t_ns[10])
        for name in ("left", "right", "rear"):
            node = app.layers.nodes[f"cameras/{name}"]
            assert app.layers.shown(f"cameras/{name}")
            frames = app.scene.log.frames_of(name)
            assert int(frames.t_ns[frames.index_at(t)]) == t  # the sim's cameras share their frame times
            assert node.image.shape == app.layers.nodes["frustum"].image.shape  # panel-sized, as the front's
            assert np.array_equal(app.panel.camera_images[name].image, node.image)
        assert not np.array_equal(app.layers.nodes["cameras/left"].image, app.layers.nodes["frustum"].image)
        assert not np.array_equal(app.layers.nodes["cameras/left"].image, app.layers.nodes["cameras/rear"].image)
        app.set_layer("cameras", False)
        assert not any(app.layers.shown(f"cameras/{n}") for n in ("left", "right", "rear"))
        assert app.layers.shown("frustum")  # the selected camera's stays
        app.set_layer("cameras", True)
        # another log: its own cameras, and the panel's images are its own
        app.open_log("b_two.mcap")
        assert list(app.panel.camera_images) == ["left"] and [
            k for k in app.layers.nodes if k.startswith("cameras/")
        ] == ["cameras/left"]
        app.set_frame(3)
        assert app.panel.camera_images["left"].image.shape[1] == app.panel.image.image.shape[1]
        app.open_log("c_one.mcap")  # one camera: no other cameras anywhere
        assert app.panel.camera_images == {} and app.panel.cameras_folder is None
        assert not [k for k in app.layers.nodes if k.startswith("cameras/")]


def test_camera_picks_the_one_shown_as_the_logs(cameras_root):
    with WebApp(cameras_root / "a_four.mcap", ServeOptions(port=0, camera="rear")) as app:
        assert app.scene.log.camera_name == "rear" and app.scene.other_cameras == ["front", "left", "right"]
        assert app.scene.excerpt.mount.yaw == pytest.approx(np.pi)


def test_an_unknown_camera_names_the_log_and_its_cameras(cameras_root):
    with pytest.raises(ConfigError, match=r"a_four.mcap: no camera 'top' \(cameras: front, left, right, rear\)"):
        WebApp(cameras_root / "a_four.mcap", ServeOptions(port=0, camera="top"))
