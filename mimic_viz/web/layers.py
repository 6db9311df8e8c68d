"""The web UI's 3-D scene: one viser node tree per open log, every layer toggleable.

Node tree (names as viser takes them)::

    /world                 local world frame; with "follow", the inverse of the ego pose (the robot stays put)
      grid                 the ground grid
      path                 the driven (odometry) path                        static per log
      future               the recorded 8 s ahead of the current frame
      goal                 the catalog's goal (a closed-loop drive: the policy step's goal)
      route, waypoints     a closed-loop drive's route and its waypoints     static per log
      end                  where a closed-loop drive ended (red: not reached)  static per log
      modes/others, best   the policy's final modes, coloured by score, best in green
      whatif/...           the "what if" window: recorded, shifted history, recovery label, the policy's modes
      ego                  the robot's pose at the current frame
        body               the robot
        anchors/I..L       each horizon's anchors (ego frame: static, carried by the pose)
        camera             the camera's mount
          frustum          the camera frustum carrying the current image (JPEG)
          cloud            the current frame's coloured point cloud (camera frame, float32)
        cameras/NAME       each other camera's mount (a log with several cameras)
          frustum          its frustum carrying its image nearest the current frame

Static geometry is sent once per log and toggled by visibility; a frame
change updates the ego pose, the image, the cloud and the few small lines
(props of the existing nodes, no node is re-created). Lines lie a few
centimetres above the ground so the cloud's ground points do not hide them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mimic_viz import style
from mimic_viz.style import WEB

#: heights of the lines above the ground, m
PATH_Z, FUTURE_Z, MODES_Z, ANCHORS_Z, WHATIF_Z, ROUTE_Z = 0.04, 0.08, 0.1, 0.03, 0.12, 0.02
#: the robot's box (length, width, height), m
BODY = (0.72, 0.56, 0.6)
#: the ambient light's intensity (viser's default lights light the faces turned to them)
AMBIENT = 1.0
#: the frustum's size (distance to its image plane), m
FRUSTUM_SCALE = 0.6


@dataclass(frozen=True)
class LayerSpec:
    """A layer the user can toggle: ``key``, the checkbox ``label``, a ``hint``, shown by ``default``."""

    key: str
    label: str
    hint: str
    default: bool = True


LAYERS: tuple[LayerSpec, ...] = (
    LayerSpec("cloud", "Point cloud", "the current frame's coloured points, from depth"),
    LayerSpec("robot", "Robot and camera", "the robot's body and the camera frustum with the current image"),
    LayerSpec("cameras", "Other cameras", "each other camera's frustum with its current image (several cameras)"),
    LayerSpec("path", "Driven path", "the odometry path of the whole log"),
    LayerSpec("future", "Ground-truth future", "the recorded path over the next 8 s"),
    LayerSpec("goal", "Goal", "the catalog's goal of the current sample (closed loop: the step's waypoint)"),
    LayerSpec("modes", "Predicted modes", "the policy's final modes, best in green (closed loop: the one followed)"),
    LayerSpec("route", "Closed-loop route", "a closed-loop drive's route, its waypoints and where it ended"),
    LayerSpec("anchors_I", "Anchors I (1 s)", "the 1 s head's anchors at the current pose", False),
    LayerSpec("anchors_S", "Anchors S (2 s)", "the 2 s head's anchors at the current pose", False),
    LayerSpec("anchors_M", "Anchors M (4 s)", "the 4 s head's anchors at the current pose", False),
    LayerSpec("anchors_L", "Anchors L (8 s)", "the 8 s head's anchors at the current pose", False),
    LayerSpec("whatif", "What-if paths", "the shifted history, its recovery label and the policy's answer"),
    LayerSpec("grid", "Ground grid", "1 m cells, 5 m sections"),
)
LAYER_KEYS = tuple(spec.key for spec in LAYERS)
ANCHOR_HEADS = ("I", "S", "M", "L")


def light_scene(scene) -> None:
    """Light ``scene`` (a viser ``SceneApi``, one browser's or the server's) by lamps alone: viser's default
    lights without their shadow maps and an even ambient light, in place of viser's image-based environment
    map. A point cloud, camera images and flat boxes gain nothing from reflections or shadows; without a GPU
    (software WebGL: a remote desktop, a CI machine) the map's prefiltering and per-pixel sampling and the
    shadow passes cost most of each frame, and viser applies its messages, the panel's text too, once a frame."""
    scene.configure_environment_map(None)
    scene.configure_default_lights(enabled=True, cast_shadow=False)
    scene.add_light_ambient("/ambient", intensity=AMBIENT)


def yaw_wxyz(yaw: float) -> np.ndarray:
    """The quaternion (w, x, y, z) of a rotation by ``yaw`` about +z."""
    return np.array([math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)])


def polyline_segments(xy: np.ndarray, z: float) -> np.ndarray:
    """A polyline (N, 2) -> its N - 1 segments (N - 1, 2, 3) float32 at height ``z``."""
    xy = np.asarray(xy, np.float32).reshape(-1, 2)
    if len(xy) < 2:
        return np.zeros((0, 2, 3), np.float32)
    p = np.column_stack([xy, np.full(len(xy), z, np.float32)])
    return np.stack([p[:-1], p[1:]], axis=1)


def many_segments(lines: list[np.ndarray], colors: list, z: float) -> tuple[np.ndarray, np.ndarray]:
    """Polylines with a colour each -> segments (S, 2, 3) and per-point colours (S, 2, 3) uint8."""
    segs, cols = [], []
    for xy, c in zip(lines, colors):
        s = polyline_segments(xy, z)
        segs.append(s)
        cols.append(np.broadcast_to(np.asarray(c, np.uint8), s.shape).copy())
    if not segs:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    return np.concatenate(segs), np.concatenate(cols)


class SceneLayers:
    """The nodes of one log's scene in a viser ``server`` (see the module docstring).

    ``visible``: {layer key: bool} shared with the app (a toggle applies to
    the current and every later log). Nodes without data (no goal at this
    frame, no modes) are hidden whatever their layer says.
    """

    def __init__(self, server, scene, visible: dict[str, bool]):
        self.server = server
        self.scene = scene
        self.visible = visible
        self.follow = True
        self._has_data: dict[str, bool] = {}
        self._layer_of: dict[str, str] = {}
        self.nodes: dict[str, object] = {}
        self._build()

    # -- building ------------------------------------------------------------------------------
    def _add(self, name: str, layer: str, handle, has_data: bool = True):
        self.nodes[name] = handle
        self._layer_of[name] = layer
        self._has_data[name] = has_data
        handle.visible = self.visible.get(layer, True) and has_data
        return handle

    def _build(self) -> None:
        api = self.server.scene
        sc = self.scene
        empty_segs = np.zeros((0, 2, 3), np.float32)
        self.world = api.add_frame("/world", show_axes=False)
        self._add(
            "grid",
            "grid",
            api.add_grid(
                "/world/grid",
                width=200.0,
                height=200.0,
                cell_size=1.0,
                section_size=5.0,
                infinite_grid=True,
                cell_color=style.WEB_GRID.rgb,
                section_color=style.WEB_GRID_SECTION.rgb,
                fade_distance=60.0,
                position=(0.0, 0.0, -0.005),
            ),
        )
        path = polyline_segments(sc.driven_path, PATH_Z)
        self._add(
            "path",
            "path",
            api.add_line_segments("/world/path", path, style.ODOMETRY.rgb, thickness=WEB.path_m),
            has_data=len(path) > 0,
        )
        self._add(
            "future",
            "future",
            api.add_line_segments("/world/future", empty_segs, style.TRUTH.rgb, thickness=WEB.future_m),
            has_data=False,
        )
        self._add(
            "goal",
            "goal",
            api.add_icosphere("/world/goal", radius=WEB.goal_radius_m, color=style.GOAL.rgb),
            has_data=False,
        )
        self._build_route(api)
        self._add(
            "modes/others",
            "modes",
            api.add_line_segments(
                "/world/modes/others", empty_segs, np.zeros((0, 2, 3), np.uint8), thickness=WEB.mode_m
            ),
            has_data=False,
        )
        self._add(
            "modes/best",
            "modes",
            api.add_line_segments("/world/modes/best", empty_segs, style.BEST_MODE.rgb, thickness=WEB.best_mode_m),
            has_data=False,
        )
        for part, color in (("recorded", style.TRUTH), ("history", style.PERTURBED_HISTORY), ("label", style.RECOVERY)):
            self._add(
                f"whatif/{part}",
                "whatif",
                api.add_line_segments(f"/world/whatif/{part}", empty_segs, color.rgb, thickness=WEB.whatif_m),
                has_data=False,
            )
        self._add(
            "whatif/modes",
            "whatif",
            api.add_line_segments(
                "/world/whatif/modes", empty_segs, np.zeros((0, 2, 3), np.uint8), thickness=WEB.mode_m
            ),
            has_data=False,
        )
        self.ego = api.add_frame("/world/ego", show_axes=False)
        self._add(
            "body",
            "robot",
            api.add_box(
                "/world/ego/body", color=style.EGO.rgb, dimensions=BODY, opacity=0.85, position=(0.0, 0.0, BODY[2] / 2)
            ),
        )
        anchors = sc.anchors or {}
        for head in ANCHOR_HEADS:
            a = anchors.get(head)
            lines = [] if a is None else [np.vstack([[0.0, 0.0], k[:, :2]]) for k in a]
            segs, _ = many_segments(lines, [style.HEAD_COLORS[head].rgb] * len(lines), ANCHORS_Z)
            self._add(
                f"anchors/{head}",
                f"anchors_{head}",
                api.add_line_segments(
                    f"/world/ego/anchors/{head}", segs, style.HEAD_COLORS[head].rgb, thickness=WEB.anchor_m
                ),
                has_data=len(segs) > 0,
            )
        self.camera = None
        if sc.has_camera:
            T = sc.excerpt.mount.T_ego_cam
            self.camera = api.add_frame(
                "/world/ego/camera",
                show_axes=False,
                wxyz=np.asarray(T.as_quat()),
                position=np.asarray(T.translation, np.float64),
            )
            fov, aspect = sc.camera_fov
            self._add(
                "frustum",
                "robot",
                api.add_camera_frustum(
                    "/world/ego/camera/frustum",
                    fov=fov,
                    aspect=aspect,
                    scale=FRUSTUM_SCALE,
                    color=style.EGO.rgb,
                    thickness=WEB.frustum_m,
                    format="jpeg",
                    jpeg_quality=85,
                ),
            )
            self._add(
                "cloud",
                "cloud",
                api.add_point_cloud(
                    "/world/ego/camera/cloud",
                    np.zeros((1, 3), np.float32),
                    np.zeros((1, 3), np.uint8),
                    point_size=WEB.cloud_point_m,
                    precision="float32",
                    point_shape="square",
                    point_shading="flat",
                ),
                has_data=False,
            )

        for name in sc.other_cameras:
            T = sc.log.mount_of(name).T_ego_cam
            api.add_frame(
                f"/world/ego/cameras/{name}",
                show_axes=False,
                wxyz=np.asarray(T.as_quat()),
                position=np.asarray(T.translation, np.float64),
            )
            fov, aspect = sc.other_fov(name)
            self._add(
                f"cameras/{name}",
                "cameras",
                api.add_camera_frustum(
                    f"/world/ego/cameras/{name}/frustum",
                    fov=fov,
                    aspect=aspect,
                    scale=FRUSTUM_SCALE,
                    color=style.CAMERAS.rgb,
                    thickness=WEB.frustum_m,
                    format="jpeg",
                    jpeg_quality=85,
                ),
            )

    def _build_route(self, api) -> None:
        """A closed-loop drive's route (polyline and waypoints) and its end, static (nothing for other logs)."""
        sc = self.scene
        route = sc.route
        drive = sc.closed_loop
        if route is None or drive is None:
            return
        line, wps = route
        self._add(
            "route",
            "route",
            api.add_line_segments(
                "/world/route", polyline_segments(line, ROUTE_Z), style.ROUTE_ON_DARK.rgb, thickness=WEB.path_m
            ),
        )
        pts = np.column_stack([wps, np.full(len(wps), ROUTE_Z)]).astype(np.float32)
        self._add(
            "waypoints",
            "route",
            api.add_point_cloud(
                "/world/waypoints",
                pts,
                np.tile(np.array(style.WAYPOINT.rgb, np.uint8), (len(pts), 1)),
                point_size=WEB.waypoint_m,
                point_shape="circle",
                precision="float32",
            ),
        )
        if drive.outcome is not None:
            ex, ey, _ = drive.end_pose()
            lx, ly = sc.local(np.array([ex, ey]))
            color = style.OUTCOME_FAILED if drive.failed else style.OUTCOME_REACHED
            self._add(
                "end",
                "route",
                api.add_icosphere(
                    "/world/end",
                    radius=WEB.end_radius_m,
                    color=color.rgb,
                    opacity=0.6,
                    position=(float(lx), float(ly), 0.0),
                ),
            )

    def remove(self) -> None:
        """Take this log's nodes out of the scene."""
        self.world.remove()

    # -- visibility -----------------------------------------------------------------------------
    def _set_data(self, name: str, has: bool) -> None:
        self._has_data[name] = has
        self.nodes[name].visible = has and self.visible.get(self._layer_of[name], True)

    def apply_visibility(self) -> None:
        """Show or hide every node as its layer and its data say."""
        for name, h in self.nodes.items():
            h.visible = self._has_data[name] and self.visible.get(self._layer_of[name], True)

    def shown(self, name: str) -> bool:
        """Whether node ``name`` (e.g. ``cloud``, ``modes/best``) is visible now."""
        return bool(self.nodes[name].visible) if name in self.nodes else False

    # -- per frame ------------------------------------------------------------------------------
    def show_frame(self, i: int) -> None:
        """Move the scene to frame ``i``: the pose, the image and cloud, the future, the goal, the modes."""
        sc = self.scene
        pose = sc.pose(i)
        self.ego.position = np.array([pose.x, pose.y, 0.0])
        self.ego.wxyz = yaw_wxyz(pose.yaw)
        self.set_follow(self.follow, pose)
        if sc.has_camera:
            img = sc.display_image(i)
            if img is not None and "frustum" in self.nodes:
                self.nodes["frustum"].image = img
            if self.visible.get("cameras", True):
                for name in sc.other_cameras:
                    other = sc.other_image(name, i)
                    if other is not None:
                        self.nodes[f"cameras/{name}"].image = other
            if self.visible.get("cloud", True):
                pts, cols = sc.cloud(i)
                if len(pts):
                    h = self.nodes["cloud"]
                    h.points = pts
                    h.colors = cols
                self._set_data("cloud", len(pts) > 0)
        fut = polyline_segments(sc.future(i), FUTURE_Z)
        if len(fut):
            self.nodes["future"].points = fut
        self._set_data("future", len(fut) > 0)
        goal = sc.goal(i)
        if goal is not None:
            self.nodes["goal"].position = np.array([goal[0], goal[1], WEB.goal_radius_m])
        self._set_data("goal", goal is not None)
        self._show_modes(sc.modes(i))
        self.clear_whatif()

    def refresh_cloud(self, i: int) -> None:
        """Send frame ``i``'s cloud (after the cloud layer was switched on: it is not sent while off)."""
        if self.scene.has_camera:
            pts, cols = self.scene.cloud(i)
            if len(pts):
                self.nodes["cloud"].points = pts
                self.nodes["cloud"].colors = cols
            self._set_data("cloud", len(pts) > 0)

    def set_follow(self, follow: bool, pose=None) -> None:
        """With ``follow`` the world moves so the robot stays at the origin facing +x; else the world stays."""
        self.follow = follow
        if follow and pose is not None:
            c, s = math.cos(-pose.yaw), math.sin(-pose.yaw)
            self.world.wxyz = yaw_wxyz(-pose.yaw)
            self.world.position = np.array([-(c * pose.x - s * pose.y), -(s * pose.x + c * pose.y), 0.0])
        elif not follow:
            self.world.wxyz = np.array([1.0, 0.0, 0.0, 0.0])
            self.world.position = np.zeros(3)

    def _show_modes(self, modes) -> None:
        if modes is None:
            self._set_data("modes/others", False)
            self._set_data("modes/best", False)
            return
        colors = style.mode_colors(modes.scores)
        others = [k for k in range(len(modes.scores)) if k != modes.best]
        segs, cols = many_segments([modes.paths[k] for k in others], [colors[k].rgb for k in others], MODES_Z)
        if len(segs):
            h = self.nodes["modes/others"]
            h.points = segs
            h.colors = cols
        self._set_data("modes/others", len(segs) > 0)
        self.nodes["modes/best"].points = polyline_segments(modes.paths[modes.best], MODES_Z + 0.01)
        self._set_data("modes/best", True)

    # -- the what-if window -----------------------------------------------------------------------
    def show_whatif(self, result) -> None:
        """Draw a :class:`~mimic_viz.web.whatif.WhatIfResult`'s paths (local frame)."""
        for part, xy in (("recorded", result.recorded_xy), ("history", result.history_xy), ("label", result.label_xy)):
            segs = polyline_segments(xy, WHATIF_Z)
            if len(segs):
                self.nodes[f"whatif/{part}"].points = segs
            self._set_data(f"whatif/{part}", len(segs) > 0)
        if result.modes is not None:
            colors = style.mode_colors(result.modes.scores)
            segs, cols = many_segments(list(result.modes.paths), [c.rgb for c in colors], WHATIF_Z + 0.01)
            if len(segs):
                h = self.nodes["whatif/modes"]
                h.points = segs
                h.colors = cols
            self._set_data("whatif/modes", len(segs) > 0)
        else:
            self._set_data("whatif/modes", False)

    def clear_whatif(self) -> None:
        for part in ("recorded", "history", "label", "modes"):
            if self._has_data.get(f"whatif/{part}"):
                self._set_data(f"whatif/{part}", False)


__all__ = ["LAYERS", "LAYER_KEYS", "LayerSpec", "SceneLayers", "many_segments", "polyline_segments", "yaw_wxyz"]
