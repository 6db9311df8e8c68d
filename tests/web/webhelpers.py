"""Helpers of the web UI's tests (a module of its own: ``conftest`` is a name every test folder has)."""

from __future__ import annotations

import importlib.util
import sys
import threading
from pathlib import Path

#: the sample (of every 4th frame) whose final modes all drift 2 m further: the worst by far (frame 120, 6 s)
SPIKE = 30


def viz_helpers():
    """tests/viz/vizhelpers.py (hand-made PREDICTIONS, SAMPLES, errors and anchors), imported by path."""
    if "vizhelpers" not in sys.modules:
        spec = importlib.util.spec_from_file_location("vizhelpers", Path(__file__).parents[1] / "viz" / "vizhelpers.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules["vizhelpers"] = module
        spec.loader.exec_module(module)
    return sys.modules["vizhelpers"]


def quiet_sim(seconds: float, seed: int, width: int = 64, height: int = 36):
    from mimic_core.sim.driver import QuirkConfig
    from mimic_core.sim.simulate import SimConfig

    quiet = QuirkConfig.clean()
    return SimConfig(seconds=seconds, seed=seed, width=width, height=height, quirks=quiet)


class Gate:
    """Holds a call until opened, and says when one is waiting at it."""

    def __init__(self, inner):
        self.inner = inner
        self.waiting = threading.Event()
        self.open = threading.Event()

    def __call__(self, *args, **kwargs):
        self.waiting.set()
        assert self.open.wait(30), "the gate was never opened"
        return self.inner(*args, **kwargs)


class GatedWhatIf:
    """A session's :class:`~mimic_viz.web.whatif.WhatIf` whose ``run`` waits at a :class:`Gate`."""

    def __init__(self, whatif):
        self.whatif = whatif
        self.run = Gate(whatif.run)

    def __getattr__(self, name):
        return getattr(self.whatif, name)


def dismiss_notices(page) -> None:
    """Close viser's notifications (the "software WebGL" notice, known here) by a DOM click on each close
    button: no waiting for the button to be still, which a notice sliding out or a page busy rendering with
    software WebGL can keep from happening for longer than playwright's click waits."""
    page.locator(".mantine-Notification-closeButton").evaluate_all("buttons => buttons.forEach(b => b.click())")
