"""One browser's state in the web UI: :class:`ClientSession` (its log, frame, playback, layers, what-if).

``mimic serve`` is opened by several people at once; each browser tab (a
viser client) gets a :class:`ClientSession` of its own, drawn into that
client's scene and GUI only (``client.scene``, ``client.gui``), so one
person's frame, layers or what-if never move another's. The
:class:`~mimic_viz.web.app.WebApp` holds what the sessions share read-only
(the served folder, the policy's files, the policy runner, the options) and
the sessions. A session opens its own copy of a log (its own reader and
:class:`~mimic_viz.web.logscene.LogScene` with its frame cache: a log reader
is not safe to share between threads), and frees both when it closes.

Every change goes through a session's methods (:meth:`~ClientSession.open_log`,
:meth:`~ClientSession.set_frame`, :meth:`~ClientSession.step`,
:meth:`~ClientSession.play`, :meth:`~ClientSession.what_if`, ...), which its
GUI callbacks call; they hold the session's own lock (viser runs callbacks
on a thread pool), never one shared by sessions, so a what-if (a second or
so) delays only its own client's scrubbing. A frame change is one atomic
update. A closed session (its client left, or reloaded the page) draws
nothing more: an answer still being computed is dropped.

A log replaced on disk while a session has it open (its size, time or
inode changed) is reopened at the next frame change, at the same time where
the new file has it, and the session says so in one line. A new file that
cannot be read yet leaves the old one in use when it was put in its place
(the old file lives on for its reader); when it was rewritten in place
(the same inode, whose old mapping may now end early) the session reads
nothing and keeps its frame until the file opens.
"""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
import warnings

from mimic_core.errors import ConfigError, LogError, MimicError, NoCameraError
from mimic_core.io import open_log
from mimic_viz.web.callbacks import SessionClosed
from mimic_viz.web.layers import LAYER_KEYS, LAYERS, SceneLayers, light_scene
from mimic_viz.web.logscene import LogScene


def say(message: str) -> None:
    """One line about a client or a log on stderr (``mimic serve``'s terminal); dropped when stderr is closed
    already (viser's threads can report a browser that left while the process shuts down)."""
    with contextlib.suppress(ValueError, OSError):  # ValueError: I/O operation on a closed file
        print(f"mimic serve: {message}", file=sys.stderr, flush=True)


def open_log_scene(path: os.PathLike | str, options, policy) -> tuple:
    """``(log, LogScene)`` of the log at ``path`` for the served ``options`` (a ``ServeOptions``) and
    ``policy`` files; damage the reader recovered from does not stop the UI, a log whose index cannot be
    read fails here (the log closed again)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        log = open_log(path, camera=options.camera)
        try:
            scene = LogScene(
                log, catalog=options.catalog, policy=policy, depth=options.depth, max_points=options.max_points
            )
            len(scene)  # its frame times: a log whose index cannot be read fails here, not in the scene
        except BaseException:
            log.close()
            raise
    return log, scene


def file_signature(path: os.PathLike | str) -> tuple[int, int, int] | None:
    """(inode, size bytes, modification time ns) of ``path``, or None when it cannot be read: what tells a
    replaced or rewritten log from the one opened."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_ino, st.st_size, st.st_mtime_ns)


class ClientSession:
    """The open log, frame, playback, layers and what-if of one client (see the module docstring).

    ``app``: the :class:`~mimic_viz.web.app.WebApp`; ``target``: where it
    draws, a viser ``ClientHandle`` (one browser) or the ``ViserServer``
    itself (the API's session, used while no browser is connected);
    ``client_id``: the viser client id (None for the API's session).
    The log ``log_name`` (relative to the served folder) is opened at its
    first frame.
    """

    def __init__(self, app, target, client_id: int | None, log_name: str):
        from mimic_viz.web.failures import FailureBrowser
        from mimic_viz.web.hits import HitBrowser
        from mimic_viz.web.panels import ControlPanel
        from mimic_viz.web.whatif_panel import WhatIfPanel

        self.app = app
        self.server = target  # the panels and layers draw through server.gui, server.scene, server.atomic()
        self.client_id = client_id
        self.root = app.root
        self.options = app.options
        self.policy = app.policy
        self.runner = app.runner
        self.lock = threading.RLock()
        self.closed = threading.Event()
        #: what the session is doing now ("a frame change", "a what-if", ...), for the line said when it closes
        self.busy: str | None = None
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
        self._signature: tuple[int, int, int] | None = None  # the log's file as last seen
        self._inode: int | None = None  # the inode the reader has open
        self._frozen = False  # its file was rewritten in place and cannot be read yet: nothing is read
        self._player: threading.Thread | None = None
        self._wake = threading.Event()

        light_scene(self.server.scene)
        self.panel = ControlPanel(self)
        self.failures = FailureBrowser(self) if self.policy is not None and self.policy.has_errors else None
        self.hits = HitBrowser(self, self.options.hits) if self.options.hits is not None else None
        self.whatif_panel = WhatIfPanel(self)
        self.open_log(log_name)

    @property
    def who(self) -> str:
        """How the lines said about this session name it."""
        return "the API's session" if self.client_id is None else f"client {self.client_id}"

    def _check_open(self) -> None:
        if self.closed.is_set():
            raise SessionClosed(f"{self.who} is closed")
        if self._frozen and self.log is not None and not self._reopen_if_replaced():
            raise LogError(self.log.path, "is being rewritten on disk; try again when it can be read")

    # -- logs and frames ---------------------------------------------------------------------------
    def _load(self, path, signature=None):
        """Open the log at ``path`` and its scene (damage the reader recovered from does not stop the UI); the
        first log as the server opened it at start, if it is that one and unchanged (``signature``)."""
        take = getattr(self.app, "take_initial", None)
        spare = take(path, signature) if take is not None and signature is not None else None
        if spare is not None:
            return spare
        return open_log_scene(path, self.options, self.policy)

    def open_log(self, name: str) -> None:
        """Open the log ``name`` (relative to the served folder) at its first frame; a name outside the
        folder, or not one of its logs, is a :class:`~mimic_viz.web.root.RootError`."""
        path = self.root.resolve(name)
        with self.lock:
            self._check_open()
            self.pause()
            signature = file_signature(path)
            log, scene = self._load(path, signature)
            self._show_log(log, scene, self.root.relative(path), signature)
            self.frame = -1
            self.set_frame(0)

    def _show_log(self, log, scene: LogScene, name: str, signature) -> None:
        """Swap in an opened log: its scene built, the old log's nodes removed and its reader closed."""
        if self.layers is not None:
            self.layers.remove()
        if self.log is not None:
            self.log.close()
        self.log, self.scene, self.log_name, self._signature = log, scene, name, signature
        self._inode = None if signature is None else signature[0]
        self._frozen = False
        self._whatif = None
        self.last_whatif = self.last_goal_whatif = None
        with self.server.atomic():
            self.layers = SceneLayers(self.server, scene, self.visible)
            self.layers.follow = self.follow
            self.panel.log_opened(scene, name)
            self.whatif_panel.clear()

    def _reopen_if_replaced(self) -> bool:
        """Reopen the open log when its file changed on disk since it was read (see the module docstring);
        whether the session may read its log now (False while a file rewritten in place cannot be read)."""
        path = self.log.path
        now = file_signature(path)
        if now == self._signature:
            return not self._frozen
        self._signature = now
        if now is None:  # removed or moved away: the old file stays readable through the open reader
            say(f"{self.log_name} is no longer on disk; {self.who} keeps the copy it had open")
            return not self._frozen
        t_ns = int(self.scene.t_ns[max(self.frame, 0)])
        try:
            log, scene = self._load(path)
        except (MimicError, OSError) as e:
            # Rewritten in place (same inode): the reader maps the file, and reading a mapping past a
            # truncated end kills the process, so nothing more is read until the file can be opened.
            # Replaced by another file: the old one is still there for the reader; keep using it.
            self._frozen = now[0] == self._inode
            keeps = "keeps its frame until it can" if self._frozen else "keeps the copy it had"
            say(f"{self.log_name} changed on disk and cannot be read yet ({e}); {self.who} {keeps}")
            if self._frozen:
                self.panel.show_note(f"{self.log_name} is being rewritten on disk: waiting until it can be read")
            return not self._frozen
        self._show_log(log, scene, self.log_name, now)
        self.frame = -1
        i = scene.index_at(t_ns)
        say(f"{self.log_name} changed on disk: {self.who} reopened it ({len(scene)} frames) at frame {i}")
        self.set_frame(i)
        return True

    def set_frame(self, i: int) -> float:
        """Show frame ``i`` (clamped to the log); returns the seconds the update took to build and queue."""
        with self.lock:
            if self.closed.is_set():
                return 0.0
            if self.frame >= 0 and not self._reopen_if_replaced():
                return 0.0
            i = int(min(max(int(i), 0), len(self.scene) - 1))
            if i == self.frame:
                return 0.0
            t0 = time.perf_counter()
            self.frame = i
            self.busy = "a frame change"
            try:
                with self.server.atomic():
                    self.layers.show_frame(i)
                    self.panel.show_frame(i)
                    self.last_whatif = self.last_goal_whatif = None
                    self.whatif_panel.frame_changed()
            finally:
                self.busy = None
            self.last_update_s = time.perf_counter() - t0
            return self.last_update_s

    def step(self, delta: int) -> None:
        """Move ``delta`` frames (pausing playback)."""
        with self.lock:
            self.pause()
            self.set_frame(self.frame + int(delta))

    def jump_to(self, log_name: str, t_ns: int, frame_number: int | None = None) -> None:
        """Open ``log_name`` (a log of the served folder) if it is not open, and show the frame of
        camera frame ``frame_number`` (or the one at ``t_ns``)."""
        with self.lock:
            self._check_open()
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
        with self.lock:
            if self.closed.is_set():
                return
            if self.frame >= len(self.scene) - 1:
                self.set_frame(0)
            self.playing = True
            self.panel.show_playing(True)
            if self._player is None:  # one thread per session, started on its first play
                self._player = threading.Thread(
                    target=self._play_loop, name=f"mimic-serve-player-{self.client_id}", daemon=True
                )
                self._player.start()
        self._wake.set()

    def pause(self) -> None:
        with self.lock:
            if self.playing:
                self.playing = False
                if not self.closed.is_set():
                    self.panel.show_playing(False)

    def set_speed(self, speed: float) -> None:
        with self.lock:
            self.speed = float(speed)

    def _play_loop(self) -> None:
        while not self.closed.is_set():
            if not self.playing:
                self._wake.wait(0.5)
                self._wake.clear()
                continue
            t0 = time.perf_counter()
            with self.lock:
                if not self.playing or self.scene is None:
                    continue
                if self.frame >= len(self.scene) - 1:
                    self.pause()
                    continue
                try:
                    self.set_frame(self.frame + 1)
                except SessionClosed:
                    return  # closed between the loop's check and the frame
                period = 1.0 / (self.scene.frame_rate_hz * self.speed)
            # late frames are not made up: playback slows down rather than skipping
            self.closed.wait(max(0.0, period - (time.perf_counter() - t0)))

    # -- layers --------------------------------------------------------------------------------
    def set_layer(self, key: str, on: bool) -> None:
        """Show or hide a layer (one of :data:`~mimic_viz.web.layers.LAYER_KEYS`)."""
        if key not in LAYER_KEYS:
            raise ConfigError(f"unknown layer {key!r} (layers: {', '.join(LAYER_KEYS)})")
        with self.lock:
            self.visible[key] = bool(on)
            if self.closed.is_set():
                return
            with self.server.atomic():
                if key == "cloud" and on and not self._frozen:
                    self.layers.refresh_cloud(self.frame)
                self.layers.apply_visibility()
                self.panel.show_layer(key, bool(on))

    def set_follow(self, follow: bool) -> None:
        """Follow the robot (the world moves, the robot stays) or keep the world still."""
        with self.lock:
            self.follow = bool(follow)
            if not self.closed.is_set():
                self.layers.set_follow(self.follow, self.scene.pose(self.frame))

    # -- what if ---------------------------------------------------------------------------------
    def _what_ifs(self):
        from mimic_viz.web.whatif import WhatIf

        if self._whatif is None:
            self._whatif = WhatIf(self.scene, self.runner, depth=self.options.depth)
        return self._whatif

    def what_if(self, alpha: float, profile: str = "sin"):
        """Re-synthesise the current frame's window shifted by ``alpha`` m (:meth:`WhatIf.run`) and show it;
        a window the expansion skips raises :class:`~mimic_core.expansion.errors.WindowSkipped`. A session
        closed meanwhile returns the answer without drawing it."""
        with self.lock:
            self._check_open()
            if not self.scene.has_camera:
                raise NoCameraError(self.log_name, "no camera: nothing to re-synthesise")
            self.busy = "a what-if"
            try:
                result = self._what_ifs().run(int(self.scene.t_ns[self.frame]), alpha, profile)
            finally:
                self.busy = None
            if self.closed.is_set():
                return result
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
        with self.lock:
            self._check_open()
            if not self.scene.has_camera:
                raise NoCameraError(self.log_name, "no camera: no frame to ask the policy about")
            self.busy = "a goal what-if"
            try:
                result = self._what_ifs().run_goal(self.scene.frame_number(self.frame), (float(x), float(y)))
            finally:
                self.busy = None
            if self.closed.is_set():
                return result
            self.last_goal_whatif = result
            with self.server.atomic():
                self.whatif_panel.show_goal(result)
            return result

    # -- lifetime ------------------------------------------------------------------------------
    def close(self, clear: bool = False) -> None:
        """Stop drawing, end playback, wait for a change in flight, then close the log and drop the scene.

        ``clear``: also take the session's GUI and nodes out of its target (the API's session on the
        server's scope; a browser's go with its connection)."""
        self.closed.set()
        self.playing = False
        self._wake.set()
        if self._player is not None and self._player is not threading.current_thread():
            self._player.join(timeout=5.0)
        with self.lock:  # an answer in flight finishes (and is dropped) before the reader closes
            if clear:
                self.server.gui.reset()
                self.server.scene.reset()
            if self.log is not None:
                self.log.close()
            self.log = self.scene = self.layers = self._whatif = None
            self.last_whatif = self.last_goal_whatif = None
            self.panel = self.whatif_panel = self.failures = self.hits = None


__all__ = ["ClientSession", "SessionClosed", "file_signature", "say"]
