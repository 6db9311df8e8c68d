"""The paper-style augmentation figure: original, perturbed view, relit view, with trajectories drawn in.

One row per chosen window (by camera frame): the original frame with the
recorded future, the synthesised view from the shifted pose with the
recovery label (which returns to the recorded path; the recorded path seen
from the shifted pose is drawn thin), the same view relit, and a bird's-eye
panel of both paths. Trajectories are ego-frame ground points projected
through the output-size camera on the log's mount.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError, LogWarning
from mimic_core.io import open_log
from mimic_core.io.futures import project_ego_ground
from mimic_viz.figures import check_figure_path, save_figure
from mimic_viz.style import BLACK, HOLE_UNFILLED, PANEL, PERTURBED_HISTORY, RECOVERY, TRUTH


def _project(camera, mount, ego_xy: np.ndarray) -> np.ndarray:
    """Ego ground points (K, 2) -> pixels (K', 2) of the points in front of the camera and in the image."""
    uv, ok = project_ego_ground(camera, mount, np.asarray(ego_xy, np.float64))
    return uv[ok]


def _usable_window(log, synth, k: int, pcfg, WindowSkipped, ConfigError, search_s: float = 3.0):
    """(frame, perturbed window) for frame ``k``, or for the nearest frame within ``search_s`` whose window
    is not skipped (parked, corrupt heading, ...), with a warning saying which frame is shown instead."""
    n = len(log.frames)
    if not 0 <= k < n:
        raise ConfigError(f"{log.path}: frame {k} out of range (the log has {n} frames)")
    first_reason = None
    step = max(1, int(round(len(log.frames) / max(log.duration_s, 1e-3) / 5)))  # 5 Hz
    for off in [0] + [s * j for j in range(1, int(search_s * 5) + 1) for s in (1, -1)]:
        kk = k + off * step
        if not 0 <= kk < n:
            continue
        try:
            p = synth.perturb(int(log.frames.t_ns[kk]), pcfg)
        except WindowSkipped as e:
            first_reason = first_reason or str(e)
            continue
        if kk != k:
            warnings.warn(
                LogWarning(f"{log.path}: frame {k}: {first_reason}; showing frame {kk} instead"), stacklevel=2
            )
        return kk, p
    raise ConfigError(f"{log.path}: frame {k}: {first_reason}, and so are all windows within {search_s:g} s of it")


def augmentation_figure(
    log_path: str | os.PathLike,
    frames,
    out: str | os.PathLike,
    *,
    alpha: float = 0.5,
    style: str = "dusk",
    profile: str = "sin",
    depth: str = "auto",
    show_holes: bool = True,
    camera: str | None = None,
) -> Path:
    """Write the figure for windows ending at camera ``frames`` of a log; returns ``out``. ``camera``: the log's
    camera whose frames these are (None: the front one)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mimic_core.expansion.errors import WindowSkipped
    from mimic_core.expansion.perturb import PerturbConfig, in_frame
    from mimic_core.expansion.relight import Relighting
    from mimic_core.expansion.synth import SynthConfig, WindowSynth, resize_image

    out = check_figure_path(out)
    frames = list(frames)
    if not frames:
        raise ConfigError("augmentation figure: give at least one frame")
    relighting = Relighting()
    with open_log(log_path, camera=camera) as log:
        synth = WindowSynth(log, SynthConfig(depth=depth))
        cam, mount = synth.target_camera, synth.mount
        fig, axes = plt.subplots(
            len(frames), 4, figsize=(12, 3.1 * len(frames)), squeeze=False, gridspec_kw={"width_ratios": [1, 1, 1, 0.8]}
        )
        pcfg = PerturbConfig(alpha=alpha, profile=profile)
        for row, k in zip(axes, frames):
            k, p = _usable_window(log, synth, int(k), pcfg, WindowSkipped, ConfigError)
            i = p.current
            view = synth.render_frame(
                int(synth.history_frames(p.t_ns[i : i + 1])[0]),
                float(p.lateral[i]),
                float(p.longitudinal[i]),
                float(p.yaw_offset[i]),
            )
            orig = resize_image(log.frames.image(int(k)), synth.cfg.size)
            lit = relighting(view.image, style, semantic=view.semantic, depth=view.depth)
            rec_ego = in_frame(p.recorded[i + 1 :], p.recorded[i])[:, :2]
            label = p.label()[:, :2]
            rec_from_shift = in_frame(p.recorded[i + 1 :], p.poses[i])[:, :2]
            shown = view.image.copy()
            if show_holes:
                shown[view.unfilled] = HOLE_UNFILLED.rgb
            for ax, img, title in (
                (row[0], orig, "original"),
                (row[1], shown, f"perturbed ({alpha:+.2f} m, {profile})"),
                (row[2], lit, f"perturbed + relit ({style})"),
            ):
                ax.imshow(img)
                ax.set_title(title, fontsize=9)
                ax.set_axis_off()
            uv = _project(cam, mount, rec_ego)
            row[0].plot(uv[:, 0], uv[:, 1], "-", color=TRUTH.hex, lw=PANEL.augmentation_path)
            for ax in (row[1], row[2]):
                uv = _project(cam, mount, rec_from_shift)
                ax.plot(uv[:, 0], uv[:, 1], "--", color=TRUTH.hex, lw=PANEL.augmentation_seen_from_shift)
                uv = _project(cam, mount, label)
                ax.plot(uv[:, 0], uv[:, 1], "-", color=RECOVERY.hex, lw=PANEL.augmentation_path)
            bev = row[3]
            rec_all = in_frame(p.recorded, p.recorded[i])
            pert_all = in_frame(p.poses, p.recorded[i])
            bev.plot(-rec_all[:, 1], rec_all[:, 0], "-", color=TRUTH.hex, lw=PANEL.augmentation_path, label="recorded")
            bev.plot(
                -pert_all[:, 1], pert_all[:, 0], "-", color=RECOVERY.hex, lw=PANEL.augmentation_path, label="perturbed"
            )
            bev.plot(
                -pert_all[: i + 1, 1],
                pert_all[: i + 1, 0],
                "-",
                color=PERTURBED_HISTORY.hex,
                lw=PANEL.augmentation_history,
                label="history",
            )
            bev.plot([0, -pert_all[i, 1]], [0, pert_all[i, 0]], "o", color=BLACK.hex, ms=3)
            bev.set_aspect("equal", adjustable="datalim")
            bev.set_title(f"frame {k}: bird's-eye (m)", fontsize=9)
            bev.tick_params(labelsize=7)
            bev.legend(fontsize=7, loc="lower right")
        fig.tight_layout()
        save_figure(fig, out)
    return out
