"""The goal-sweep figure (``mimic probe --goal-sweep``): does the policy turn where its goal is?

``goal_sweep_figure(result, out)`` draws a :func:`mimic_core.eval.probe.goal_sweep` result. Top row,
one panel per goal distance: x the goal's bearing, y a final mode's endpoint bearing (deg, 0 ahead,
+ left); every final mode a dot (opacity by score), the best mode (highest score, what the controller
follows) a green line with markers, the diagonal (a policy that goes where its goal is) dashed, the
best mode with the goal masked a grey horizontal line, and the catalog's goal of the frame (when
known) a cyan star. Bottom row: bird's-eye views of the best mode for a few goal bearings (the
sweep's nearest to -90, -45, 0, 45, 90), one line per distance (darker = nearer) with its goal
marker, and the masked-goal best mode a wide grey line under them.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError
from mimic_viz import style
from mimic_viz.figures import check_figure_path, save_figure

#: the goal bearings of the bird's-eye row (the sweep's nearest bearings are drawn)
BEV_BEARINGS_DEG = (-90.0, -45.0, 0.0, 45.0, 90.0)


def _nearest_bearings(available, wanted=BEV_BEARINGS_DEG) -> list[float]:
    out = []
    for w in wanted:
        b = min(available, key=lambda a: (abs(((a - w) + 180.0) % 360.0 - 180.0), a))
        if b not in out:
            out.append(b)
    return out


def _broken(x, y):
    """y with a gap (NaN) where it wraps around +-180 between neighbours, so a line does not cross the panel."""
    xs, ys = [], []
    for i, (a, b) in enumerate(zip(x, y)):
        b = np.nan if b is None else float(b)
        if i and not np.isnan(b) and not np.isnan(ys[-1]) and abs(b - ys[-1]) > 180.0:
            xs.append(np.nan)
            ys.append(np.nan)
        xs.append(float(a))
        ys.append(b)
    return np.array(xs), np.array(ys)


def _distance_colors(n: int) -> list:
    """Shades of the best mode's green per distance, the nearest darkest."""
    return [style.mix(style.BEST_MODE, style.BLACK, 0.55 * (1 - i / max(1, n - 1))) for i in range(n)]


def _fmt(v, spec: str = ".0f", none: str = "n/a") -> str:
    return none if v is None else format(v, spec)


def goal_sweep_figure(result: dict, out_png: str | os.PathLike) -> Path:
    """Write the goal-sweep figure of ``result`` (:func:`~mimic_core.eval.probe.goal_sweep`) to ``out_png``
    (.png, .pdf or .svg; written atomically); returns the path."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    out = check_figure_path(out_png)
    if not isinstance(result, dict) or result.get("probe") != "goal_sweep" or not result.get("sweep"):
        raise ConfigError("goal sweep figure: not a goal_sweep result")
    st = result["settings"]
    distances = [float(d) for d in st["distances_m"]]
    bearings = [float(b) for b in st["bearings_deg"]]
    runs = {(float(r["distance_m"]), float(r["bearing_deg"])): r for r in result["sweep"]}
    per = {float(p["distance_m"]): p for p in result["summary"]["per_distance"]}
    masked, actual = result.get("masked"), result.get("actual_goal")
    top_score = max((m["score"] or 0.0) for r in result["sweep"] for m in r["modes"]) or 1.0
    bev = _nearest_bearings(bearings)

    with plt.rc_context(style.MATPLOTLIB_RC):
        fig = plt.figure(figsize=(max(2.9 * len(distances), 2.3 * len(bev)), 6.9))
        outer = fig.add_gridspec(2, 1, height_ratios=[1.0, 0.86], hspace=0.42, bottom=0.13, top=0.9)
        top = outer[0].subgridspec(1, len(distances), wspace=0.28)
        bottom = outer[1].subgridspec(1, len(bev), wspace=0.12)
        lim = (-185.0, 185.0)
        dot = style.mix(style.MODE_RAMP_LOW, style.MODE_RAMP_HIGH, 0.3)
        for j, d in enumerate(distances):
            ax = fig.add_subplot(top[0, j])
            ax.plot(lim, lim, "--", color=style.MUTED_TEXT.hex, lw=0.8, zorder=1)
            if masked is not None and masked["best_endpoint_bearing_deg"] is not None:
                # wide, under the best mode's line: still seen where a goal-blind policy's line covers it
                ax.axhline(masked["best_endpoint_bearing_deg"], color=style.PAST.hex, lw=4.0, alpha=0.7, zorder=2)
            xs, ys, cs = [], [], []
            for b in bearings:
                for m in runs[(d, b)]["modes"]:
                    if m["endpoint_bearing_deg"] is None:
                        continue
                    xs.append(b)
                    ys.append(m["endpoint_bearing_deg"])
                    cs.append(dot.mpl_rgba(0.12 + 0.88 * float(m["score"] or 0.0) / top_score))
            ax.scatter(xs, ys, s=11, c=cs, edgecolors="none", zorder=3)
            bx, by = _broken(bearings, [runs[(d, b)]["best_endpoint_bearing_deg"] for b in bearings])
            ax.plot(
                bx,
                by,
                "-o",
                color=style.BEST_MODE.hex,
                lw=1.5,
                ms=3.2,
                mec=style.BLACK.hex,
                mew=style.PANEL.marker_edge,
                zorder=4,
            )
            if (
                actual is not None
                and actual.get("best_endpoint_bearing_deg") is not None
                and min(distances, key=lambda x: abs(x - actual["distance_m"])) == d
            ):
                ax.plot(
                    [actual["bearing_deg"]],
                    [actual["best_endpoint_bearing_deg"]],
                    "*",
                    ms=11,
                    color=style.GOAL.hex,
                    mec=style.BLACK.hex,
                    mew=0.6,
                    zorder=5,
                )
            ax.set_xlim(lim)
            ax.set_ylim(lim)
            ticks = [-180, -90, 0, 90, 180]
            ax.set_xticks(ticks)
            ax.set_yticks(ticks)
            ax.tick_params(labelsize=7)
            ax.set_aspect("equal")
            ax.grid(color=style.LANE_BACKGROUND.hex, lw=0.5, zorder=0)
            s = per[d]["endpoint"]
            ax.set_title(
                f"goal at {d:g} m: {per[d]['reading']}\nMAE {_fmt(s['mae_deg'])}\u00b0, "
                f"slope {_fmt(s['slope'], '.2f')} (|bearing| \u2264 {st['front_deg']:g}\u00b0)",
                fontsize=8,
            )
            ax.set_xlabel("goal bearing (\u00b0, + left)", fontsize=8)
            if j == 0:
                ax.set_ylabel("mode endpoint bearing (\u00b0)", fontsize=8)

        colors = _distance_colors(len(distances))
        axes, pts = [], [np.zeros((1, 2))]
        for j, b in enumerate(bev):
            ax = fig.add_subplot(bottom[0, j])
            axes.append(ax)
            phi = math.radians(b)
            if masked is not None:
                t = np.vstack([[0.0, 0.0], np.asarray(masked["modes"][masked["best"]]["traj"], float)[:, :2]])
                ax.plot(
                    -t[:, 1], t[:, 0], "-", color=style.PAST.hex, lw=4.0, alpha=0.6, zorder=2, solid_capstyle="round"
                )
                pts.append(t)
            for d, c in zip(distances, colors):
                r = runs[(d, b)]
                t = np.vstack([[0.0, 0.0], np.asarray(r["modes"][r["best"]]["traj"], float)[:, :2]])
                ax.plot(-t[:, 1], t[:, 0], "-", color=c.hex, lw=1.6, zorder=3, solid_capstyle="round")
                gx, gy = d * math.cos(phi), d * math.sin(phi)
                ax.plot([-gy], [gx], "*", ms=10, color=style.GOAL.hex, mec=c.hex, mew=1.0, zorder=4)
                ax.annotate(
                    f"{d:g} m",
                    (-gy, gx),
                    xytext=(4, 3),
                    textcoords="offset points",
                    fontsize=6,
                    color=style.TITLE_TEXT.hex,
                )
                pts += [t, np.array([[gx, gy]])]
            ax.plot([0], [0], "^", ms=6, color=style.EGO.hex, mec=style.BLACK.hex, mew=0.5, zorder=5)
            ax.set_title(f"goal bearing {b:+g}\u00b0", fontsize=8)
            ax.tick_params(labelsize=6)
            ax.grid(color=style.LANE_BACKGROUND.hex, lw=0.5, zorder=0)
            if j:
                ax.tick_params(labelleft=False)
            else:
                ax.set_ylabel("ahead (m)", fontsize=7)
            ax.set_xlabel("\u2190 left   (m)   right \u2192", fontsize=7)
        allp = np.vstack(pts)
        half = max(2.0, float(np.abs(allp).max()) * 1.08)
        for ax in axes:
            ax.set_xlim(-half, half)
            ax.set_ylim(-half, half)
            ax.set_aspect("equal")

        lw = style.PANEL.legend_line
        handles = [
            Line2D([], [], color=style.BEST_MODE.hex, marker="o", ms=4, lw=lw, label="best mode"),
            Line2D([], [], color=dot.hex, marker="o", ls="none", ms=4, label="final modes (opacity: score)"),
            Line2D([], [], color=style.MUTED_TEXT.hex, ls="--", lw=1, label="goal bearing (follows the goal)"),
            Line2D([], [], color=style.PAST.hex, lw=4.0, alpha=0.7, label="goal masked: best mode"),
        ]
        if actual is not None:
            handles.append(
                Line2D(
                    [],
                    [],
                    color=style.GOAL.hex,
                    marker="*",
                    ls="none",
                    ms=8,
                    mec=style.BLACK.hex,
                    label=f"catalog goal ({actual['distance_m']:.1f} m, {actual['bearing_deg']:+.0f}\u00b0): best mode",
                )
            )
        handles += [
            Line2D([], [], color=c.hex, lw=lw, label=f"best mode, goal at {d:g} m") for d, c in zip(distances, colors)
        ]
        fig.legend(
            handles=handles,
            loc="lower center",
            ncol=min(4, len(handles)),
            fontsize=7,
            frameon=False,
            bbox_to_anchor=(0.5, 0.0),
        )
        ck = Path(str(result.get("checkpoint", ""))).name
        fig.suptitle(
            f"goal sweep: {Path(result['log']).name} frame {result['frame']}, policy {ck} "
            f"({st['architecture']}); {len(bearings)} bearings x {len(distances)} distances",
            fontsize=9,
            color=style.TITLE_TEXT.hex,
        )
        save_figure(fig, out)
    return out


__all__ = ["BEV_BEARINGS_DEG", "goal_sweep_figure"]
