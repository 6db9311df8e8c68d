"""Several browsers at once: a session each, none waiting on another, and clients that leave mid-change.

The browsers are :class:`~mimic_viz.web.wsclient.ViserClient` s: websockets
speaking viser's protocol over loopback (the GUI messages a browser sends,
the batches it receives), so the tests can stop a what-if or a frame change
half way (a gate in front of it) and close a client right then.
"""

from __future__ import annotations

import gc
import shutil
import threading
import time
import weakref

import pytest
from webhelpers import Gate, GatedWhatIf

from mimic_viz.web import ServeOptions, WebApp
from mimic_viz.web.wsclient import ViserClient

WHATIF_FRAME = 100  # 5 s into drive/log_000.mcap: a window the expansion perturbs


@pytest.fixture
def app(web_root):
    with WebApp(web_root, ServeOptions(port=0)) as a:
        yield a


def _connect(app, n: int) -> tuple[list[ViserClient], list]:
    clients = [ViserClient(app.port) for _ in range(n)]
    sessions = app.wait_for_sessions(n)
    assert len(sessions) == n
    for c in clients:
        c.wait_ready()
    return clients, sessions


def _until(predicate, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.02)
    return True


def _scrub(client: ViserClient, i: int, timeout_s: float = 10.0) -> None:
    """Move the client's frame slider to ``i`` and wait until its page says that frame."""
    seq = client.html_seq
    client.set_value(client.element("Frame", "GuiSliderMessage"), i)
    client.wait_html(rf"frame {i + 1} / ", after=seq, timeout_s=timeout_s)


def test_each_browser_has_its_own_frame_and_layers(app):
    clients, (a, b) = _connect(app, 2)
    try:
        assert app.session is a and app._api is None  # the API's session gave way to the first browser
        one = lambda: sum(el["label"] == "Frame" for el in clients[0].elements.values()) == 1  # noqa: E731
        assert clients[0].wait(one, 10)  # the API's GUI (the shared scope) left every page
        _scrub(clients[0], 40)
        _scrub(clients[1], 200)
        assert (a.frame, b.frame) == (40, 200) and app.frame == 40
        assert clients[0].frame_shown() == 40 and clients[1].frame_shown() == 200
        a.set_layer("cloud", False)
        assert not a.layers.shown("cloud") and b.layers.shown("cloud") and b.visible["cloud"]
        a.open_log("short/log_001.mcap")
        assert a.log_name == "short/log_001.mcap" and b.log_name == "drive/log_000.mcap" and len(b.scene) == 320
        assert a.log is not b.log  # a reader each: a reader is not shared between threads
    finally:
        for c in clients:
            c.close()
    assert _until(lambda: not app.sessions), app.sessions
    assert app.session.client_id is None and app.session.frame == 0  # the API's session is back


def test_every_browser_gets_a_scene_lit_by_lamps_without_an_environment_map_or_shadows(app):
    # What keeps a browser without a GPU fast (docs/web-ui.md): viser's image-based environment map and its
    # shadow maps are off for every page, and an ambient light keeps the faces turned from the lamps lit.
    clients, _ = _connect(app, 2)
    try:
        for c in clients:
            assert c.wait(lambda c=c: len(c.lighting) >= 3, 10), c.lighting
            env, lamps = c.lighting["EnvironmentMapMessage"], c.lighting["EnableLightsMessage"]
            assert env["hdri_data"] is None
            assert lamps["enabled"] and not lamps["cast_shadow"]
            assert c.lighting["AmbientLightMessage"]["props"]["intensity"] > 0
    finally:
        for c in clients:
            c.close()


def test_a_what_if_does_not_hold_up_another_browsers_scrubbing(app, capfd):
    clients, (a, b) = _connect(app, 2)
    try:
        _scrub(clients[0], WHATIF_FRAME)
        gated = GatedWhatIf(a._what_ifs())
        a._whatif = gated
        seq = clients[0].html_seq
        clients[0].click(clients[0].element("Re-synthesise this window"))
        assert gated.run.waiting.wait(10) and a.busy == "a what-if"
        for i in (10, 60, 150):  # while the what-if is held, the other browser scrubs
            _scrub(clients[1], i, timeout_s=5.0)
        assert b.frame == 150 and a.busy == "a what-if"
        gated.run.open.set()
        clients[0].wait_html("re-rendered", after=seq, timeout_s=20)
        assert a.last_whatif is not None and a.last_whatif.frame == a.scene.frame_number(WHATIF_FRAME)
        assert b.last_whatif is None
    finally:
        for c in clients:
            c.close()
    assert "Traceback" not in capfd.readouterr().err


def _left_line(err: str, who: int) -> list[str]:
    return [line for line in err.splitlines() if line.startswith(f"mimic serve: client {who} left")]


@pytest.fixture()
def said(monkeypatch):
    """Every line the server says (``say``), as a list filled on the server's threads: read from there, not
    from captured stderr, whose read-and-truncate can lose bytes that another thread writes meanwhile."""
    from mimic_viz.web import app as app_module
    from mimic_viz.web import session as session_module

    lines: list[str] = []
    original = session_module.say

    def record(message: str) -> None:
        lines.append(f"mimic serve: {message}")
        original(message)

    monkeypatch.setattr(session_module, "say", record)
    monkeypatch.setattr(app_module, "say", record)
    return lines


def _said_until_left(said: list[str], who: int, timeout: float = 10.0) -> str:
    """The server's lines once client ``who``'s leaving is among them (it is said after the session is
    closed, on the thread that noticed the client go, so it may come a moment after the test sees it)."""
    deadline = time.monotonic() + timeout
    while not _left_line("\n".join(said), who) and time.monotonic() < deadline:
        time.sleep(0.05)
    return "\n".join(said)


def test_a_browser_that_leaves_during_a_what_if_is_freed(app, capfd, said):
    clients, (a, b) = _connect(app, 2)
    _scrub(clients[0], WHATIF_FRAME)
    gated = GatedWhatIf(a._what_ifs())
    a._whatif = gated
    clients[0].click(clients[0].element("Re-synthesise this window"))
    assert gated.run.waiting.wait(10)
    gone = weakref.ref(a)
    who = a.client_id
    clients[0].close()  # the tab closed while its answer is being computed
    assert clients[1].wait(lambda: len(app.sessions) == 1, 10) and list(app.sessions.values()) == [b]
    _scrub(clients[1], 77)  # the others are served meanwhile
    gated.run.open.set()
    assert clients[1].wait(lambda s=a: s.log is None, 20)  # the answer came, was dropped, the session closed
    assert a.last_whatif is None and a.scene is None and a.layers is None
    del a, gated
    _scrub(clients[1], 78)
    clients[1].close()
    assert _until(lambda: not app.sessions), app.sessions
    gc.collect()
    assert gone() is None, "something still holds the session of the client that left"
    lines = _left_line(_said_until_left(said, who), who)
    assert len(lines) == 1 and "during a what-if (its answer dropped)" in lines[0], said
    assert "Traceback" not in capfd.readouterr().err


def test_a_browser_that_leaves_during_a_frame_change_is_freed(app, capfd, said):
    clients, (a, b) = _connect(app, 2)
    gate = Gate(a.layers.show_frame)
    a.layers.show_frame = gate
    clients[0].set_value(clients[0].element("Frame", "GuiSliderMessage"), 90)
    assert gate.waiting.wait(10) and a.busy == "a frame change"
    who = a.client_id
    gone = weakref.ref(a)
    clients[0].close()
    assert clients[1].wait(lambda: len(app.sessions) == 1, 10)
    _scrub(clients[1], 33)
    gate.open.set()
    assert clients[1].wait(lambda s=a: s.log is None, 20)
    del a, gate
    _scrub(clients[1], 34)
    gc.collect()
    assert gone() is None, "something still holds the session of the client that left"
    clients[1].close()
    lines = _left_line(_said_until_left(said, who), who)
    assert len(lines) == 1 and "during a frame change" in lines[0], said
    assert "Traceback" not in capfd.readouterr().err


def test_a_reload_during_a_what_if_gets_a_new_session(app, capfd, said):
    (old,), (a,) = _connect(app, 1)
    _scrub(old, WHATIF_FRAME)
    gated = GatedWhatIf(a._what_ifs())
    a._whatif = gated
    old.click(old.element("Re-synthesise this window"))
    assert gated.run.waiting.wait(10)
    old.close()  # a reload: the old page's connection ends, a new one comes
    with ViserClient(app.port) as new:
        assert new.wait(lambda: len(app.sessions) == 1 and a.client_id not in app.sessions, 20)
        (fresh,) = app.wait_for_sessions(1)
        assert fresh is not a and fresh.frame == 0
        new.wait_ready()
        _scrub(new, 120)
        gated.run.open.set()
        assert new.wait(lambda: a.log is None, 20)
        assert fresh.last_whatif is None and a.last_whatif is None  # the old answer went nowhere
        seq = new.html_seq
        new.click(new.element("Re-synthesise this window"))  # the new page's own what-if works
        new.wait_html("re-rendered", after=seq, timeout_s=30)
        assert fresh.last_whatif is not None
    assert len(_left_line(_said_until_left(said, a.client_id), a.client_id)) == 1, said
    assert "Traceback" not in capfd.readouterr().err


def test_two_readers_of_one_log_on_two_threads_read_it_intact(web_root, recwarn):
    """Sessions read their logs on viser's threads at once: every chunk decompresses (a zstd decompressor
    shared between threads corrupted some)."""
    from mimic_core.io import open_log

    logs = [open_log(web_root / "drive" / "log_000.mcap") for _ in range(3)]
    try:
        out: dict[int, int] = {}

        def read(k: int) -> None:
            log = logs[k]
            out[k] = sum(
                log.frames.image(n).size > 0 and log.frames.depth(n) is not None for n in range(len(log.frames))
            )

        threads = [threading.Thread(target=read, args=(k,)) for k in range(3)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert out == {k: len(logs[0].frames) for k in range(3)}
        assert not [w for w in recwarn if "does not decompress" in str(w.message)]
    finally:
        for log in logs:
            log.close()


def test_a_log_replaced_on_disk_is_reopened(web_root, tmp_path, capfd):
    root = tmp_path / "root"
    root.mkdir()
    log = root / "log.mcap"
    shutil.copy(web_root / "drive" / "log_000.mcap", log)
    with WebApp(root, ServeOptions(port=0)) as app:
        clients, (a, b) = _connect(app, 2)
        try:
            _scrub(clients[0], 200)
            _scrub(clients[1], 60)
            replacement = tmp_path / "new.mcap"
            shutil.copy(web_root / "short" / "log_001.mcap", replacement)
            replacement.replace(log)  # written elsewhere, moved over it: a new file under the old name
            _scrub(clients[1], 61)  # 3 s: inside the 4 s log
            assert len(b.scene) == 80 and b.frame == 61
            old_reader = a.log
            a.set_frame(201)  # past the new log's end: clamped to its last frame
            assert len(a.scene) == 80 and a.frame == 79 and a.log is not old_reader
            err = capfd.readouterr().err
            said = [line for line in err.splitlines() if "changed on disk" in line]
            assert len(said) == 2 and all("reopened it (80 frames)" in line for line in said), err

            # rewritten in place (the inode both readers map) with what cannot be read yet: nothing is read
            log.write_bytes(b"\x89MCAP0\r\n" + b"\0" * 100)
            assert a.set_frame(10) == 0.0 and a.frame == 79 and "being rewritten on disk" in a.panel.info.content
            shutil.copy(web_root / "drive" / "log_000.mcap", log)  # ... and then written in full
            a.set_frame(11)
            assert len(a.scene) == 320 and a.frame == 11
            _scrub(clients[1], 12)
            assert len(b.scene) == 320
            # replaced by a file that cannot be read: the old one lives on for the readers
            (tmp_path / "bad.mcap").write_bytes(b"not an mcap file")
            (tmp_path / "bad.mcap").replace(log)
            _scrub(clients[0], 13)
            assert len(a.scene) == 320 and a.frame == 13
            err = capfd.readouterr().err
            lines = err.splitlines()
            assert sum("cannot be read yet" in x and "keeps its frame until it can" in x for x in lines) == 1, err
            assert sum("reopened it (320 frames)" in x for x in lines) == 2, err
            assert sum("cannot be read yet" in x and "keeps the copy it had" in x for x in lines) == 1, err
            assert "Traceback" not in err
        finally:
            for c in clients:
                c.close()


def test_a_callback_whose_browser_left_ends_quietly_and_other_errors_still_show():
    from mimic_core.errors import ConfigError
    from mimic_viz.web.callbacks import SessionClosed, when_open

    calls = []

    def left(event):
        calls.append(event)
        raise SessionClosed("client 3 is closed")

    def broken(event):
        raise ConfigError("a real bug")

    assert when_open(left)("e") is None and calls == ["e"]  # viser prints nothing for it
    with pytest.raises(ConfigError, match="a real bug"):
        when_open(broken)("e")
