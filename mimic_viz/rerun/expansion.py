"""The expansion's layers in Rerun: perturbed windows beside the recorded ones.

``log_expansion(rec, excerpt, opts)``: every :data:`EVERY_S` seconds of the
excerpt's range, one perturbed window (alpha :data:`ALPHA` m, sin profile) is
synthesised and logged at its current frame:

- the window's recorded and shifted paths and its recovery label (the
  shifted future) in 3-D, beside the odometry;
- the current history frame at the output size: as recorded, as synthesised
  from the shifted pose (with its holes: filled, still empty) and relit
  (style :data:`STYLE`).

Entity paths: ``EXPANSION_*`` in :mod:`.entities`.

Heavy (it re-renders views), so not a default layer: ask for ``expansion``.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from mimic_viz import style
from mimic_viz.rerun import entities
from mimic_viz.rerun.timeline import set_time
from mimic_viz.style import RERUN

EVERY_S = 2.0
ALPHA = 0.5
STYLE = "dusk"
MAX_WINDOWS = 40


def log_expansion(rec, excerpt, opts) -> int:
    """Perturbed windows, synthesised views with hole masks, relit variants, recovery labels."""
    if not excerpt.has_camera or not len(excerpt.frame_numbers):
        return 0
    from mimic_core.expansion.errors import DepthError, WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig
    from mimic_core.expansion.relight import Relighting
    from mimic_core.expansion.synth import WindowSynth, resize_image

    synth = WindowSynth(excerpt.log)
    relighting = Relighting()
    pcfg = PerturbConfig(alpha=ALPHA)
    rec.log(
        entities.EXPANSION_HOLES,
        rr.AnnotationContext([(1, "filled", style.HOLE_FILLED.rgb), (2, "empty", style.HOLE_UNFILLED.rgb)]),
        static=True,
    )
    t_all = excerpt.frame_t_ns
    n, next_t = 0, int(t_all[0])
    for i, t in enumerate(t_all):
        if t < next_t or n >= MAX_WINDOWS:
            continue
        try:
            p = synth.perturb(int(t), pcfg)
            c = p.current
            k = int(synth.history_frames(p.t_ns[c : c + 1])[0])
            view = synth.render_frame(k, float(p.lateral[c]), float(p.longitudinal[c]), float(p.yaw_offset[c]))
        except (WindowSkipped, DepthError):
            continue
        next_t = int(t) + int(EVERY_S * 1e9)
        set_time(rec, excerpt, int(t), int(excerpt.frame_numbers[i]))
        z = np.zeros((len(p.poses), 1))
        recorded = np.hstack([p.recorded[:, :2], z])
        history = np.hstack([p.poses[: c + 1, :2], z[: c + 1]])
        label = np.hstack([p.poses[c:, :2], z[c:]])
        rec.log(
            entities.EXPANSION_RECORDED_PATH,
            rr.LineStrips3D([recorded], colors=[style.TRUTH.rgb], radii=[RERUN.expansion_recorded_m]),
        )
        rec.log(
            entities.EXPANSION_PERTURBED_PATH,
            rr.LineStrips3D(
                [history],
                colors=[style.PERTURBED_HISTORY.rgb],
                radii=[RERUN.expansion_path_m],
                labels=[f"history {ALPHA:+.2f} m"],
            ),
        )
        rec.log(
            entities.EXPANSION_LABEL_PATH,
            rr.LineStrips3D(
                [label], colors=[style.RECOVERY.rgb], radii=[RERUN.expansion_path_m], labels=["recovery label"]
            ),
        )
        rec.log(entities.EXPANSION_ORIGINAL, rr.Image(resize_image(excerpt.frames.image(k), synth.cfg.size)))
        rec.log(entities.EXPANSION_PERTURBED, rr.Image(view.image))
        seg = np.zeros(view.hole.shape, np.uint8)
        seg[view.hole] = 1
        seg[view.unfilled] = 2
        rec.log(entities.EXPANSION_HOLES, rr.SegmentationImage(seg, opacity=0.4))
        rec.log(
            entities.EXPANSION_RELIT, rr.Image(relighting(view.image, STYLE, semantic=view.semantic, depth=view.depth))
        )
        n += 1
    return n
