"""Synthetic sidewalk world, fisheye renderer and teleoperation driver -> MCAP logs."""

from mimic_core.sim.render import Renderer, render
from mimic_core.sim.scene import Pedestrian, Scene
from mimic_core.sim.world import generate_scene

__all__ = ["Pedestrian", "Renderer", "Scene", "generate_scene", "render"]
