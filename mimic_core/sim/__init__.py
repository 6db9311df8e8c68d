"""Synthetic sidewalk world, fisheye renderer and teleoperation driver -> MCAP logs."""

from mimic_core.sim.classes import CLASS_NAMES, CocoClass
from mimic_core.sim.scene import Pedestrian, Scene
from mimic_core.sim.scene_render import SceneRenderer, render_scene_images
from mimic_core.sim.world import generate_scene

__all__ = ["CLASS_NAMES", "CocoClass", "Pedestrian", "Scene", "SceneRenderer", "generate_scene", "render_scene_images"]
