"""Publication panels: the camera image with trajectories projected, a bird's-eye inset, a caption.

``frame_figure(log, frames, out)`` makes a grid of panels; ``draw_frame`` draws
one into a matplotlib Axes. Trajectories are ego-frame ground points (x
forward, y left, metres) projected through the log's calibrated camera model;
the ground truth is the recorded future (8 s), predicted modes (when given)
are drawn by score with the best in green, as in the paper.
"""

from __future__ import annotations

import os
import textwrap
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError
from mimic_core.eval.mode_rank import best_mode
from mimic_core.io import open_log
from mimic_viz import style
from mimic_viz.excerpt import FUTURE_MARKS_S, LogExcerpt, project_ego_ground, true_runs, world_to_ego_xy
from mimic_viz.figures import check_figure_path, save_figure
from mimic_viz.style import PANEL

#: Waypoint spacing of the policy's trajectories and labels (5 Hz).
SAMPLE_STEP_S = 0.2


@dataclass(frozen=True)
class Modes:
    """Predicted modes of one frame: ``xy`` (M, T, 2) ego-frame metres, ``scores`` (M,)."""

    xy: np.ndarray
    scores: np.ndarray

    def __post_init__(self) -> None:
        xy = np.asarray(self.xy, float)
        sc = np.asarray(self.scores, float)
        if xy.ndim != 3 or xy.shape[-1] != 2 or sc.shape != (xy.shape[0],):
            raise ConfigError(f"Modes: expected xy (M, T, 2) and scores (M,), got {xy.shape} and {sc.shape}")
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "scores", sc)


def _outline(lw: float):
    from matplotlib import patheffects as pe

    return [pe.Stroke(linewidth=lw + PANEL.outline_extra, foreground=style.BLACK.hex, alpha=0.55), pe.Normal()]


def _ego_future(excerpt: LogExcerpt, i: int) -> np.ndarray:
    block = excerpt.future_of(i)
    j = i - block.lo
    s = excerpt.frame_states
    ego = world_to_ego_xy(block.xy[j : j + 1], s["x"][i : i + 1], s["y"][i : i + 1], s["yaw"][i : i + 1])[0]
    return ego[block.valid[j]]


def _ego_past(excerpt: LogExcerpt, i: int, seconds: float = 4.0) -> np.ndarray:
    tr = excerpt.trajectory
    t = int(excerpt.frame_t_ns[i])
    m = (tr.t_ns >= t - int(seconds * 1e9)) & (tr.t_ns <= t)
    s = excerpt.frame_states
    pts = np.column_stack([tr.x[m], tr.y[m]])[None]
    return world_to_ego_xy(pts, s["x"][i : i + 1], s["y"][i : i + 1], s["yaw"][i : i + 1])[0]


def _draw_projected(
    ax, excerpt: LogExcerpt, ego_xy: np.ndarray, color, lw: float, z: int, alpha: float = 1.0, densify: int = 4
) -> None:
    """Draw an ego-frame ground polyline in the image (densified so it bends with the fisheye)."""
    if len(ego_xy) < 2:
        return
    s = np.linspace(0, len(ego_xy) - 1, (len(ego_xy) - 1) * densify + 1)
    dense = np.column_stack([np.interp(s, np.arange(len(ego_xy)), ego_xy[:, j]) for j in range(2)])
    uv, ok = project_ego_ground(excerpt.camera, excerpt.mount, dense)
    for a, b in true_runs(ok):
        if b - a >= 2:
            ax.plot(
                uv[a:b, 0],
                uv[a:b, 1],
                color=color,
                lw=lw,
                alpha=alpha,
                zorder=z,
                solid_capstyle="round",
                path_effects=_outline(lw),
            )


def caption_text(excerpt: LogExcerpt, i: int) -> str:
    """``log · 12.3 s · frame 247 · straight (truth: turn left) · abnormal: gps jump``."""
    where, what = caption_parts(excerpt, i)
    return "  \u00b7  ".join(where + what)


def caption_parts(excerpt: LogExcerpt, i: int) -> tuple[list[str], list[str]]:
    """(where: log, time, frame; what: behaviour and abnormal kind) of panel i."""
    t = int(excerpt.frame_t_ns[i])
    parts = [
        Path(excerpt.name).stem,
        f"{excerpt.seconds_from_start(t):.1f} s",
        f"frame {int(excerpt.frame_numbers[i])}",
    ]
    lab = excerpt.labels_at(t)
    cur, tru = lab.get("curated", {}), lab.get("truth", {})
    beh = cur.get("behavior") or tru.get("behavior")
    if beh:
        b = str(beh).replace("_", " ")
        if cur.get("behavior") and tru.get("behavior") and cur["behavior"] != tru["behavior"]:
            b += f" (truth: {str(tru['behavior']).replace('_', ' ')})"
        parts.append(b)
    kind = cur.get("abnormal_kind") or tru.get("abnormal_kind")
    if kind:
        parts.append(f"abnormal: {str(kind).replace('_', ' ')}")
    return parts[:3], parts[3:]


def _drawing_order(scores) -> list[int]:
    """A sample's modes in drawing order: the others by ascending score (the higher on top), the best
    (:func:`~mimic_core.eval.mode_rank.best_mode`: ties, the lower index) last."""
    best = best_mode(scores)
    return [int(j) for j in np.argsort(np.asarray(scores, np.float64), kind="stable") if j != best] + [best]


def draw_frame(
    ax,
    excerpt: LogExcerpt,
    i: int,
    *,
    modes: Modes | None = None,
    inset: bool = True,
    caption: bool = True,
    image: np.ndarray | None = None,
    truth_xy: np.ndarray | None = None,
) -> None:
    """Draw panel i (index within the excerpt's range) into ``ax``.

    ``image`` replaces the recorded frame (e.g. a view synthesised from a shifted pose) and ``truth_xy``
    (N, 2) ego-frame metres at 5 Hz from 0.2 s replaces the recorded future, so a corrective sample is
    drawn in its own (shifted) ego frame like its modes."""
    k = int(excerpt.frame_numbers[i])
    img = excerpt.frames.image(k) if image is None else image
    h, w = img.shape[:2]
    ax.imshow(img, interpolation="lanczos")
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_axis_off()
    lw = PANEL.over_image(w)
    if modes is not None:
        *others, best = _drawing_order(modes.scores)
        for j in others:
            a = 0.35 + 0.5 * float(modes.scores[j] / max(modes.scores[best], 1e-9))
            _draw_projected(
                ax, excerpt, modes.xy[j], style.OTHER_MODES.hex, lw * PANEL.other_mode_factor, 3, alpha=min(1.0, a)
            )
        _draw_projected(ax, excerpt, modes.xy[best], style.BEST_MODE.hex, lw * PANEL.best_mode_factor, 5)
    if truth_xy is None:
        fut = _ego_future(excerpt, i)
        ov = excerpt.overlay(i)
        marks_uv, goal_uv = ov.marks_uv, ov.goal_uv
    else:  # the sample's own label: marks at 1, 2, 4, 8 s (steps 5, 10, 20, 40); no recorded goal
        fut = np.vstack([np.zeros((1, 2)), np.asarray(truth_xy, float)[:, :2]])
        steps = [round(s / SAMPLE_STEP_S) for s in FUTURE_MARKS_S]  # 1, 2, 4, 8 s at 5 Hz
        marks = fut[[k for k in steps if k < len(fut)]]
        uv, seen = project_ego_ground(excerpt.camera, excerpt.mount, marks)
        marks_uv, goal_uv = uv[seen], None
    _draw_projected(ax, excerpt, fut, style.TRUTH.hex, lw, 4)
    if len(marks_uv):
        ax.scatter(
            marks_uv[:, 0],
            marks_uv[:, 1],
            s=(lw * 1.9) ** 2,
            c=style.TRUTH.hex,
            edgecolors=style.BLACK.hex,
            linewidths=PANEL.marker_edge,
            zorder=6,
        )
    if goal_uv is not None:
        ax.scatter(
            [goal_uv[0]],
            [goal_uv[1]],
            marker="*",
            s=(lw * 4.2) ** 2,
            c=style.GOAL.hex,
            edgecolors=style.BLACK.hex,
            linewidths=PANEL.marker_edge,
            zorder=7,
        )
    if inset:
        _draw_inset(ax, excerpt, i, fut, modes)
    if caption:
        # Where above the panel; what (behaviour, abnormal kind) as a tag in its top-left corner,
        # so long labels never run into the next panel.
        where, what = caption_parts(excerpt, i)
        ax.set_title("  \u00b7  ".join(where), loc="left", pad=2.5, fontsize=7.5, color=style.TITLE_TEXT.hex)
        if what:
            ax.text(
                0.012,
                0.975,
                "  \u00b7  ".join(what),
                transform=ax.transAxes,
                ha="left",
                va="top",
                fontsize=6.5,
                color=style.WHITE.hex,
                zorder=8,
                bbox=dict(boxstyle="round,pad=0.3", facecolor=style.INSET_BACKGROUND.mpl_rgba(0.72), edgecolor="none"),
            )


def _draw_inset(ax, excerpt: LogExcerpt, i: int, fut: np.ndarray, modes: Modes | None) -> None:
    """Bird's-eye inset (ego frame, forward up) in the top-right corner of the panel."""
    ins = ax.inset_axes([0.765, 0.565, 0.225, 0.42])
    ins.set_facecolor(style.INSET_BACKGROUND.mpl_rgba(0.82))
    for sp in ins.spines.values():
        sp.set_color(style.WHITE.hex)
        sp.set_linewidth(PANEL.frame)
    ins.set_xticks([])
    ins.set_yticks([])
    past = _ego_past(excerpt, i)
    pts = [fut, past] + ([m for m in modes.xy] if modes is not None else [])
    allp = np.concatenate([p for p in pts if len(p)] or [np.zeros((1, 2))])
    fwd = max(6.0, float(np.max(allp[:, 0])) + 1.0)
    back = min(-2.0, float(np.min(allp[:, 0])) - 0.5)
    lat = max(3.0, float(np.max(np.abs(allp[:, 1]))) + 1.0, (fwd - back) * 0.5)
    # forward is up: plot (-y, x)
    for r in range(5, int(fwd) + 5, 5):
        ins.plot(
            np.cos(np.linspace(0, np.pi, 60)) * r,
            np.sin(np.linspace(0, np.pi, 60)) * r,
            color=style.WHITE.hex,
            lw=PANEL.inset_ring,
            alpha=0.18,
        )
    if len(past) >= 2:
        ins.plot(-past[:, 1], past[:, 0], color=style.PAST.hex, lw=PANEL.inset_past)
    if modes is not None:
        order = _drawing_order(modes.scores)
        for j in order[:-1]:
            ins.plot(
                -modes.xy[j, :, 1], modes.xy[j, :, 0], color=style.OTHER_MODES.hex, lw=PANEL.inset_other_mode, alpha=0.7
            )
        ins.plot(
            -modes.xy[order[-1], :, 1], modes.xy[order[-1], :, 0], color=style.BEST_MODE.hex, lw=PANEL.inset_best_mode
        )
    if len(fut) >= 2:
        ins.plot(-fut[:, 1], fut[:, 0], color=style.TRUTH.hex, lw=PANEL.inset_truth)
    lab = excerpt.labels_at(int(excerpt.frame_t_ns[i])).get("curated", {})
    gx, gy = lab.get("goal_x"), lab.get("goal_y")
    if gx is not None and gy is not None and np.isfinite(gx) and np.isfinite(gy):
        s = excerpt.frame_states
        g = world_to_ego_xy(np.array([[[gx, gy]]]), s["x"][i : i + 1], s["y"][i : i + 1], s["yaw"][i : i + 1])[0, 0]
        ins.scatter(
            [-g[1]],
            [g[0]],
            marker="*",
            s=60,
            c=style.GOAL.hex,
            edgecolors=style.BLACK.hex,
            linewidths=PANEL.inset_goal_edge,
            zorder=5,
        )
    ins.fill([-0.28, 0.28, 0.0], [-0.35, -0.35, 0.45], color=style.WHITE.hex, zorder=6)
    ins.set_xlim(-lat, lat)
    ins.set_ylim(back, fwd)
    ins.set_aspect("equal", adjustable="box")
    ins.text(
        0.04, 0.03, f"{int(round(fwd - back))} m", transform=ins.transAxes, color=style.WHITE.hex, fontsize=6, alpha=0.8
    )


def frame_figure(
    log_path: str | os.PathLike,
    frames,
    out: str | os.PathLike,
    *,
    catalog=None,
    cols: int | None = None,
    modes: dict[int, Modes] | None = None,
    inset: bool = True,
    panel_width_in: float = 3.4,
    title: str | None = None,
    images: dict[int, np.ndarray] | None = None,
    truths: dict[int, np.ndarray] | None = None,
    camera: str | None = None,
) -> Path:
    """A grid of panels for camera frames ``frames`` of a log, saved to ``out`` (.png, .pdf or .svg).

    ``camera``: the log's camera whose frames these are (see ``Log.cameras``; None: the front one).
    ``modes``: predicted modes per frame number (drawn by score, the best green); ``title``: a line
    above the panels; ``images`` / ``truths``: per frame number, an image and an ego-frame label that
    replace the recorded ones (see :func:`draw_frame`).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out = check_figure_path(out)
    frames = [int(f) for f in frames]
    if not frames:
        raise ConfigError("give at least one frame (--frames F1,F2,...)")
    with open_log(log_path, camera=camera) as log, plt.rc_context(style.MATPLOTLIB_RC):
        excerpt = LogExcerpt(log, catalog=catalog)
        n = len(frames)
        cols = cols or (n if n <= 3 else (2 if n == 4 else 3))
        rows = int(np.ceil(n / cols))
        cam = excerpt.camera
        aspect = cam.height / cam.width
        fig, axes = plt.subplots(
            rows, cols, figsize=(panel_width_in * cols, (panel_width_in * aspect + 0.22) * rows + 0.25), squeeze=False
        )
        for ax, f in zip(axes.ravel(), frames):
            i = excerpt.index_of_frame(f)
            draw_frame(
                ax,
                excerpt,
                i,
                modes=(modes or {}).get(f),
                inset=inset,
                image=(images or {}).get(f),
                truth_xy=(truths or {}).get(f),
            )
        for ax in axes.ravel()[n:]:
            ax.set_axis_off()
        _legend(fig, has_modes=bool(modes), has_goal=excerpt.catalog is not None)
        top_in = 0.2
        if title:
            # wrapped to the figure's width: a bbox_inches="tight" save would otherwise widen the canvas
            chars = max(20, int(fig.get_figwidth() * 72 / (8 * 0.6)))  # 8 pt text, ~0.6 em per character
            lines = textwrap.wrap(title, chars, break_on_hyphens=False)
            fig.set_figheight(fig.get_figheight() + 0.16 * len(lines) + 0.06)
            fig.suptitle(
                "\n".join(lines),
                x=0.005,
                y=1 - 0.04 / fig.get_figheight(),
                ha="left",
                va="top",
                fontsize=8,
                color=style.TITLE_TEXT.hex,
            )
            top_in += 0.16 * len(lines) + 0.06
        fig.subplots_adjust(
            left=0.005,
            right=0.995,
            top=1 - top_in / fig.get_figheight(),
            bottom=0.3 / fig.get_figheight(),
            wspace=0.025,
            hspace=0.2,
        )
        save_figure(fig, out)
    return out


def _legend(fig, has_modes: bool, has_goal: bool) -> None:
    from matplotlib.lines import Line2D

    lw = PANEL.legend_line
    items = [Line2D([], [], color=style.TRUTH.hex, lw=lw, label="ground truth (8 s; dots at 1, 2, 4, 8 s)")]
    if has_modes:
        items += [
            Line2D([], [], color=style.BEST_MODE.hex, lw=lw, label="best mode"),
            Line2D([], [], color=style.OTHER_MODES.hex, lw=lw, label="other modes"),
        ]
    if has_goal:
        items.append(
            Line2D(
                [],
                [],
                color=style.GOAL.hex,
                marker="*",
                lw=0,
                markersize=9,
                markeredgecolor=style.BLACK.hex,
                label="goal",
            )
        )
    fig.legend(
        handles=items,
        loc="lower center",
        ncol=len(items),
        frameon=False,
        fontsize=7.5,
        bbox_to_anchor=(0.5, 0.0),
        handlelength=1.6,
        columnspacing=1.4,
    )
