"""The control panel: the log picker, the camera image, what the frame is, playback, the layers.

:class:`ControlPanel` builds the GUI once per session (one browser's, in
its client scope) and calls the :class:`~mimic_viz.web.session.ClientSession`'s
methods from its callbacks; the session calls back :meth:`log_opened`, :meth:`show_frame`, :meth:`show_playing` and
:meth:`show_layer` so the controls always say what is shown (whoever changed
it: a click, playback, a test, the failure browser). :func:`frame_info_html`
is the frame's summary (time, behaviour, abnormal flags, the sample's
errors), plain HTML coloured from :mod:`mimic_viz.style`.
"""

from __future__ import annotations

import html

import numpy as np

from mimic_core.errors import MimicError
from mimic_viz import style
from mimic_viz.web.callbacks import SessionClosed, when_open
from mimic_viz.web.layers import LAYERS

#: playback speeds offered (times the log's own rate)
SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0)
#: a box around the summary, in the panel's dark theme
_BOX = "font-size:0.85em;line-height:1.5;padding:0.4em 0.6em;border-radius:6px;background:{bg}"


def _chip(text: str, color) -> str:
    """A small label with a coloured dot (``color`` a :class:`~mimic_viz.style.Color`)."""
    return f'<span style="white-space:nowrap"><span style="color:{color.hex}">&#9679;</span> {html.escape(text)}</span>'


def _abnormal(lab: dict) -> tuple[str, object]:
    kind = lab.get("abnormal_kind")
    if kind:
        return str(kind), style.label_color(style.ABNORMAL_COLORS, str(kind))
    if lab.get("abnormal"):
        return "abnormal", style.UNKNOWN_LABEL
    return "normal", style.ABNORMAL_COLORS["normal"]


def frame_info_html(scene, i: int) -> str:
    """The summary of frame ``i`` of a :class:`~mimic_viz.web.logscene.LogScene` as HTML.

    Always the time and frame; the behaviour and abnormal flags where the
    catalog or the simulator's truth has them; the kept flag of the
    catalog; the current sample's errors where the policy's are given.
    """
    t = scene.seconds(i)
    n = len(scene)
    v = scene.speed(i)
    head = f"<b>{t:7.2f} s</b> &nbsp;·&nbsp; frame {i + 1} / {n}"
    if scene.has_camera:
        head += f" (camera frame {scene.frame_number(i)})"
    if v == v:  # not NaN
        head += f" &nbsp;·&nbsp; {v:.2f} m/s"
    rows = [head]
    labels = scene.labels(i)
    for src, title in (("curated", "catalog"), ("truth", "truth")):
        lab = labels.get(src)
        if not lab:
            continue
        beh = lab.get("behavior") or "unknown"
        kind, kcolor = _abnormal(lab)
        parts = [_chip(beh, style.label_color(style.BEHAVIOR_COLORS, beh)), _chip(kind, kcolor)]
        if src == "curated" and lab.get("keep") is not None:
            keep = "kept" if lab["keep"] else "dropped"
            parts.append(_chip(keep, style.KEEP_COLORS[keep]))
        rows.append(f"{title}: " + " &nbsp; ".join(parts))
    missing = [
        what for what, has in (("camera", scene.has_camera), ("pose", len(scene.excerpt.trajectory) > 0)) if not has
    ]
    if missing:
        rows.append(f'<span style="opacity:0.7">this log has no {" and no ".join(missing)} topic</span>')
    if not labels and scene.closed_loop is None:
        rows.append('<span style="opacity:0.7">no labels: serve with --catalog for the curation\'s</span>')
    rows += closed_loop_rows(scene, i)
    err = scene.errors(i)
    if err is not None:
        bits = [f"{m} {err[m]:.2f} m" for m in ("minADE_1s", "minFDE_1s") if err.get(m) is not None]
        if err.get("tp_1s") is not None:
            bits.append("TP at 1 s" if err["tp_1s"] else "no TP at 1 s")
        rows.append(f"sample {html.escape(str(err['sample_id']))}: " + " · ".join(bits))
    elif scene.modes(i) is not None and scene.closed_loop is None:
        rows.append(f"sample {html.escape(scene.modes(i).sample_id)}")
    return f'<div style="{_BOX.format(bg=style.INSET_BACKGROUND.hex)}">' + "<br>".join(rows) + "</div>"


def closed_loop_rows(scene, i: int) -> list[str]:
    """The summary rows of a closed-loop drive at frame ``i``: the route and its outcome, the policy step
    (the mode followed and its score, the goal's distance); none for other logs."""
    drive = scene.closed_loop
    if drive is None:
        return []
    color = style.OUTCOME_FAILED if drive.failed else style.OUTCOME_REACHED
    rows = [
        f"closed loop: route {drive.index:03d} ({html.escape(drive.kind)}, "
        f"{float(drive.route.get('length_m', 0)):.1f} m) &nbsp; " + _chip(drive.outcome_text(), color)
    ]
    k = scene.closed_loop_step(i)
    if k is not None:
        chosen, scores = int(drive.chosen[k]), drive.scores[k]
        score = f" (score {float(scores[chosen]):.3g})" if chosen < len(scores) else ""
        goal = drive.goal_xy[k] - drive.pose[k, :2]
        rows.append(
            f"step {k + 1} / {len(drive)}: mode {chosen} of {len(scores)} followed{score}"
            f" &nbsp;·&nbsp; goal {float(np.hypot(*goal)):.1f} m"
        )
    if int(scene.t_ns[i]) >= drive.end_ns - 200_000_000 and drive.outcome is not None:
        rows.append(f'<b style="color:{color.hex}">ended here: {html.escape(drive.outcome_text())}</b>')
    return rows


def legend_html(scene) -> str:
    """What the colours in the scene mean (only the layers this log can show)."""
    items = [("driven path", style.ODOMETRY), ("ground truth (8 s)", style.TRUTH), ("robot", style.EGO)]
    if scene.excerpt.has_catalog or scene.closed_loop is not None:
        items.append(("goal", style.GOAL))
    if scene.policy is not None and scene.policy.final is not None:
        items += [("best mode", style.BEST_MODE), ("other modes", style.MODE_RAMP_LOW)]
    elif scene.closed_loop is not None:
        items += [
            ("mode followed", style.BEST_MODE),
            ("other modes", style.MODE_RAMP_LOW),
            ("route", style.ROUTE_ON_DARK),
            ("end", style.OUTCOME_FAILED if scene.closed_loop.failed else style.OUTCOME_REACHED),
        ]
    items += [("what-if history", style.PERTURBED_HISTORY), ("recovery label", style.RECOVERY)]
    return '<div style="font-size:0.8em;line-height:1.6">' + " &nbsp; ".join(_chip(t, c) for t, c in items) + "</div>"


class ControlPanel:
    """The GUI of one :class:`~mimic_viz.web.session.ClientSession` (see the module docstring)."""

    def __init__(self, app):
        self.app = app
        gui = app.server.gui
        self._muted = False
        with gui.add_folder("Log", order=0):
            self.log_picker = gui.add_dropdown(
                "Log", app.root.logs, initial_value=app.root.initial, hint="the .mcap files under the served folder"
            )
            self.image = gui.add_image(blank_image(), label="camera", format="jpeg", jpeg_quality=85)
            self.info = gui.add_html("")
            self.slider = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
            buttons = gui.add_button_group("Playback", ("\u25c0 back", "play", "pause", "fwd \u25b6"))
            self.playback = buttons
            self.speed = gui.add_dropdown("Speed", [f"{s:g}x" for s in SPEEDS], initial_value="1x")
            self.follow = gui.add_checkbox(
                "Follow the robot", True, hint="the world moves under the robot (off: the world stays)"
            )
            self.legend = gui.add_html("")
        #: the open log's other cameras: a folder of their images (made per log, none for a log of one camera)
        self.cameras_folder = None
        self.camera_images: dict[str, object] = {}
        with gui.add_folder("Layers", order=1, expand_by_default=False):
            self.layer_boxes = {
                spec.key: gui.add_checkbox(spec.label, app.visible[spec.key], hint=spec.hint) for spec in LAYERS
            }

        @self.log_picker.on_update
        @when_open
        def _(_event) -> None:
            if not self._muted and self.log_picker.value != app.log_name:
                try:
                    app.open_log(self.log_picker.value)
                except SessionClosed:
                    raise  # the browser left: nothing to say in it
                except (MimicError, OSError) as e:  # a damaged log: say so, keep the one that was open
                    self._quiet(self.log_picker, "value", app.log_name)
                    self.info.content = (
                        f'<div style="font-size:0.85em;color:{style.GPS.hex}">'
                        f"cannot open it: {html.escape(str(e))}</div>"
                    )

        @self.slider.on_update
        @when_open
        def _(_event) -> None:
            if not self._muted:
                app.pause()
                app.set_frame(int(self.slider.value))

        @buttons.on_click
        @when_open
        def _(_event) -> None:
            which = buttons.value
            if which.startswith("\u25c0"):
                app.step(-1)
            elif which.startswith("fwd"):
                app.step(+1)
            elif which == "play":
                app.play()
            else:
                app.pause()

        @self.speed.on_update
        @when_open
        def _(_event) -> None:
            app.set_speed(float(self.speed.value.rstrip("x")))

        @self.follow.on_update
        @when_open
        def _(_event) -> None:
            app.set_follow(bool(self.follow.value))

        for key, box in self.layer_boxes.items():
            box.on_update(when_open(self._toggle(key, box)))

    def _toggle(self, key: str, box):
        def cb(_event) -> None:
            if not self._muted:
                self.app.set_layer(key, bool(box.value))

        return cb

    # -- the app tells the panel what is shown -------------------------------------------------------
    def _quiet(self, handle, attr: str, value) -> None:
        """Set a control's value without its callback acting on it (the app already did)."""
        self._muted = True
        try:
            setattr(handle, attr, value)
        finally:
            self._muted = False

    def log_opened(self, scene, name: str) -> None:
        self._quiet(self.log_picker, "value", name)
        self.slider.max = max(1, len(scene) - 1)
        self.slider.disabled = len(scene) < 2
        self.legend.content = legend_html(scene)
        self.image.visible = scene.has_camera
        if self.cameras_folder is not None:
            self.cameras_folder.remove()
            self.cameras_folder, self.camera_images = None, {}
        if scene.other_cameras:
            gui = self.app.server.gui
            with gui.add_folder("Other cameras", order=0.5) as folder:
                self.camera_images = {
                    name: gui.add_image(blank_image(), label=f"camera {name}", format="jpeg", jpeg_quality=85)
                    for name in scene.other_cameras
                }
            self.cameras_folder = folder

    def show_frame(self, i: int) -> None:
        scene = self.app.scene
        self._quiet(self.slider, "value", i)
        img = scene.panel_image(i)
        if img is not None:
            self.image.image = img
        for name, handle in self.camera_images.items():
            other = scene.other_image(name, i)
            if other is not None:
                handle.image = other
        self.info.content = frame_info_html(scene, i)

    def show_note(self, text: str) -> None:
        """A line in place of the frame's summary (a problem with the log)."""
        self.info.content = f'<div style="font-size:0.85em;color:{style.GPS.hex}">{html.escape(text)}</div>'

    def show_playing(self, playing: bool) -> None:
        self.slider.label = "Frame (playing)" if playing else "Frame"

    def show_layer(self, key: str, on: bool) -> None:
        self._quiet(self.layer_boxes[key], "value", on)


def blank_image():
    """A small black image: what an image control shows before its first frame."""
    height, width = 9, 16
    return np.zeros((height, width, 3), np.uint8)


__all__ = ["SPEEDS", "ControlPanel", "closed_loop_rows", "frame_info_html", "legend_html"]
