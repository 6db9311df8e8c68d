"""A closed-loop drive from above: where the route went, where the robot drove, and how it ended.

``drive_figure(log_or_drive, out)`` draws one saved drive
(:class:`~mimic_viz.closed_loop.ClosedLoopDrive`) as a bird's-eye view of its
world around the route: the ground (the scene's ground raster, coloured by
its albedo: road, sidewalks, crosswalks, grass), the solids the robot can hit
(buildings, parked cars, poles, other obstacles, by collision kind), the
route's polyline and waypoints, its safe path, the driven path coloured by
time, the final modes of the policy's last few steps (faded with age, the mode
followed green), the goal the policy had last, the people where they were at
the end (crossing ones darker), and the robot's footprint where it ended with
the outcome ("collision: pole at 14.2 s"). What ``mimic closed-loop --failures``
writes per failed route.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mimic_viz import style
from mimic_viz.closed_loop import ClosedLoopDrive, read_drive
from mimic_viz.figures import check_figure_path, save_figure
from mimic_viz.style import PANEL

#: the policy steps whose modes are drawn (the last ones)
LAST_STEPS = 5
#: metres of world shown round the route and the drive
MARGIN_M = 5.0
#: the figure's width, inches
FIGURE_WIDTH_IN = 6.0
#: the shown area is padded to an aspect (height / width) within these
ASPECT_RANGE = (0.6, 1.25)
#: a drive's area wider than this (m) gets a second panel round where it ended, this half-width (m)
ZOOM_ABOVE_M, ZOOM_HALF_M = 70.0, 12.0
#: the legend's top, points under the map's bottom edge (below the tick labels and the x label)
LEGEND_BELOW_PT = 30.0
#: line widths (points) of the drawing
ROUTE_LW, SAFE_LW, DRIVEN_LW, MODE_LW, CHOSEN_LW = 1.0, 1.2, 2.4, 0.9, 1.7


def _outline(lw: float, alpha: float = 0.55):
    from matplotlib import patheffects as pe

    return [pe.Stroke(linewidth=lw + PANEL.outline_extra, foreground=style.BLACK.hex, alpha=alpha), pe.Normal()]


def _extent(drive, last) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of the area shown: the route, the drive and the last modes, with a margin."""
    pts = [drive.polyline, drive.odometry[:, :2] if len(drive.odometry) else np.zeros((0, 2))]
    pts += [drive.modes_world(k).reshape(-1, 2) for k in last]
    pts.append(drive.goal_xy[last] if len(last) else np.zeros((0, 2)))
    xy = np.concatenate([p for p in pts if len(p)]) if any(len(p) for p in pts) else np.zeros((1, 2))
    xy = xy[np.isfinite(xy).all(axis=1)]
    x0, y0 = xy.min(axis=0) - MARGIN_M
    x1, y1 = xy.max(axis=0) + MARGIN_M
    w, h = x1 - x0, y1 - y0
    lo, hi = ASPECT_RANGE
    if h / w < lo:
        pad = (lo * w - h) / 2
        y0, y1 = y0 - pad, y1 + pad
    elif h / w > hi:
        pad = (h / hi - w) / 2
        x0, x1 = x0 - pad, x1 + pad
    if drive.scene is not None:  # not past the world's edge
        bx0, by0, bx1, by1 = drive.scene.bounds
        x0, y0, x1, y1 = max(x0, bx0), max(y0, by0), min(x1, bx1), min(y1, by1)
    return float(x0), float(y0), float(x1), float(y1)


def _draw_ground(ax, scene, extent) -> None:
    """The scene's ground raster in the shown area, coloured by the ground's albedo (sRGB)."""
    from mimic_core.sim.scene import GROUND_ALBEDO, RASTER_RES

    x0, y0, x1, y1 = extent
    bx0, by0, _, _ = scene.bounds
    r = scene.raster
    i0, i1 = (int(np.clip(np.floor((v - bx0) / RASTER_RES), 0, r.shape[1])) for v in (x0, x1))
    j0, j1 = (int(np.clip(np.ceil((v - by0) / RASTER_RES), 0, r.shape[0])) for v in (y0, y1))
    if i1 <= i0 or j1 <= j0:
        return
    rgb = np.clip(GROUND_ALBEDO, 0.0, 1.0) ** (1 / 2.2)  # linear albedo -> display
    img = rgb[r[j0:j1, i0:i1]]
    ax.imshow(
        img,
        origin="lower",
        interpolation="nearest",
        zorder=0,
        extent=(bx0 + i0 * RASTER_RES, bx0 + i1 * RASTER_RES, by0 + j0 * RASTER_RES, by0 + j1 * RASTER_RES),
    )


def _draw_solids(ax, collider, extent) -> None:
    """The solids the robot can hit (boxes and circles of the collider) that lie in the shown area."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle, Rectangle

    x0, y0, x1, y1 = extent
    patches, colors = [], []
    for (a0, b0, a1, b1), kind in zip(collider.boxes, collider.box_kind):
        if a1 >= x0 and a0 <= x1 and b1 >= y0 and b0 <= y1:
            patches.append(Rectangle((a0, b0), a1 - a0, b1 - b0))
            colors.append(style.OBSTACLE_COLORS[str(kind)].mpl_rgba(0.85))
    for (cx, cy, rad), kind in zip(collider.circles, collider.circle_kind):
        if x0 - rad <= cx <= x1 + rad and y0 - rad <= cy <= y1 + rad:
            patches.append(Circle((cx, cy), max(float(rad), 0.08)))
            colors.append(style.OBSTACLE_COLORS[str(kind)].mpl_rgba(0.9))
    if patches:
        ax.add_collection(PatchCollection(patches, facecolors=colors, edgecolors="none", zorder=1))


def _footprint(x: float, y: float, yaw: float) -> np.ndarray:
    """(5, 2) the robot's footprint rectangle at a pose, closed."""
    from mimic_core.eval.closed_loop.collision import FOOTPRINT_LENGTH, FOOTPRINT_WIDTH

    hl, hw = FOOTPRINT_LENGTH / 2, FOOTPRINT_WIDTH / 2
    c = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw], [hl, hw]])
    R = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    return c @ R.T + (x, y)


def _label_offset(ax, at, text: str, avoid: np.ndarray, fontsize: float = 8.0) -> tuple[float, float]:
    """Where to put a label for the point ``at`` (an offset in points): of a ring of places round it, the
    one whose box keeps furthest from the ``avoid`` points (N, 2) (the route, the drive, the modes) and
    stays inside the axes."""
    fig = ax.figure
    to_pt = 72.0 / fig.dpi
    disp = ax.transData.transform(np.asarray(avoid, np.float64)[np.isfinite(avoid).all(axis=1)]) * to_pt
    here = ax.transData.transform(np.asarray(at, np.float64)[None])[0] * to_pt
    box = ax.get_window_extent()
    lo, hi = np.array([box.x0, box.y0]) * to_pt, np.array([box.x1, box.y1]) * to_pt
    half = np.array([0.3 * fontsize * len(text) + 4, 0.5 * fontsize + 4])  # half the box, points
    best, best_score = (0.0, 28.0), -np.inf
    for r in (34.0, 60.0):
        for a in np.radians(np.arange(0, 360, 30) + 15):
            off = np.array([np.cos(a) * (r + half[0] * abs(np.cos(a))), np.sin(a) * (r * 0.6 + half[1])])
            c = here + off
            inside = np.all(c - half >= lo) and np.all(c + half <= hi)
            # the box's distance to the nearest point to avoid (0 inside the box)
            d = np.maximum(np.abs(disp - c) - half, 0.0) if len(disp) else np.full((1, 2), 99.0)
            score = float(np.hypot(d[:, 0], d[:, 1]).min()) - (1e3 if not inside else 0.0) - 0.05 * r
            if score > best_score:
                best, best_score = (float(off[0]), float(off[1])), score
    return best


def end_extent(drive, half_m: float = ZOOM_HALF_M) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) of a square ``2 half_m`` wide round where the drive ended."""
    ex, ey, _ = drive.end_pose()
    return float(ex - half_m), float(ey - half_m), float(ex + half_m), float(ey + half_m)


def draw_drive(ax, drive, *, last_steps: int = LAST_STEPS, extent=None):
    """Draw a :class:`~mimic_viz.closed_loop.ClosedLoopDrive` from above into ``ax`` (world metres) over
    ``extent`` (x0, y0, x1, y1; default: the route and the drive with a margin); returns the driven path's
    LineCollection (for a colour bar), or None."""
    from matplotlib.collections import LineCollection

    S = len(drive)
    last = list(range(max(0, S - int(last_steps)), S))
    extent = _extent(drive, last) if extent is None else tuple(float(v) for v in extent)
    x0, y0, x1, y1 = extent
    if drive.scene is not None:
        _draw_ground(ax, drive.scene, extent)
        _draw_solids(ax, drive.collider, extent)
    else:
        ax.set_facecolor(style.LANE_BACKGROUND.hex)
    # the route, its waypoints and its safe path
    safe = drive.safe_path
    if safe is not None:
        ax.plot(
            safe[:, 0],
            safe[:, 1],
            color=style.SAFE_PATH.hex,
            lw=SAFE_LW,
            zorder=3,
            solid_capstyle="round",
            label="safe path",
        )
    if len(drive.polyline):
        ax.plot(
            drive.polyline[:, 0],
            drive.polyline[:, 1],
            color=style.ROUTE.hex,
            lw=ROUTE_LW,
            ls=(0, (4, 3)),
            zorder=3,
            label="route",
        )
        wp = drive.waypoints
        ax.scatter(
            wp[:, 0],
            wp[:, 1],
            s=16,
            color=style.WAYPOINT.hex,
            edgecolors=style.ROUTE.hex,
            linewidths=0.8,
            zorder=4,
            label="waypoints",
        )
        from matplotlib.patches import Circle

        from mimic_core.eval.closed_loop.outcomes import GOAL_RADIUS_M

        ax.add_patch(
            Circle(tuple(wp[-1]), GOAL_RADIUS_M, fill=False, ec=style.ROUTE.hex, lw=0.8, ls=(0, (2, 2)), zorder=3)
        )
    # the driven path, coloured by time
    lc = None
    if len(drive.odometry) >= 2:
        t = (drive.odometry_t_ns - drive.start_ns) / 1e9
        xy = drive.odometry[:, :2]
        jump = np.hypot(*np.diff(xy, axis=0).T) > 0.5  # interventions put the robot back: no line across
        segs = np.stack([xy[:-1], xy[1:]], axis=1)[~jump]
        lc = LineCollection(
            segs,
            cmap=style.DRIVEN_COLORMAP,
            linewidths=DRIVEN_LW,
            zorder=5,
            capstyle="round",
            path_effects=_outline(DRIVEN_LW, 0.4),
        )
        lc.set_array(((t[:-1] + t[1:]) / 2)[~jump])
        lc.set_clim(0.0, max(float(t[-1]), 1e-3))
        ax.add_collection(lc)
        sx, sy, syaw = drive.odometry[0]
        ax.plot(*_footprint(sx, sy, syaw).T, color=style.ROUTE.hex, lw=0.8, zorder=6)
        ax.annotate(
            "start",
            (sx, sy),
            xytext=(-4, -10),
            textcoords="offset points",
            fontsize=7,
            color=style.TITLE_TEXT.hex,
            ha="right",
            zorder=9,
        )
    for iv in drive.interventions:
        j = int(
            np.clip(
                np.searchsorted(drive.odometry_t_ns, drive.start_ns + int(iv["t_s"] * 1e9)) - 1,
                0,
                max(len(drive.odometry) - 1, 0),
            )
        )
        if len(drive.odometry):
            ax.scatter(
                *drive.odometry[j, :2], marker="x", s=28, color=style.OUTCOME_FAILED.hex, linewidths=1.2, zorder=7
            )
    # the final modes of the last steps: older ones fainter, the mode followed green and on top
    for age, k in enumerate(reversed(last)):
        alpha = 1.0 if age == 0 else max(0.2, 0.75 - 0.15 * age)
        paths = drive.modes_world(k)
        chosen = int(drive.chosen[k])
        order = [j for j in range(len(paths)) if j != chosen] + ([chosen] if chosen < len(paths) else [])
        for j in order:
            is_chosen = j == chosen
            lw = CHOSEN_LW if is_chosen else MODE_LW
            color = style.BEST_MODE if is_chosen else style.OTHER_MODES
            ax.plot(
                paths[j, :, 0],
                paths[j, :, 1],
                color=color.hex,
                lw=lw,
                alpha=alpha,
                zorder=(8 if is_chosen else 7) + (0.5 if age == 0 else 0),
                solid_capstyle="round",
                path_effects=_outline(lw, 0.5 * alpha) if age == 0 else None,
            )
    # the goal the policy had last
    if S:
        g = drive.goal_xy[-1]
        ax.scatter(
            [g[0]],
            [g[1]],
            marker="*",
            s=130,
            color=style.GOAL.hex,
            edgecolors=style.BLACK.hex,
            linewidths=PANEL.marker_edge,
            zorder=10,
        )
    # the people where they were at the end
    people, kinds = drive.people_at(drive.end_ns)
    if len(people):
        from matplotlib.patches import Circle

        from mimic_core.eval.closed_loop.collision import PERSON_RADIUS

        for (px, py), kind in zip(people, kinds):
            if x0 - 1 <= px <= x1 + 1 and y0 - 1 <= py <= y1 + 1:
                color = style.PERSON_CROSSING if kind == "across" else style.PERSON
                ax.add_patch(Circle((px, py), PERSON_RADIUS, fc=color.hex, ec=style.BLACK.hex, lw=0.5, zorder=9))
    # where it ended, and how
    ex, ey, eyaw = drive.end_pose()
    end_color = style.OUTCOME_FAILED if drive.failed else style.OUTCOME_REACHED
    ax.fill(*_footprint(ex, ey, eyaw).T, fc=end_color.mpl_rgba(0.35), ec=end_color.hex, lw=1.2, zorder=11)
    ax.scatter(
        [ex],
        [ey],
        marker="X",
        s=60,
        color=end_color.hex,
        edgecolors=style.BLACK.hex,
        linewidths=PANEL.marker_edge,
        zorder=12,
    )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal", adjustable="box")
    text = drive.outcome_text()
    avoid = [drive.polyline, drive.odometry[:, :2], drive.goal_xy[-1:]] + ([safe] if safe is not None else [])
    avoid += [drive.modes_world(k)[int(drive.chosen[k])] for k in last[-1:] if len(drive.modes[k])]
    dx, dy = _label_offset(ax, (ex, ey), text, np.concatenate([a for a in avoid if len(a)]))
    ax.annotate(
        text,
        (ex, ey),
        xytext=(dx, dy),
        textcoords="offset points",
        ha="center",
        va="center",
        fontsize=8,
        color=style.WHITE.hex,
        zorder=13,
        bbox=dict(boxstyle="round,pad=0.3", fc=end_color.mpl_rgba(0.9), ec="none"),
        arrowprops=dict(arrowstyle="-", color=end_color.hex, lw=1.0, shrinkA=0, shrinkB=4),
    )
    ax.tick_params(labelsize=7)
    ax.set_xlabel("x (m, east)", fontsize=7)
    ax.set_ylabel("y (m, north)", fontsize=7)
    return lc


def _legend(fig, ax, drive) -> None:
    from matplotlib.lines import Line2D

    items = [
        Line2D(
            [],
            [],
            color=style.ROUTE.hex,
            lw=ROUTE_LW,
            ls=(0, (4, 3)),
            marker="o",
            markersize=4,
            markerfacecolor=style.WAYPOINT.hex,
            label="route, waypoints",
        ),
        Line2D([], [], color=style.SAFE_PATH.hex, lw=SAFE_LW, label="safe path"),
        Line2D([], [], color=style.BEST_MODE.hex, lw=CHOSEN_LW, label="mode followed"),
        Line2D([], [], color=style.OTHER_MODES.hex, lw=MODE_LW, label="other modes"),
        Line2D(
            [], [], color=style.GOAL.hex, marker="*", lw=0, markersize=9, markeredgecolor=style.BLACK.hex, label="goal"
        ),
    ]
    if drive.scene is not None and drive.scene.pedestrians:
        items.append(
            Line2D(
                [],
                [],
                color=style.PERSON_CROSSING.hex,
                marker="o",
                lw=0,
                markersize=6,
                markeredgecolor=style.BLACK.hex,
                label="people (crossing darker)",
            )
        )
    from matplotlib.transforms import offset_copy

    # under the axes' x label, whatever the axes' size
    wide = ax.get_position().width * fig.get_figwidth() > 4.5  # inches: room for one row
    ax.legend(
        handles=items,
        loc="upper center",
        ncol=min(len(items), 6 if wide else 3),
        frameon=False,
        fontsize=7,
        bbox_to_anchor=(0.5, 0.0),
        bbox_transform=offset_copy(ax.transAxes, fig=fig, y=-LEGEND_BELOW_PT, units="points"),
        handlelength=1.8,
        columnspacing=1.1,
    )


def drive_figure(
    drive, out: str | os.PathLike, *, last_steps: int = LAST_STEPS, width_in: float = FIGURE_WIDTH_IN
) -> Path:
    """The bird's-eye figure of a closed-loop drive (a :class:`~mimic_viz.closed_loop.ClosedLoopDrive`,
    or the path of its saved log), saved to ``out`` (.png, .pdf or .svg); returns ``out``.

    ``last_steps``: the policy steps whose final modes are drawn (the last ones, older fainter). A drive
    whose area is more than :data:`ZOOM_ABOVE_M` across (a long route) gets a second panel: the
    :data:`ZOOM_HALF_M` metres round where it ended.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from mpl_toolkits.axes_grid1 import make_axes_locatable

    out = check_figure_path(out)
    if not isinstance(drive, ClosedLoopDrive):
        drive = read_drive(drive)
    with plt.rc_context(style.MATPLOTLIB_RC):
        S = len(drive)
        x0, y0, x1, y1 = _extent(drive, list(range(max(0, S - int(last_steps)), S)))
        aspect = (y1 - y0) / (x1 - x0)
        zoom = max(x1 - x0, y1 - y0) > ZOOM_ABOVE_M
        if zoom:
            over_w = width_in * 1.6
            fig, (ax, zax) = plt.subplots(
                1,
                2,
                figsize=(over_w + width_in * 0.75, max(over_w * aspect, width_in * 0.75)),
                gridspec_kw={"width_ratios": [1.6, 0.75]},
            )
        else:
            fig, ax = plt.subplots(figsize=(width_in, width_in * aspect))
        lc = draw_drive(ax, drive, last_steps=last_steps)
        if zoom:
            draw_drive(zax, drive, last_steps=last_steps, extent=end_extent(drive))
            zax.set_title(
                f"where it ended ({2 * ZOOM_HALF_M:g} m across)", fontsize=8, color=style.TITLE_TEXT.hex, loc="left"
            )
        if lc is not None:  # a colour bar as tall as the map (the map's box shrinks to its aspect)
            cax = make_axes_locatable(ax).append_axes("right", size="2.5%", pad=0.08)
            bar = fig.colorbar(lc, cax=cax)
            bar.set_label("time (s)", fontsize=7)
            bar.ax.tick_params(labelsize=6.5)
        o = drive.outcome or {}
        policy = drive.policy if len(drive.policy) <= 40 else "…" + drive.policy[-39:]
        facts = [
            f"policy {policy}" if drive.policy else None,
            f"route {drive.route.get('length_m', 0):.1f} m",
            f"driven {o.get('distance_m', 0):.1f} m",
            f"{len(drive)} steps",
            f"SPL {o.get('spl', 0):.2f}",
            f"{len(drive.interventions)} interventions" if drive.interventions else None,
        ]
        ax.set_title(
            drive.title() + "\n" + "  \u00b7  ".join(f for f in facts if f),
            fontsize=9,
            color=style.TITLE_TEXT.hex,
            loc="left",
        )
        _legend(fig, ax, drive)
        save_figure(fig, out)
    return out


__all__ = ["LAST_STEPS", "ZOOM_ABOVE_M", "ZOOM_HALF_M", "draw_drive", "drive_figure", "end_extent"]
