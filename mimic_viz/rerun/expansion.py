"""The expansion's layers in Rerun: perturbed windows beside the recorded ones.

``log_expansion(rec, scene, opts)``: every :data:`EVERY_S` seconds of the
scene's range, one perturbed window (alpha :data:`ALPHA` m, sin profile) is
synthesised and logged at its current frame:

- ``world/expansion/recorded`` and ``world/expansion/perturbed``: the window's
  recorded and shifted paths (3-D, beside the odometry);
  ``world/expansion/label``: the recovery label (the shifted future);
- ``expansion/original``, ``expansion/perturbed`` (with ``.../holes``: 1 =
  filled, 2 = still empty), ``expansion/relit`` (style :data:`STYLE`):
  the current history frame at the output size.

Heavy (it re-renders views), so not a default layer: ask for ``expansion``.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

EXPANSION = "expansion"
ORIGINAL = "expansion/original"
PERTURBED = "expansion/perturbed"
HOLES = "expansion/perturbed/holes"
RELIT = "expansion/relit"
W_RECORDED = "world/expansion/recorded"
W_PERTURBED = "world/expansion/perturbed"
W_LABEL = "world/expansion/label"

EVERY_S = 2.0
ALPHA = 0.5
STYLE = "dusk"
MAX_WINDOWS = 40


def log_expansion(rec, scene, opts) -> int:
    """Perturbed windows, synthesised views with hole masks, relit variants, recovery labels."""
    if not scene.has_camera or not len(scene.k):
        return 0
    from mimic_core.expansion.errors import DepthError, WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_core.expansion.relight import RelightConfig, foreground_mask, make_relighter
    from mimic_core.expansion.synth import WindowSynth, resize_image
    from mimic_viz.rerun.layers import set_time

    synth = WindowSynth(scene.log)
    rcfg = RelightConfig()
    relighter = make_relighter(rcfg.relighter)
    pcfg = PerturbConfig(alpha=ALPHA)
    rec.log(HOLES, rr.AnnotationContext([(1, "filled", (255, 160, 0)), (2, "empty", (255, 0, 0))]), static=True)
    t_all = scene.frame_t
    n, next_t = 0, int(t_all[0])
    for i, t in enumerate(t_all):
        if t < next_t or n >= MAX_WINDOWS:
            continue
        try:
            p = synth.perturb(int(t), pcfg)
            c = p.current
            k = int(synth.history_frames(p.t_ns[c:c + 1])[0])
            view = synth.render_frame(k, float(p.lateral[c]), float(p.longitudinal[c]), float(p.yaw_offset[c]))
        except (WindowSkipped, DepthError):
            continue
        next_t = int(t) + int(EVERY_S * 1e9)
        set_time(rec, scene, int(t), int(scene.k[i]))
        z = np.zeros((len(p.poses), 1))
        rec.log(W_RECORDED, rr.LineStrips3D([np.hstack([p.recorded[:, :2], z])], colors=[(255, 196, 0)], radii=[0.03]))
        rec.log(W_PERTURBED, rr.LineStrips3D([np.hstack([p.poses[: c + 1, :2], z[: c + 1]])],
                                             colors=[(160, 160, 160)], radii=[0.05], labels=[f"history {ALPHA:+.2f} m"]))
        rec.log(W_LABEL, rr.LineStrips3D([np.hstack([p.poses[c:, :2], z[c:]])], colors=[(0, 230, 118)], radii=[0.05],
                                         labels=["recovery label"]))
        rec.log(ORIGINAL, rr.Image(resize_image(scene.frames.image(k), synth.cfg.size)))
        rec.log(PERTURBED, rr.Image(view.image))
        seg = np.zeros(view.hole.shape, np.uint8)
        seg[view.hole] = 1
        seg[view.unfilled] = 2
        rec.log(HOLES, rr.SegmentationImage(seg, opacity=0.4))
        fg = foreground_mask(view.image.shape[:2], view.semantic, view.depth, rcfg.near_m)
        rec.log(RELIT, rr.Image(relighter(view.image, fg, STYLE, rcfg.alpha_f, rcfg.alpha_b)))
        n += 1
    return n
