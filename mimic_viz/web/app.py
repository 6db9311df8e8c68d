"""The web UI's server and state: :class:`WebApp` (``mimic serve``).

One :class:`WebApp` serves one folder (:class:`~mimic_viz.web.root.ServedRoot`)
over a viser server bound to ``127.0.0.1`` unless told otherwise. Its state
is the open log (a :class:`~mimic_viz.web.logscene.LogScene` drawn by
:class:`~mimic_viz.web.layers.SceneLayers`), the current frame, playback
(playing, speed), the layers shown, and the last "what if" answer. Every
change goes through its methods (:meth:`open_log`, :meth:`set_frame`,
:meth:`step`, :meth:`play`, :meth:`pause`, :meth:`set_layer`,
:meth:`set_follow`, :meth:`what_if`, :meth:`what_if_goal`, :meth:`jump_to`), which the GUI
callbacks call and the tests call directly; they hold one lock, since viser
runs callbacks on a thread pool. A frame change is sent as one atomic
update. :meth:`stop` ends playback, stops the server (freeing the port) and
closes the log; a :class:`WebApp` is also a context manager.
"""

from __future__ import annotations

import ipaddress
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from mimic_core.errors import ConfigError, NoCameraError
from mimic_core.io import open_log
from mimic_viz import style
from mimic_viz.predictions import PolicyData, PolicyInputs
from mimic_viz.web.layers import LAYER_KEYS, LAYERS, SceneLayers
from mimic_viz.web.logscene import MAX_POINTS, LogScene
from mimic_viz.web.root import ServedRoot


def is_loopback(host: str) -> bool:
    """Whether ``host`` only accepts connections from this machine (``localhost`` or a loopback address)."""
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


@dataclass(frozen=True)
class ServeOptions:
    """What ``mimic serve`` was given besides the folder.

    catalog: a curation catalog; policy: the policy's files (predictions and
    samples, per-sample errors, anchors); checkpoint: a run or checkpoint
    folder (the "what if" panel runs it; its anchors are shown when
    ``policy`` names none); depth: the depth provider for logs without a
    depth topic; max_points: the cloud's size at most.
    """

    catalog: Path | None = None
    policy: PolicyInputs = field(default_factory=PolicyInputs)
    checkpoint: Path | None = None
    host: str = "127.0.0.1"
    port: int = 8080
    depth: str = "auto"
    max_points: int = MAX_POINTS


class WebApp:
    """The served folder, the viser server and the UI's state (see the module docstring).

    ``root``: a folder of logs or one log (its folder is served).
    """

    def __init__(self, root, options: ServeOptions | None = None):
        import viser

        self.options = options or ServeOptions()
        self.root = ServedRoot(root)
        self.runner = None
        if self.options.checkpoint is not None:
            from mimic_viz.web.whatif import PolicyRunner

            self.runner = PolicyRunner(self.options.checkpoint)
        inputs = self.options.policy
        if inputs.anchors is None and self.runner is not None:
            inputs = PolicyInputs(inputs.predictions, inputs.samples, inputs.per_sample, self.runner.path)
        self.policy = PolicyData(inputs) if inputs else None
        if self.policy is not None:
            self.policy.load(["modes", "errors", "anchors"])  # a bad file stops here, before the server starts

        self._lock = threading.RLock()
        self.visible: dict[str, bool] = {spec.key: spec.default for spec in LAYERS}
        self.follow = True
        self.frame = 0
        self.playing = False
        self.speed = 1.0
        self.log = None
        self.log_name: str | None = None
        self.scene: LogScene | None = None
        self.layers: SceneLayers | None = None
        self.last_whatif = None
        self.last_goal_whatif = None
        self.last_update_s = 0.0
        self._whatif = None
        self._stopped = threading.Event()
        self._wake = threading.Event()

        self.server = viser.ViserServer(host=self.options.host, port=self.options.port, label="MIMIC", verbose=False)
        self.server.gui.configure_theme(
            dark_mode=True, brand_color=style.EGO.rgb, show_share_button=False, control_width="large"
        )
        self.server.initial_camera.position = (-4.0, -2.2, 2.8)  # behind the robot, to its right, looking ahead
        self.server.initial_camera.look_at = (3.5, 0.0, 0.4)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)

        from mimic_viz.web.failures import FailureBrowser
        from mimic_viz.web.panels import ControlPanel
        from mimic_viz.web.whatif_panel import WhatIfPanel

        self.panel = ControlPanel(self)
        self.failures = FailureBrowser(self) if self.policy is not None and self.policy.has_errors else None
        self.whatif_panel = WhatIfPanel(self)
        try:
            self.open_log(self.root.initial)
        except BaseException:
            self.server.stop()
            raise
        self._player = threading.Thread(target=self._play_loop, name="mimic-serve-player", daemon=True)
        self._player.start()

    # -- where ---------------------------------------------------------------------------------
    @property
    def host(self) -> str:
        return self.server.get_host()

    @property
    def port(self) -> int:
        """The port bound (viser takes the next free one when the one asked for is taken)."""
        return self.server.get_port()

    @property
    def url(self) -> str:
        host = self.host
        return f"http://{'[' + host + ']' if ':' in host else host}:{self.port}"

    # -- logs and frames ---------------------------------------------------------------------------
    def open_log(self, name: str) -> None:
        """Open the log ``name`` (relative to the served folder) at its first frame; a name outside the
        folder, or not one of its logs, is a :class:`~mimic_viz.web.root.RootError`."""
        path = self.root.resolve(name)
        with self._lock:
            self.pause()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # damage the reader recovered from does not stop the UI
                log = open_log(path)
                try:
                    scene = LogScene(
                        log,
                        catalog=self.options.catalog,
                        policy=self.policy,
                        depth=self.options.depth,
                        max_points=self.options.max_points,
                    )
                    len(scene)  # its frame times: a log whose index cannot be read fails here, not in the scene
                except BaseException:
                    log.close()
                    raise
            if self.layers is not None:
                self.layers.remove()
            if self.log is not None:
                self.log.close()
            self.log, self.scene, self.log_name = log, scene, self.root.relative(path)
            self._whatif = None
            self.last_whatif = self.last_goal_whatif = None
            with self.server.atomic():
                self.layers = SceneLayers(self.server, scene, self.visible)
                self.layers.follow = self.follow
                self.panel.log_opened(scene, self.log_name)
                self.whatif_panel.clear()
            self.frame = -1
            self.set_frame(0)

    def set_frame(self, i: int) -> float:
        """Show frame ``i`` (clamped to the log); returns the seconds the update took to build and queue."""
        with self._lock:
            i = int(min(max(int(i), 0), len(self.scene) - 1))
            if i == self.frame:
                return 0.0
            t0 = time.perf_counter()
            self.frame = i
            with self.server.atomic():
                self.layers.show_frame(i)
                self.panel.show_frame(i)
                self.last_whatif = self.last_goal_whatif = None
                self.whatif_panel.frame_changed()
            self.last_update_s = time.perf_counter() - t0
            return self.last_update_s

    def step(self, delta: int) -> None:
        """Move ``delta`` frames (pausing playback)."""
        with self._lock:
            self.pause()
            self.set_frame(self.frame + int(delta))

    def jump_to(self, log_name: str, t_ns: int, frame_number: int | None = None) -> None:
        """Open ``log_name`` (a log of the served folder) if it is not open, and show the frame of
        camera frame ``frame_number`` (or the one at ``t_ns``)."""
        with self._lock:
            if log_name != self.log_name:
                self.open_log(log_name)
            i = (
                self.scene.index_of_frame_number(frame_number)
                if frame_number is not None and frame_number >= 0
                else self.scene.index_at(t_ns)
            )
            self.pause()
            self.set_frame(i)

    # -- playback ------------------------------------------------------------------------------
    def play(self) -> None:
        with self._lock:
            if self.frame >= len(self.scene) - 1:
                self.set_frame(0)
            self.playing = True
            self.panel.show_playing(True)
        self._wake.set()

    def pause(self) -> None:
        with self._lock:
            if self.playing:
                self.playing = False
                self.panel.show_playing(False)

    def set_speed(self, speed: float) -> None:
        with self._lock:
            self.speed = float(speed)

    def _play_loop(self) -> None:
        while not self._stopped.is_set():
            if not self.playing:
                self._wake.wait(0.5)
                self._wake.clear()
                continue
            t0 = time.perf_counter()
            with self._lock:
                if not self.playing or self.scene is None:
                    continue
                if self.frame >= len(self.scene) - 1:
                    self.pause()
                    continue
                self.set_frame(self.frame + 1)
                period = 1.0 / (self.scene.frame_rate_hz * self.speed)
            # late frames are not made up: playback slows down rather than skipping
            self._stopped.wait(max(0.0, period - (time.perf_counter() - t0)))

    # -- layers --------------------------------------------------------------------------------
    def set_layer(self, key: str, on: bool) -> None:
        """Show or hide a layer (one of :data:`~mimic_viz.web.layers.LAYER_KEYS`)."""
        if key not in LAYER_KEYS:
            raise ConfigError(f"unknown layer {key!r} (layers: {', '.join(LAYER_KEYS)})")
        with self._lock:
            self.visible[key] = bool(on)
            with self.server.atomic():
                if key == "cloud" and on:
                    self.layers.refresh_cloud(self.frame)
                self.layers.apply_visibility()
                self.panel.show_layer(key, bool(on))

    def set_follow(self, follow: bool) -> None:
        """Follow the robot (the world moves, the robot stays) or keep the world still."""
        with self._lock:
            self.follow = bool(follow)
            self.layers.set_follow(self.follow, self.scene.pose(self.frame))

    # -- what if ---------------------------------------------------------------------------------
    def what_if(self, alpha: float, profile: str = "sin"):
        """Re-synthesise the current frame's window shifted by ``alpha`` m (:meth:`WhatIf.run`) and show it;
        a window the expansion skips raises :class:`~mimic_core.expansion.errors.WindowSkipped`."""
        from mimic_viz.web.whatif import WhatIf

        with self._lock:
            if not self.scene.has_camera:
                raise NoCameraError(self.log_name, "no camera: nothing to re-synthesise")
            if self._whatif is None:
                self._whatif = WhatIf(self.scene, self.runner, depth=self.options.depth)
            result = self._whatif.run(int(self.scene.t_ns[self.frame]), alpha, profile)
            self.last_whatif = result
            with self.server.atomic():
                self.layers.show_whatif(result)
                self.whatif_panel.show(result)
            return result

    def what_if_goal(self, x: float, y: float):
        """Ask the policy (``--checkpoint``) for its final modes at the current frame with the goal moved to
        (x, y) in the local frame (:meth:`WhatIf.run_goal`: the frame's recorded history, only the goal
        changed) and draw them; a frame with too little history raises
        :class:`~mimic_core.eval.probe.ProbeFrameError`, no policy :class:`~mimic_core.eval.probe.ProbeError`."""
        from mimic_viz.web.whatif import WhatIf

        with self._lock:
            if not self.scene.has_camera:
                raise NoCameraError(self.log_name, "no camera: no frame to ask the policy about")
            if self._whatif is None:
                self._whatif = WhatIf(self.scene, self.runner, depth=self.options.depth)
            result = self._whatif.run_goal(self.scene.frame_number(self.frame), (float(x), float(y)))
            self.last_goal_whatif = result
            with self.server.atomic():
                self.whatif_panel.show_goal(result)
            return result

    # -- lifetime ------------------------------------------------------------------------------
    def stop(self) -> None:
        """End playback, stop the server (its port is free when this returns) and close the log."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        self._wake.set()
        self._player.join(timeout=5.0)
        self.server.stop()
        with self._lock:
            if self.log is not None:
                self.log.close()
                self.log = None

    def __enter__(self) -> WebApp:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


__all__ = ["ServeOptions", "WebApp", "is_loopback"]
