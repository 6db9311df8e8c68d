"""Synthetic sidewalk world, fisheye renderer and teleoperation driver -> MCAP logs.

- :func:`generate_scene` (:mod:`.world`): a procedural neighbourhood from a seed, as a :class:`Scene`
  (:mod:`.scene`: static solids, ground raster, pedestrians as :class:`Pedestrian`).
- :class:`SceneRenderer` / :func:`render_scene_images` (:mod:`.scene_render`): RGB, metric depth and
  semantic classes (the table in :mod:`mimic_core.semantics`) through any camera.
- :func:`drive` (:mod:`.driver`): a teleoperator-like drive along the route with the real-log quirks
  (:class:`QuirkConfig`), as a :class:`SimulatedDrive`.
- :func:`simulate_log` (:mod:`.simulate`): scene, drive and renders written as an MCAP log (:class:`SimConfig`).
"""

from mimic_core.sim.driver import QuirkConfig, SimulatedDrive, drive
from mimic_core.sim.scene import Pedestrian, Scene
from mimic_core.sim.scene_render import SceneRenderer, render_scene_images
from mimic_core.sim.simulate import SimConfig, simulate_log
from mimic_core.sim.world import generate_scene

__all__ = [
    "Pedestrian",
    "QuirkConfig",
    "Scene",
    "SceneRenderer",
    "SimConfig",
    "SimulatedDrive",
    "drive",
    "generate_scene",
    "render_scene_images",
    "simulate_log",
]
