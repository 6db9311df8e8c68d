"""Training goals and motion against the closed loop's, in one figure (``mimic distributions``).

``distributions_figure(train_df, route_df, out_png)`` takes the training side
(:func:`mimic_core.curation.goal_stats.training_goals`) and the route side
(:func:`mimic_core.eval.closed_loop.route_stats.drive_routes`' steps), both
with the columns :data:`~mimic_core.curation.goal_stats.QUANTITIES`, and draws
2 x 4 panels: (a) goal distance and (b) goal bearing as normalised densities,
overlaid; (c, d) the (bearing, distance) plane of each side as hexbins of the
share of its samples per cell, on one colour scale; (e) speed, (f) yaw rate,
(g) the heading change over the next 8 s (with the routes' corner turn angles
marked, given ``routes_df``); (h) the key shares side by side.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError
from mimic_viz import style
from mimic_viz.figures import check_figure_path, save_figure

#: the two sides (the training side in the curation plot's kept-samples blue)
TRAIN_COLOR = style.KEPT_SAMPLES
ROUTE_COLOR = style.CLOSED_LOOP_SIDE
HEX_CMAP = "viridis"


def _values(df, col: str) -> np.ndarray:
    if df is None or col not in df.columns or not df.height:
        return np.zeros(0)
    x = df[col].cast(float).fill_null(np.nan).to_numpy().astype(np.float64)
    return x[np.isfinite(x)]


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f}%"


def _median(x: np.ndarray) -> str:
    return f"{round(float(np.median(x)), 2) + 0.0:g}" if len(x) else "-"


def _hist(ax, sides, bins, xlabel: str, unit: str, *, log: bool = False, note: str | None = None) -> None:
    """Normalised densities of each side, overlaid (filled, with its outline); the medians in the corner."""
    for _label, x, color in sides:
        if not len(x):
            continue
        ax.hist(x, bins=bins, density=True, color=color.mpl_rgba(0.30), histtype="stepfilled", edgecolor="none")
        ax.hist(x, bins=bins, density=True, color=color.hex, histtype="step", lw=1.3)
    if log:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(f"density (per {unit}" + (", log scale)" if log else ")"))
    ax.set_xlim(bins[0], bins[-1])
    lines = [f"median {_median(x)} {unit}" for _label, x, _color in sides]
    for i, ((_label, _x, color), text) in enumerate(zip(sides, lines)):
        ax.text(0.98, 0.98 - 0.075 * i, text, transform=ax.transAxes, ha="right", va="top", fontsize=7, color=color.hex)
    if note:
        ax.text(0.02, 0.98, note, transform=ax.transAxes, ha="left", va="top", fontsize=7, color=style.MUTED_TEXT.hex)


def _bins(xs, lo=None, hi=None, n: int = 40, pad: float = 0.0, step: float | None = None) -> np.ndarray:
    allx = np.concatenate([x for x in xs if len(x)]) if any(len(x) for x in xs) else np.zeros(1)
    a = float(np.quantile(allx, 0.002)) if lo is None else lo
    b = float(np.quantile(allx, 0.998)) if hi is None else hi
    a, b = a - pad, b + pad
    if step:
        a, b = np.floor(a / step) * step, np.ceil(b / step) * step
    if b <= a:
        b = a + 1.0
    return np.linspace(a, b, n + 1)


def distributions_figure(
    train_df,
    route_df,
    out_png: str | os.PathLike,
    *,
    routes_df=None,
    train_label: str = "training",
    route_label: str = "closed loop",
    title: str | None = None,
) -> Path:
    """Save the comparison figure to ``out_png`` (.png, .pdf, .svg); returns the path.

    train_df, route_df: polars frames with the columns ``goal_d_m``,
    ``goal_bearing_deg``, ``speed_mps``, ``yaw_rate_dps``, ``turn_8s_deg``
    (either may be empty, not both); routes_df: the per-route frame (its
    ``turns_deg`` are marked on the turn panel); the labels name the sides in
    the legends; title: the figure's title (default: the sample counts).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm

    out = check_figure_path(out_png)
    n_train = 0 if train_df is None else train_df.height
    n_route = 0 if route_df is None else route_df.height
    if not n_train and not n_route:
        raise ConfigError("no training samples and no route steps: nothing to plot")
    T = {c: _values(train_df, c) for c in ("goal_d_m", "goal_bearing_deg", "speed_mps", "yaw_rate_dps", "turn_8s_deg")}
    R = {c: _values(route_df, c) for c in T}

    def sides(c):
        return [(train_label, T[c], TRAIN_COLOR), (route_label, R[c], ROUTE_COLOR)]

    with plt.rc_context(style.MATPLOTLIB_RC):
        fig, axes = plt.subplots(2, 4, figsize=(15.0, 7.6), layout="constrained")
        (a, b, c, d), (e, f, g, h) = axes
        # (a) goal distance
        dmax = max([float(np.max(x)) for x in (T["goal_d_m"], R["goal_d_m"]) if len(x)] + [1.0])
        _hist(a, sides("goal_d_m"), np.linspace(0.0, np.ceil(dmax + 0.5), 41), "goal distance (m)", "m")
        a.axvline(6.0, color=style.MUTED_TEXT.hex, lw=0.6, ls=":")
        a.set_title("(a) goal distance", loc="left")
        # (b) goal bearing
        bmax = max(
            [float(np.max(np.abs(x))) for x in (T["goal_bearing_deg"], R["goal_bearing_deg"]) if len(x)] + [45.0]
        )
        blim = min(180.0, np.ceil((bmax + 1) / 15.0) * 15.0)
        _hist(
            b,
            sides("goal_bearing_deg"),
            np.linspace(-blim, blim, 2 * int(blim // 5) + 1),
            "goal bearing (deg, + left)",
            "deg",
            log=True,
            note="0 = straight ahead",
        )
        for v in (-90, -45, 45, 90):
            if abs(v) < blim:
                b.axvline(v, color=style.MUTED_TEXT.hex, lw=0.6, ls=":")
        b.set_title("(b) goal bearing (5 deg bins)", loc="left")
        # (c, d) the (bearing, distance) plane, share of each side's samples per cell, one colour scale
        ext = (-blim, blim, 0.0, float(np.ceil(dmax + 0.5)))
        hexes = []
        for ax, letter, label, src, color in (
            (c, "c", train_label, train_df, TRAIN_COLOR),
            (d, "d", route_label, route_df, ROUTE_COLOR),
        ):
            x = y = np.zeros(0)
            if src is not None and src.height:
                both = src.select("goal_bearing_deg", "goal_d_m").drop_nulls()
                x, y = both["goal_bearing_deg"].to_numpy(), both["goal_d_m"].to_numpy()
            if len(x):
                hb = ax.hexbin(
                    x,
                    y,
                    C=np.full(len(x), 1.0 / len(x)),
                    reduce_C_function=np.sum,
                    gridsize=(36, 18),
                    extent=ext,
                    mincnt=0,
                    cmap=HEX_CMAP,
                    linewidths=0.0,
                )
                hexes.append(hb)
            else:
                ax.text(0.5, 0.5, "no samples", ha="center", va="center", transform=ax.transAxes)
            ax.set_xlim(ext[0], ext[1])
            ax.set_ylim(ext[2], ext[3])
            ax.set_xlabel("goal bearing (deg, + left)")
            ax.set_ylabel("goal distance (m)")
            ax.set_title(f"({letter}) goals of the {label.split(' (')[0]} side", loc="left", color=color.hex)
        if hexes:
            vals = np.concatenate([hb.get_array() for hb in hexes])
            vals = vals[np.isfinite(vals) & (vals > 0)]
            if len(vals):
                norm = LogNorm(vmin=max(float(vals.min()), 1e-4), vmax=float(vals.max()))
                for hb in hexes:
                    arr = np.ma.masked_less_equal(np.asarray(hb.get_array(), float), 0.0)
                    hb.set_array(arr)
                    hb.set_norm(norm)
                fig.colorbar(
                    hexes[-1],
                    ax=d,
                    fraction=0.06,
                    pad=0.02,
                    label="share of its side's samples per cell\n(one scale for (c) and (d))",
                )
        # (e) speed, (f) yaw rate, (g) heading change over 8 s
        _hist(e, sides("speed_mps"), _bins([T["speed_mps"], R["speed_mps"]], pad=0.05, step=0.1), "speed (m/s)", "m/s")
        e.set_title("(e) speed at the sample / step", loc="left")
        wl = max(
            10.0,
            float(
                np.ceil(
                    max(
                        [np.quantile(np.abs(x), 0.995) for x in (T["yaw_rate_dps"], R["yaw_rate_dps"]) if len(x)]
                        + [10.0]
                    )
                    / 5.0
                )
                * 5.0
            ),
        )
        _hist(f, sides("yaw_rate_dps"), np.linspace(-wl, wl, 41), "yaw rate (deg/s, + left)", "deg/s", log=True)
        f.set_title("(f) yaw rate", loc="left")
        tl = max(
            45.0,
            float(
                np.ceil(
                    max([np.max(np.abs(x)) for x in (T["turn_8s_deg"], R["turn_8s_deg"]) if len(x)] + [45.0]) / 15.0
                )
                * 15.0
            ),
        )
        _hist(
            g,
            sides("turn_8s_deg"),
            np.linspace(-tl - 5, tl + 5, 2 * int((tl + 5) // 5) + 1),
            "heading change over the next 8 s (deg, + left)",
            "deg",
            log=True,
        )
        turns = []
        if routes_df is not None and routes_df.height and "turns_deg" in routes_df.columns:
            turns = [t for ts in routes_df["turns_deg"].to_list() for t in (ts or [])]
        if turns:
            g.plot(
                turns,
                np.zeros(len(turns)),
                "|",
                color=style.BLACK.hex,
                ms=14,
                mew=1.2,
                transform=g.get_xaxis_transform(),
                clip_on=False,
            )
            g.text(
                0.02,
                0.98,
                f"| route corners' turn angles ({len(turns)})",
                transform=g.transAxes,
                ha="left",
                va="top",
                fontsize=7,
            )
        g.set_title("(g) turn of the future (8 s)", loc="left")
        # (h) key numbers, side by side
        h.set_axis_off()
        h.set_title("(h) side by side", loc="left")
        rows = _key_rows(T, R)
        text = f"{'':<19}{'training':>10}{'routes':>10}\n" + "\n".join(f"{k:<19}{u:>10}{v:>10}" for k, u, v in rows)
        h.text(0.0, 0.98, text, family="DejaVu Sans Mono", fontsize=7.5, va="top", ha="left", transform=h.transAxes)
        for ax in (a, b, c, d, e, f, g):
            ax.spines[["top", "right"]].set_visible(False)
        fig.suptitle(
            title or f"Goals and motion: {n_train} training samples vs {n_route} closed-loop steps",
            x=0.01,
            ha="left",
            fontsize=10,
        )
        from matplotlib.patches import Patch

        fig.legend(
            handles=[
                Patch(
                    facecolor=TRAIN_COLOR.mpl_rgba(0.3),
                    edgecolor=TRAIN_COLOR.hex,
                    label=f"{train_label}: {n_train} samples",
                ),
                Patch(
                    facecolor=ROUTE_COLOR.mpl_rgba(0.3),
                    edgecolor=ROUTE_COLOR.hex,
                    label=f"{route_label}: {n_route} policy steps (5 Hz)",
                ),
            ],
            loc="outside lower center",
            ncol=2,
            frameon=False,
            fontsize=8,
        )
        save_figure(fig, out)
    return out


def _key_rows(T: dict, R: dict) -> list[tuple[str, str, str]]:
    def q(x, p, fmt="{:.1f}"):
        return fmt.format(float(np.quantile(x, p))) if len(x) else "-"

    def share(x, test):
        return _pct(float(np.mean(test(x)))) if len(x) else "-"

    rows = [("samples", str(len(T["goal_d_m"])), str(len(R["goal_d_m"])))]
    for name, key, fmt in (
        ("goal d p05 (m)", 0.05, "{:.1f}"),
        ("goal d p50 (m)", 0.5, "{:.1f}"),
        ("goal d p95 (m)", 0.95, "{:.1f}"),
    ):
        rows.append((name, q(T["goal_d_m"], key, fmt), q(R["goal_d_m"], key, fmt)))
    rows.append(("goal d > 6 m", share(T["goal_d_m"], lambda x: x > 6), share(R["goal_d_m"], lambda x: x > 6)))
    rows.append(("goal d > 12 m", share(T["goal_d_m"], lambda x: x > 12), share(R["goal_d_m"], lambda x: x > 12)))
    ab_t, ab_r = np.abs(T["goal_bearing_deg"]), np.abs(R["goal_bearing_deg"])
    rows.append(("|bearing| p50 (deg)", q(ab_t, 0.5), q(ab_r, 0.5)))
    rows.append(("|bearing| p95 (deg)", q(ab_t, 0.95), q(ab_r, 0.95)))
    rows.append(("|bearing| > 45 deg", share(ab_t, lambda x: x > 45), share(ab_r, lambda x: x > 45)))
    rows.append(("|bearing| > 90 deg", share(ab_t, lambda x: x > 90), share(ab_r, lambda x: x > 90)))
    rows.append(("speed p50 (m/s)", q(T["speed_mps"], 0.5, "{:.2f}"), q(R["speed_mps"], 0.5, "{:.2f}")))
    rows.append(("|yaw| p95 (deg/s)", q(np.abs(T["yaw_rate_dps"]), 0.95), q(np.abs(R["yaw_rate_dps"]), 0.95)))
    rows.append(
        (
            "|turn 8s| > 30 deg",
            share(np.abs(T["turn_8s_deg"]), lambda x: x > 30),
            share(np.abs(R["turn_8s_deg"]), lambda x: x > 30),
        )
    )
    rows.append(("|turn 8s| p95 (deg)", q(np.abs(T["turn_8s_deg"]), 0.95), q(np.abs(R["turn_8s_deg"]), 0.95)))
    return rows


__all__ = ["distributions_figure"]
