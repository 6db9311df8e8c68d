"""A viser client without a browser: one websocket speaking viser's protocol (benchmarks, tests).

:class:`ViserClient` connects to a :class:`~mimic_viz.web.app.WebApp` over
loopback as a browser tab does (the ``viser-v<version>`` subprotocol, a
first camera message, after which viser counts it as connected and the app
builds its session), decodes what the server sends (zstd-compressed msgpack
batches followed by raw array buffers, which are counted, not decoded) and
keeps the GUI it was given: the elements by label, and the HTML panels'
contents as they change. It moves the GUI as a person does, by sending the
same ``GuiUpdateMessage`` the browser sends (:meth:`ViserClient.set_value`,
:meth:`ViserClient.click`), and can wait for the page to say something
(:meth:`ViserClient.wait_html`): the frame summary's ``frame K / N``, the
what-if's summary. Nothing here is needed to serve.
"""

from __future__ import annotations

import re
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import msgspec
from websockets.sync.client import connect

#: the camera a browser reports first (the numbers do not matter to the web UI; viser needs one)
CAMERA: dict[str, Any] = {
    "type": "ViewerCameraMessage",
    "wxyz": (1.0, 0.0, 0.0, 0.0),
    "position": (-4.0, -2.2, 2.8),
    "fov": 1.0,
    "near": 0.01,
    "far": 1000.0,
    "image_height": 600,
    "image_width": 960,
    "look_at": (3.5, 0.0, 0.4),
    "up_direction": (0.0, 0.0, 1.0),
}
#: the frame summary's "frame K / N" (K from 1), :func:`~mimic_viz.web.panels.frame_info_html`
FRAME_RE = re.compile(r"frame (\d+) / (\d+)")
#: HTML updates kept for :meth:`ViserClient.wait_html`
HTML_KEPT = 256


def decode_batch(raw: bytes) -> list[dict]:
    """One server-to-client websocket message -> its viser messages (dicts with ``type``; arrays left out).

    The layout: 8 bytes the msgpack size, 8 bytes its zstd-compressed size, the compressed msgpack
    (``{"messages": [...], ...}``), then the raw buffers its arrays point to."""
    import zstandard

    n = int.from_bytes(raw[:8], "little")
    c = int.from_bytes(raw[8:16], "little")
    inner = msgspec.msgpack.decode(zstandard.ZstdDecompressor().decompress(raw[16 : 16 + c], max_output_size=n))
    return list(inner["messages"])


class ViserClient:
    """One loopback client of the viser server on ``port`` (see the module docstring)."""

    def __init__(self, port: int, host: str = "127.0.0.1"):
        import viser

        self._encode = msgspec.msgpack.encode
        self.ws = connect(
            f"ws://{host}:{port}", subprotocols=[f"viser-v{viser.__version__}"], max_size=None, compression=None
        )
        self._cond = threading.Condition()
        #: live GUI elements: uuid -> {"type", "label", "value", "order"}
        self.elements: dict[str, dict] = {}
        #: HTML contents as they arrived: (sequence number, seconds (perf_counter), uuid, content)
        self.html: deque[tuple[int, float, str, str]] = deque(maxlen=HTML_KEPT)
        self.html_seq = 0
        #: how the scene is lit, as last received: message type (``EnvironmentMapMessage``,
        #: ``EnableLightsMessage``, ``AmbientLightMessage``, ...) -> the message
        self.lighting: dict[str, dict] = {}
        self.bytes_received = 0
        self.batches = 0
        self.closed = False
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="viser-client", daemon=True)
        self._thread.start()
        self.send(CAMERA)

    # -- receiving ------------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            for raw in self.ws:
                t = time.perf_counter()
                msgs = decode_batch(raw) if isinstance(raw, bytes) else []
                with self._cond:
                    self.bytes_received += len(raw)
                    self.batches += 1
                    for m in msgs:
                        self._take(m, t)
                    self._cond.notify_all()
        except Exception as e:  # noqa: BLE001 - the connection ended (closed here, or by the server)
            if not self.closed:
                self.error = e
        finally:
            with self._cond:
                self.closed = True
                self._cond.notify_all()

    def _take(self, m: dict, t: float) -> None:
        kind = m.get("type", "")
        uuid = m.get("uuid")
        if kind in ("EnvironmentMapMessage", "EnableLightsMessage") or kind.endswith("LightMessage"):
            self.lighting[kind] = m
        elif kind == "GuiRemoveMessage":
            self.elements.pop(uuid, None)
        elif kind == "GuiUpdateMessage" and uuid in self.elements:
            upd = m.get("updates", {})
            el = self.elements[uuid]
            el.update({k: upd[k] for k in ("label", "value") if k in upd})
            if "content" in upd:
                self._html(uuid, str(upd["content"]), t)
        elif kind.startswith("Gui") and kind.endswith("Message") and uuid is not None and "props" in m:
            props = m["props"]
            self.elements[uuid] = {
                "type": kind,
                "label": props.get("label"),
                "value": m.get("value"),
                "order": props.get("order", 0),
            }
            if "content" in props:
                self._html(uuid, str(props["content"]), t)

    def _html(self, uuid: str, content: str, t: float) -> None:
        self.html_seq += 1
        self.html.append((self.html_seq, t, uuid, content))

    # -- asking ---------------------------------------------------------------------------------
    def wait(self, predicate: Callable[[], bool], timeout_s: float = 10.0) -> bool:
        """Wait (up to ``timeout_s``) until ``predicate()`` holds, evaluated under the client's lock."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0 or self.closed:
                    return predicate()
                self._cond.wait(left)
            return True

    def element(self, label: str, kind: str | None = None) -> str | None:
        """The uuid of the newest live element labelled ``label`` (of type ``kind``, e.g. ``GuiSliderMessage``)."""
        with self._cond:
            hits = [
                (el["order"], u)
                for u, el in self.elements.items()
                if el["label"] == label and (kind is None or el["type"] == kind)
            ]
        return max(hits)[1] if hits else None

    def wait_element(self, label: str, kind: str | None = None, timeout_s: float = 30.0) -> str:
        """:meth:`element`, waiting for it to arrive (the session is built after the first camera message)."""
        found: list[str] = []

        def ready() -> bool:
            hits = [
                (el["order"], u)
                for u, el in self.elements.items()
                if el["label"] == label and (kind is None or el["type"] == kind)
            ]
            if hits:
                found.append(max(hits)[1])
            return bool(hits)

        if not self.wait(ready, timeout_s):
            raise TimeoutError(f"no {kind or 'element'} labelled {label!r} within {timeout_s:g} s")
        return found[-1]

    def wait_ready(self, timeout_s: float = 60.0) -> str:
        """Wait until the page is built (its frame slider and its first frame summary arrived, as a person
        waits for the page to load); the slider's uuid."""
        slider = self.wait_element("Frame", "GuiSliderMessage", timeout_s)
        self.wait_html(FRAME_RE, timeout_s=timeout_s)
        return slider

    def wait_html(self, pattern: str | re.Pattern, after: int = 0, timeout_s: float = 10.0) -> tuple[int, float, str]:
        """The first HTML content numbered after ``after`` that matches ``pattern``: (its number, its arrival
        (perf_counter seconds), the content); a :class:`TimeoutError` if none comes in ``timeout_s``."""
        rx = re.compile(pattern) if isinstance(pattern, str) else pattern
        got: list[tuple[int, float, str]] = []

        def seen() -> bool:
            for seq, t, _u, content in self.html:
                if seq > after and rx.search(content):
                    got.append((seq, t, content))
                    return True
            return False

        if not self.wait(seen, timeout_s):
            raise TimeoutError(f"nothing matching {rx.pattern!r} within {timeout_s:g} s")
        return got[0]

    def frame_shown(self) -> int | None:
        """The frame (0-based) the newest frame summary says, or None before the first."""
        with self._cond:
            for _seq, _t, _u, content in reversed(self.html):
                m = FRAME_RE.search(content)
                if m:
                    return int(m.group(1)) - 1
        return None

    # -- acting ---------------------------------------------------------------------------------
    def send(self, message: dict) -> None:
        """Send one client-to-server message (a dict with ``type``, as viser's client encodes it)."""
        self.ws.send(self._encode(message))

    def set_value(self, uuid: str, value: Any) -> None:
        """What moving a control in the browser sends: its new value."""
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})

    def click(self, uuid: str) -> None:
        """What clicking a button sends."""
        self.set_value(uuid, True)

    def close(self) -> None:
        """Close the connection (what closing the tab does) and wait for the reader to end."""
        self.closed = True
        try:
            self.ws.close()
        finally:
            self._thread.join(timeout=5.0)

    def __enter__(self) -> ViserClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["CAMERA", "FRAME_RE", "ViserClient", "decode_batch"]
