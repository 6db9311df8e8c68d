"""The "What if" folder: shift the current window sideways, see the re-synthesised view and the policy's answer.

An alpha slider (lateral shift, metres, + = left) and a profile choice;
"Re-synthesise" (and every later change of either, until the frame changes)
calls :meth:`~mimic_viz.web.app.WebApp.what_if`. The original and the
perturbed current view are shown one above the other (the recorded future in
amber over the first, the recovery label in green over the second, and with
``--checkpoint`` the policy's modes), with a line that says how the policy's
best mode compares with the recovery label.
"""

from __future__ import annotations

import html

import numpy as np

from mimic_viz import style
from mimic_viz.web.panels import blank_image

#: the slider's range, metres (the expansion's PerturbConfig allows up to 5)
ALPHA_RANGE = (-1.5, 1.5)


def summary_html(result) -> str:
    """What one :class:`~mimic_viz.web.whatif.WhatIfResult` says, as HTML."""
    parts = [f"shift {result.alpha:+.2f} m ({html.escape(result.profile)}), frame {result.frame}",
             f"{100 * result.hole_fraction:.1f}% of the view filled in where the warp left holes, "
             f"{100 * result.unfilled_fraction:.1f}% still empty",
             f"{result.views_rendered} view(s) re-rendered in {result.synth_s:.2f} s"]
    if result.modes is not None:
        best = result.modes.paths[result.modes.best]
        label = result.label_xy
        n = min(len(best), len(label))
        d1 = float(np.hypot(*(best[min(5, n - 1)] - label[min(5, n - 1)])))
        d8 = float(np.hypot(*(best[n - 1] - label[n - 1])))
        verdict = "recovers" if d1 < 1.0 else "does not recover"
        parts.append(f"policy ({result.policy_s:.2f} s): best mode {d1:.2f} m from the recovery label at 1 s, "
                     f"{d8:.2f} m at {0.2 * (n - 1):.0f} s: it <b>{verdict}</b> (within 1 m at 1 s)")
    else:
        parts.append("serve with --checkpoint RUN_DIR to see what the policy does from here")
    return (f'<div style="font-size:0.85em;line-height:1.5;color:{style.INSET_TEXT.hex}">'
            + "<br>".join(parts) + "</div>")


class WhatIfPanel:
    """The "What if" folder of one :class:`~mimic_viz.web.app.WebApp`."""

    def __init__(self, app):
        self.app = app
        gui = app.server.gui
        self.live = False
        with gui.add_folder("What if", order=3, expand_by_default=False):
            self.alpha = gui.add_slider("Shift (m)", min=ALPHA_RANGE[0], max=ALPHA_RANGE[1], step=0.05,
                                        initial_value=0.5, hint="lateral shift of the window, + = left")
            self.profile = gui.add_dropdown("Profile", ("sin", "raised_cosine"))
            self.run = gui.add_button("Re-synthesise this window")
            self.status = gui.add_html("")
            blank = blank_image()
            self.original = gui.add_image(blank, label="recorded view", format="jpeg", visible=False)
            self.perturbed = gui.add_image(blank, label="shifted view", format="jpeg", visible=False)

        @self.run.on_click
        def _(_event) -> None:
            self.live = True
            self.refresh()

        for handle in (self.alpha, self.profile):
            handle.on_update(lambda _e: self.refresh() if self.live else None)

    def refresh(self):
        """Run the what-if for the controls' values; a skipped window is said in the status line."""
        from mimic_core.errors import MimicError

        self.status.content = '<div style="font-size:0.85em">re-synthesising\u2026</div>'
        try:
            return self.app.what_if(float(self.alpha.value), str(self.profile.value))
        except MimicError as e:
            self.original.visible = self.perturbed.visible = False
            self.status.content = (f'<div style="font-size:0.85em;color:{style.GPS.hex}">'
                                   f"{html.escape(str(e))}</div>")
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
        """A new frame: the shown window is stale (its images hidden) until re-synthesised."""
        if self.original.visible:
            self.original.visible = self.perturbed.visible = False
            self.status.content = ""
        self.live = False

    def clear(self) -> None:
        self.frame_changed()


__all__ = ["ALPHA_RANGE", "WhatIfPanel", "summary_html"]
