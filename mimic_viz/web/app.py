"""The web UI's server: :class:`WebApp` (``mimic serve``), its shared resources and one session per browser.

One :class:`WebApp` serves one folder (:class:`~mimic_viz.web.root.ServedRoot`)
over a viser server bound to ``127.0.0.1`` unless told otherwise. It holds
what every viewer shares read-only: the served folder, the options, the
policy's files (:class:`~mimic_viz.predictions.PolicyData`) and the policy
runner (``--checkpoint``; one window at a time, behind its own lock). Each
browser that connects gets a :class:`~mimic_viz.web.session.ClientSession`
of its own (its open log, frame, playback, layers and what-if, drawn into
that client's scene and GUI only), kept in :attr:`WebApp.sessions` by viser
client id until it disconnects; a reload is a new client. A client that
leaves is said in one line on stderr (what it was doing, if anything) and
its session is closed: its log reader, frame cache and scene are freed.

The Python API (the tests, notebooks) drives :attr:`WebApp.session`: the
first connected browser's session, or, while no browser is connected, the
API's own session drawn into the server's shared scope (made when the API
first asks, closed when a browser arrives, made again when the API asks
after the last one left; ``mimic serve`` never makes it, so no browser sees
its GUI). The first log is opened once at start, so a log that cannot be
opened stops the server before it serves. :meth:`open_log`, :meth:`set_frame`, :meth:`step`, :meth:`play`,
:meth:`pause`, :meth:`set_layer`, :meth:`set_follow`, :meth:`what_if`,
:meth:`what_if_goal`, :meth:`jump_to` and the state attributes (``frame``,
``scene``, ``layers``, ``panel``, ...) are that session's. :meth:`stop`
closes every session, stops the server (freeing the port) and closes the
logs; a :class:`WebApp` is also a context manager.
"""

from __future__ import annotations

import ipaddress
import threading
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mimic_core.errors import MimicError
from mimic_viz import style
from mimic_viz.predictions import PolicyData, PolicyInputs
from mimic_viz.web.logscene import MAX_POINTS
from mimic_viz.web.root import ServedRoot
from mimic_viz.web.session import ClientSession, say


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
    hits: Any = None
    #: the camera each log is shown through (its image in the panel, the frustum, projections; the log's other
    #: cameras are each a frustum and an image of their own); None: the front one
    camera: str | None = None


class _Shown:
    """A state attribute of :attr:`WebApp.session` read through the app (``app.frame`` is its session's)."""

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __get__(self, app, owner=None) -> Any:
        if app is None:
            return self
        return getattr(app.session, self.name)


class WebApp:
    """The served folder, the viser server, the shared resources and the sessions (see the module docstring).

    ``root``: a folder of logs or one log (its folder is served).
    """

    frame = _Shown()
    playing = _Shown()
    speed = _Shown()
    visible = _Shown()
    follow = _Shown()
    log = _Shown()
    log_name = _Shown()
    scene = _Shown()
    layers = _Shown()
    panel = _Shown()
    whatif_panel = _Shown()
    failures = _Shown()
    hits = _Shown()
    last_whatif = _Shown()
    last_goal_whatif = _Shown()
    last_update_s = _Shown()

    def __init__(self, root, options: ServeOptions | None = None):
        import viser

        self.options = options or ServeOptions()
        self.root = ServedRoot(root)
        first_hit = getattr(self.options.hits, "initial", None)
        if first_hit is not None and first_hit in self.root.logs:
            self.root.initial = first_hit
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

        #: the browsers' sessions by viser client id (the API's session is not one of them)
        self.sessions: dict[int, ClientSession] = {}
        self._sessions_lock = threading.Lock()  # held only to read or change the dict, never across a session's work
        self._connecting: set[int] = set()  # clients whose session is being made
        self._left: set[int] = set()  # ... and those of them that left meanwhile
        self._api: ClientSession | None = None
        self._initial = None  # the first log as opened at start: (path, file signature, log, scene)
        self._initial_lock = threading.Lock()
        self._stopped = threading.Event()
        # a change racing a disconnect may still queue to the dead connection: harmless, the session is closing
        warnings.filterwarnings("ignore", message=r"Queued a \w+ on a closed connection", category=UserWarning)

        self.server = viser.ViserServer(host=self.options.host, port=self.options.port, label="MIMIC", verbose=False)
        self.server.gui.configure_theme(
            dark_mode=True, brand_color=style.EGO.rgb, show_share_button=False, control_width="large"
        )
        self.server.initial_camera.position = (-4.0, -2.2, 2.8)  # behind the robot, to its right, looking ahead
        self.server.initial_camera.look_at = (3.5, 0.0, 0.4)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        try:
            self._check_initial()
        except BaseException:
            self.server.stop()
            raise
        self.server.on_client_connect(self._connected)
        self.server.on_client_disconnect(self._disconnected)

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

    # -- sessions ------------------------------------------------------------------------------
    def _check_initial(self) -> None:
        """Open the first log once, so a log that cannot be opened stops the server before it serves; kept for
        the first session that opens it (:meth:`take_initial`): an hour-long log is not opened twice."""
        from mimic_viz.web.session import file_signature, open_log_scene

        path = self.root.resolve(self.root.initial)
        signature = file_signature(path)
        log, scene = open_log_scene(path, self.options, self.policy)
        self._initial = (path, signature, log, scene)

    def take_initial(self, path, signature):
        """The first log's ``(log, scene)`` opened at start, if ``path`` is that log and its file is as it was
        then (the caller owns them from now on); else None."""
        with self._initial_lock:  # not the sessions' lock: the API's session is made under that one
            spare, self._initial = self._initial, None
        if spare is None:
            return None
        if spare[0] == path and spare[1] == signature and signature is not None:
            return spare[2], spare[3]
        spare[2].close()
        return None

    @property
    def session(self) -> ClientSession:
        """The session the API drives: the first connected browser's (one being built is waited for, up to
        30 s), else the API's own, made on first use (never while browsers are connected, so they never
        see its GUI)."""
        deadline = time.monotonic() + 30.0
        while True:
            with self._sessions_lock:
                if self.sessions:
                    return self.sessions[min(self.sessions)]
                if not self._connecting or time.monotonic() > deadline:
                    if self._api is None:
                        if self._stopped.is_set():
                            raise MimicError("the web UI was stopped")
                        self._api = ClientSession(self, self.server, None, self.root.initial)
                    return self._api
            time.sleep(0.02)

    def wait_for_sessions(self, n: int, timeout_s: float = 30.0) -> list[ClientSession]:
        """Wait until ``n`` browsers have a session (their pages built); their sessions, oldest first."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self._sessions_lock:
                got = [self.sessions[k] for k in sorted(self.sessions)]
            if len(got) >= n or time.monotonic() > deadline:
                return got
            time.sleep(0.02)

    def _connected(self, client) -> None:
        """A browser connected (viser's thread pool): build its session, then retire the API's."""
        if self._stopped.is_set():
            return
        cid = int(client.client_id)
        with self._sessions_lock:
            self._connecting.add(cid)
        try:
            session = ClientSession(self, client, cid, self.root.initial)
        except (MimicError, OSError) as e:
            say(f"client {cid} connected, but {self.root.initial} cannot be opened: {e}")
            with self._sessions_lock:
                self._connecting.discard(cid)
                self._left.discard(cid)
            return
        with self._sessions_lock:
            gone = cid in self._left or self._stopped.is_set()
            self._connecting.discard(cid)
            self._left.discard(cid)
            if not gone:
                self.sessions[cid] = session
            api, self._api = (self._api, None) if not gone else (None, self._api)
        if gone:
            session.close()
            say(f"client {cid} left before its page was built; its session was closed")
        if api is not None:
            api.close(clear=True)  # its GUI lives on the shared scope every browser sees

    def _disconnected(self, client) -> None:
        """A browser left (closed, reloaded, lost its connection): close its session and say what it was doing."""
        cid = int(client.client_id)
        with self._sessions_lock:
            session = self.sessions.pop(cid, None)
            if session is None:
                if cid in self._connecting:
                    self._left.add(cid)
                return
            left = len(self.sessions)
        busy = session.busy
        where = f"{session.log_name} at frame {session.frame}"
        session.close()
        doing = f" during {busy} (its answer dropped)" if busy else ""
        say(f"client {cid} left{doing}; its session ({where}) was closed, {left} client(s) still connected")

    # -- what the API drives: the current session's -----------------------------------------------
    def open_log(self, name: str) -> None:
        """Open the log ``name`` in :attr:`session` (:meth:`ClientSession.open_log`)."""
        self.session.open_log(name)

    def set_frame(self, i: int) -> float:
        """Show frame ``i`` in :attr:`session`; the seconds the update took to build and queue."""
        return self.session.set_frame(i)

    def step(self, delta: int) -> None:
        self.session.step(delta)

    def jump_to(self, log_name: str, t_ns: int, frame_number: int | None = None) -> None:
        self.session.jump_to(log_name, t_ns, frame_number)

    def play(self) -> None:
        self.session.play()

    def pause(self) -> None:
        self.session.pause()

    def set_speed(self, speed: float) -> None:
        self.session.set_speed(speed)

    def set_layer(self, key: str, on: bool) -> None:
        self.session.set_layer(key, on)

    def set_follow(self, follow: bool) -> None:
        self.session.set_follow(follow)

    def what_if(self, alpha: float, profile: str = "sin"):
        """:meth:`ClientSession.what_if` in :attr:`session`."""
        return self.session.what_if(alpha, profile)

    def what_if_goal(self, x: float, y: float):
        """:meth:`ClientSession.what_if_goal` in :attr:`session`."""
        return self.session.what_if_goal(x, y)

    # -- lifetime ------------------------------------------------------------------------------
    def stop(self) -> None:
        """Close every session (playback ends, logs close), stop the server (its port is free when this returns)."""
        if self._stopped.is_set():
            return
        self._stopped.set()
        with self._sessions_lock:
            sessions = list(self.sessions.values()) + ([self._api] if self._api is not None else [])
            self.sessions.clear()
            self._api = None
        for s in sessions:
            s.close()
        with self._initial_lock:
            spare, self._initial = self._initial, None
        if spare is not None:
            spare[2].close()
        self.server.stop()

    def __enter__(self) -> WebApp:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


__all__ = ["ServeOptions", "WebApp", "is_loopback"]
