"""The "What if" folder: shift the current window sideways, see the re-synthesised view and the policy's answer.

An alpha slider (lateral shift, metres, + = left) and a profile choice;
"Re-synthesise" (and every later change of either, until the frame changes)
calls :meth:`~mimic_viz.web.session.ClientSession.what_if`. The original and the
perturbed current view are shown one above the other (the recorded future in
amber over the first, the recovery label in green over the second, and with
``--checkpoint`` the policy's modes), with a line that says how the policy's
best mode compares with the recovery label.

"Drag the goal" (with ``--checkpoint``) puts a goal gizmo in the 3-D view at
the sample's goal: wherever it is dropped, the policy is asked again on the
frame's recorded history with that goal (:meth:`~mimic_viz.web.session.ClientSession.what_if_goal`),
and its final modes are drawn from the robot (best in green), with a line
that says the goal's distance and bearing and where the best mode goes.
"""

from __future__ import annotations

import html

import numpy as np

from mimic_core.errors import MimicError
from mimic_viz import style
from mimic_viz.style import WEB
from mimic_viz.web.callbacks import when_open
from mimic_viz.web.layers import many_segments, polyline_segments
from mimic_viz.web.panels import blank_image
from mimic_viz.web.whatif import default_goal

#: the slider's range, metres (the expansion's PerturbConfig allows up to 5)
ALPHA_RANGE = (-1.5, 1.5)
#: the goal gizmo's nodes (under the world frame, so they follow the robot and leave with the log)
GOAL_ROOT = "/world/goal_whatif"
#: height of the goal what-if's lines above the ground, m (over the scene's other lines)
GOAL_WHATIF_Z = 0.14


def goal_summary_html(result) -> str:
    """What one :class:`~mimic_viz.web.whatif.GoalWhatIfResult` says, as HTML."""
    best = result.best_bearing_deg
    went = "does not move" if best is None else f"ends at bearing {best:+.0f}\u00b0"
    off = "" if best is None else f" ({abs((best - result.bearing_deg + 180) % 360 - 180):.0f}\u00b0 off the goal's)"
    return (
        f'<div style="font-size:0.85em;line-height:1.5;color:{style.INSET_TEXT.hex}">'
        f"goal {result.distance_m:.1f} m at bearing {result.bearing_deg:+.0f}\u00b0 (+ = left), frame "
        f"{result.frame}<br>policy ({result.policy_s:.2f} s): best mode {went}{html.escape(off)}</div>"
    )


def summary_html(result) -> str:
    """What one :class:`~mimic_viz.web.whatif.WhatIfResult` says, as HTML."""
    parts = [
        f"shift {result.alpha:+.2f} m ({html.escape(result.profile)}), frame {result.frame}",
        f"{100 * result.hole_fraction:.1f}% of the view filled in where the warp left holes, "
        f"{100 * result.unfilled_fraction:.1f}% still empty",
        f"{result.views_rendered} view(s) re-rendered in {result.synth_s:.2f} s",
    ]
    if result.modes is not None:
        best = result.modes.paths[result.modes.best]
        label = result.label_xy
        n = min(len(best), len(label))
        d1 = float(np.hypot(*(best[min(5, n - 1)] - label[min(5, n - 1)])))
        d8 = float(np.hypot(*(best[n - 1] - label[n - 1])))
        verdict = "recovers" if d1 < 1.0 else "does not recover"
        parts.append(
            f"policy ({result.policy_s:.2f} s): best mode {d1:.2f} m from the recovery label at 1 s, "
            f"{d8:.2f} m at {0.2 * (n - 1):.0f} s: it <b>{verdict}</b> (within 1 m at 1 s)"
        )
    else:
        parts.append("serve with --checkpoint RUN_DIR to see what the policy does from here")
    return (
        f'<div style="font-size:0.85em;line-height:1.5;color:{style.INSET_TEXT.hex}">' + "<br>".join(parts) + "</div>"
    )


class WhatIfPanel:
    """The "What if" folder of one :class:`~mimic_viz.web.session.ClientSession`."""

    def __init__(self, app):
        self.app = app
        gui = app.server.gui
        self.live = False
        with gui.add_folder("What if", order=3, expand_by_default=False):
            self.alpha = gui.add_slider(
                "Shift (m)",
                min=ALPHA_RANGE[0],
                max=ALPHA_RANGE[1],
                step=0.05,
                initial_value=0.5,
                hint="lateral shift of the window, + = left",
            )
            self.profile = gui.add_dropdown("Profile", ("sin", "raised_cosine"))
            self.run = gui.add_button("Re-synthesise this window")
            self.status = gui.add_html("")
            blank = blank_image()
            self.original = gui.add_image(blank, label="recorded view", format="jpeg", visible=False)
            self.perturbed = gui.add_image(blank, label="shifted view", format="jpeg", visible=False)
            self.drag_goal = gui.add_checkbox(
                "Drag the goal",
                initial_value=False,
                hint="a goal gizmo in the 3-D view: drop it anywhere and the policy "
                "is asked again with that goal (needs --checkpoint)",
            )
            self.goal_status = gui.add_html("")
        self._gizmo = self._goal_root = None
        self._goal_nodes: dict = {}
        self._quiet = False

        @self.drag_goal.on_update
        @when_open
        def _(_event) -> None:
            if self._quiet:
                return
            if self.drag_goal.value:
                self.start_goal()
            else:
                self.remove_goal()

        @self.run.on_click
        @when_open
        def _(_event) -> None:
            self.live = True
            self.refresh()

        for handle in (self.alpha, self.profile):
            handle.on_update(when_open(lambda _e: self.refresh() if self.live else None))

    def refresh(self):
        """Run the what-if for the controls' values; a skipped window is said in the status line."""
        self.status.content = '<div style="font-size:0.85em">re-synthesising\u2026</div>'
        try:
            return self.app.what_if(float(self.alpha.value), str(self.profile.value))
        except MimicError as e:
            self.original.visible = self.perturbed.visible = False
            self.status.content = f'<div style="font-size:0.85em;color:{style.GPS.hex}">{html.escape(str(e))}</div>'
            return None

    def show(self, result) -> None:
        live, self.live = self.live, False  # the controls say what is shown (also when asked through the API)
        try:
            self.alpha.value = float(np.clip(round(result.alpha, 2), *ALPHA_RANGE))
            self.profile.value = result.profile
        finally:
            self.live = live
        self.original.image = result.original
        self.perturbed.image = result.perturbed
        self.perturbed.label = f"shifted {result.alpha:+.2f} m: recovery label in green"
        self.original.label = "recorded view: ground truth in amber"
        self.original.visible = self.perturbed.visible = True
        self.status.content = summary_html(result)

    def frame_changed(self) -> None:
        """A new frame: the shown window is stale (its images hidden) until re-synthesised; the goal gizmo
        goes back to the new frame's goal, its modes hidden until it is dropped again."""
        if self.original.visible:
            self.original.visible = self.perturbed.visible = False
            self.status.content = ""
        self.live = False
        if self._gizmo is not None:
            self._hide_goal_modes()
            self._place_gizmo()
            self.goal_status.content = (
                '<div style="font-size:0.85em">drag the goal gizmo to ask the policy at this frame</div>'
            )

    def clear(self) -> None:
        """A new log: its scene was rebuilt (the gizmo went with it); the gizmo comes back if it was on, and
        goes to the goal of the first frame shown."""
        self._gizmo, self._goal_root, self._goal_nodes = None, None, {}
        if self.original.visible:
            self.original.visible = self.perturbed.visible = False
            self.status.content = ""
        self.live = False
        self.goal_status.content = ""
        if self.drag_goal.value and self.app.runner is not None:
            self._ensure_goal_nodes()

    # -- the goal what-if --------------------------------------------------------------------------------
    def _ensure_goal_nodes(self) -> None:
        """The gizmo (a goal marker on it) and the modes' lines, under :data:`GOAL_ROOT`, made once per log."""
        if self._gizmo is not None:
            return
        scene = self.app.server.scene
        self._goal_root = scene.add_frame(GOAL_ROOT, show_axes=False)
        self._gizmo = scene.add_transform_controls(
            f"{GOAL_ROOT}/gizmo", scale=1.2, active_axes=(True, True, False), disable_rotations=True, depth_test=False
        )
        scene.add_icosphere(f"{GOAL_ROOT}/gizmo/marker", radius=WEB.goal_radius_m, color=style.GOAL.rgb)
        empty = np.zeros((0, 2, 3), np.float32)
        self._goal_nodes = {
            "others": scene.add_line_segments(
                f"{GOAL_ROOT}/others", empty, np.zeros((0, 2, 3), np.uint8), thickness=WEB.mode_m, visible=False
            ),
            "best": scene.add_line_segments(
                f"{GOAL_ROOT}/best", empty, style.BEST_MODE.rgb, thickness=WEB.best_mode_m, visible=False
            ),
        }

        @self._gizmo.on_update
        @when_open
        def _(event) -> None:
            if event.phase == "end":  # dropped: ask once (not on every step of the drag)
                p = np.asarray(event.target.position, np.float64)
                self.ask_goal(float(p[0]), float(p[1]))

    def start_goal(self) -> None:
        """Show the goal gizmo at the current frame's goal and ask the policy with it."""
        if self.app.runner is None:
            self.goal_status.content = (
                f'<div style="font-size:0.85em;color:{style.GPS.hex}">serve with '
                "--checkpoint RUN_DIR to ask the policy</div>"
            )
            return
        self._ensure_goal_nodes()
        g = self._place_gizmo()
        if g is not None:
            self.ask_goal(float(g[0]), float(g[1]))

    def _place_gizmo(self):
        """Put the gizmo on the current frame's default goal (:func:`~mimic_viz.web.whatif.default_goal`: the
        catalog's, else ahead of the robot); returns it (local frame), or None without a gizmo."""
        app = self.app
        if self._gizmo is None or app.scene is None or not 0 <= app.frame < len(app.scene):
            return None
        g = default_goal(app.scene, app.frame)
        self._gizmo.position = np.array([float(g[0]), float(g[1]), WEB.goal_radius_m])
        return g

    def ask_goal(self, x: float, y: float):
        """Ask the policy with the goal at (x, y) (local frame); a problem is said in the goal's status line."""
        self.goal_status.content = '<div style="font-size:0.85em">asking the policy\u2026</div>'
        try:
            return self.app.what_if_goal(x, y)
        except MimicError as e:
            self._hide_goal_modes()
            self.goal_status.content = (
                f'<div style="font-size:0.85em;color:{style.GPS.hex}">{html.escape(str(e))}</div>'
            )
            return None

    def show_goal(self, result) -> None:
        """Draw a :class:`~mimic_viz.web.whatif.GoalWhatIfResult`: its modes from the robot, the gizmo on its goal."""
        if not self.drag_goal.value:  # asked through the API: the checkbox says the gizmo is on
            self._quiet = True
            try:
                self.drag_goal.value = True
            finally:
                self._quiet = False
        self._ensure_goal_nodes()
        self._gizmo.position = np.array([float(result.goal_xy[0]), float(result.goal_xy[1]), WEB.goal_radius_m])
        m = result.modes
        colors = style.mode_colors(m.scores)
        others = [k for k in range(len(m.scores)) if k != m.best]
        segs, cols = many_segments([m.paths[k] for k in others], [colors[k].rgb for k in others], GOAL_WHATIF_Z)
        h = self._goal_nodes["others"]
        if len(segs):
            h.points, h.colors = segs, cols
        h.visible = len(segs) > 0
        best = self._goal_nodes["best"]
        best.points = polyline_segments(m.paths[m.best], GOAL_WHATIF_Z + 0.01)
        best.visible = True
        self.goal_status.content = goal_summary_html(result)

    def goal_shown(self) -> bool:
        """Whether the goal what-if's best mode is drawn now."""
        return bool(self._goal_nodes) and bool(self._goal_nodes["best"].visible)

    def _hide_goal_modes(self) -> None:
        for h in self._goal_nodes.values():
            h.visible = False

    def remove_goal(self) -> None:
        """Take the gizmo and its lines out of the scene."""
        if self._gizmo is not None:
            self._goal_root.remove()
        self._gizmo, self._goal_nodes = None, {}
        self.goal_status.content = ""


__all__ = ["ALPHA_RANGE", "GOAL_ROOT", "WhatIfPanel", "goal_summary_html", "summary_html"]
