"""Curation plots from a catalog: classes before and after balancing, speeds, abnormal segments.

``plot_curation_stats(catalog_df, out_path)`` is what ``mimic stats --plot``
calls. The catalog needs ``log`` and ``t_ns``; ``behavior``, ``keep``,
``weight``, ``abnormal``, ``abnormal_kind`` and ``v`` are used when present.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from mimic_core.errors import ConfigError
from mimic_viz import style
from mimic_viz.figures import save_figure
from mimic_viz.style import ABNORMAL_COLORS, BEHAVIOR_COLORS, PANEL, label_color

BEHAVIORS = ["straight", "turn_left", "turn_right", "stopped", "reversing"]


def plot_curation_stats(catalog_df, out_path: str | os.PathLike, *, max_logs: int = 30) -> Path:
    """Save a 2x2 panel of curation statistics to ``out_path`` (.png, .pdf, .svg); returns the path.

    (a) behaviour classes before and after balancing (kept samples, weighted
    when ``weight`` is present); (b) speed distribution, all vs kept;
    (c) abnormal samples by kind; (d) abnormal segments on a timeline per log.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    import polars as pl

    from mimic_viz.excerpt import load_catalog

    out = Path(out_path)
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ConfigError(f"{out}: the plot must be .png, .pdf or .svg")
    df = load_catalog(catalog_df)
    if not len(df):
        raise ConfigError("the catalog is empty: nothing to plot")
    with plt.rc_context(style.MATPLOTLIB_RC):
        fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.2))
        (a, b), (c, d) = axes
        # (a) classes before / after balancing
        beh = df["behavior"].fill_null("unknown").cast(pl.Utf8)
        keep = df["keep"].fill_null(True).to_numpy().astype(bool)
        names = [n for n in BEHAVIORS if n in set(beh.to_list())] + sorted(set(beh.to_list()) - set(BEHAVIORS))
        before = np.array([(beh == n).sum() for n in names], float)
        after = np.array([((beh == n).to_numpy() & keep).sum() for n in names], float)
        x = np.arange(len(names))
        colors = [label_color(BEHAVIOR_COLORS, n).hex for n in names]
        a.bar(x - 0.2, before, 0.4, color=colors, alpha=0.35, label="all samples", edgecolor="none")
        a.bar(x + 0.2, after, 0.4, color=colors, label="kept (balanced)", edgecolor="none")
        for xi, (b0, b1) in enumerate(zip(before, after)):
            a.text(xi - 0.2, b0, f"{int(b0)}", ha="center", va="bottom", fontsize=7, color=style.MUTED_TEXT.hex)
            a.text(xi + 0.2, b1, f"{int(b1)}", ha="center", va="bottom", fontsize=7)
        a.set_xticks(x, [n.replace("_", " ") for n in names])
        a.set_ylabel("samples (5 Hz)")
        a.set_title("(a) behaviour classes before and after balancing", loc="left")
        a.legend(frameon=False, fontsize=7)
        # (b) speed distribution
        if "v" in df.columns:
            v = df["v"].cast(pl.Float64).to_numpy()
            ok = np.isfinite(v)
            bins = np.linspace(
                min(-2.5, np.nanmin(v[ok]) if ok.any() else 0), max(2.5, np.nanmax(v[ok]) if ok.any() else 1), 46
            )
            b.hist(v[ok], bins=bins, color=style.ALL_SAMPLES.hex, label="all")
            b.hist(v[ok & keep], bins=bins, color=style.KEPT_SAMPLES.hex, alpha=0.85, label="kept")
            b.axvline(0, color=style.BLACK.hex, lw=PANEL.stats_zero_line)
            b.set_xlabel("forward speed (m/s)")
            b.set_ylabel("samples")
            b.legend(frameon=False, fontsize=7)
        else:
            b.text(0.5, 0.5, "no speed column (v) in the catalog", ha="center", va="center", transform=b.transAxes)
            b.set_axis_off()
        b.set_title("(b) speed distribution", loc="left")
        # (c) abnormal by kind
        kinds = df["abnormal_kind"].cast(pl.Utf8)
        flagged = df["abnormal"].fill_null(False).to_numpy().astype(bool) | kinds.is_not_null().to_numpy()
        klist = [k if k else "unspecified" for k in kinds.to_list()]
        uniq = sorted({k for k, f in zip(klist, flagged) if f})
        counts = [sum(1 for k, f in zip(klist, flagged) if f and k == u) for u in uniq]
        if uniq:
            y = np.arange(len(uniq))
            c.set_ylim(-0.8, max(2, len(uniq)) - 0.2)
            c.barh(y, counts, height=0.55, color=[label_color(ABNORMAL_COLORS, u).hex for u in uniq])
            c.set_yticks(y, [u.replace("_", " ") for u in uniq])
            for yi, n in zip(y, counts):
                c.text(n, yi, f" {n} ({100 * n / len(df):.1f}%)", va="center", fontsize=7)
            c.set_xlim(0, max(counts) * 1.35)
            c.set_xlabel("samples")
        else:
            c.text(0.5, 0.5, "no abnormal samples", ha="center", va="center", transform=c.transAxes)
            c.set_axis_off()
        c.set_title("(c) abnormal samples by kind", loc="left")
        # (d) abnormal segments on a timeline
        logs = df["log"].unique(maintain_order=True).to_list()[:max_logs]
        t = df["t_ns"].to_numpy()
        logcol = df["log"].to_list()
        for row, name in enumerate(logs):
            m = np.array([lg == name for lg in logcol])
            tt = t[m]
            t0 = tt.min()
            secs = (tt - t0) / 1e9
            order = np.argsort(secs)
            secs = secs[order]
            fl = flagged[m][order]
            kk = np.array(klist, dtype=object)[m][order]
            d.plot(
                [secs[0], secs[-1]],
                [row, row],
                color=style.LANE_BACKGROUND.hex,
                lw=PANEL.stats_lane,
                solid_capstyle="butt",
            )
            dt = np.median(np.diff(secs)) if len(secs) > 1 else 0.2
            i = 0
            while i < len(secs):
                if fl[i]:
                    j = i
                    while j + 1 < len(secs) and fl[j + 1] and kk[j + 1] == kk[i]:
                        j += 1
                    d.plot(
                        [secs[i], secs[j] + dt],
                        [row, row],
                        lw=PANEL.stats_lane,
                        solid_capstyle="butt",
                        color=label_color(ABNORMAL_COLORS, kk[i]).hex,
                    )
                    i = j + 1
                else:
                    i += 1
        d.set_yticks(range(len(logs)), [Path(str(n)).stem for n in logs], fontsize=7)
        d.set_ylim(max(2, len(logs)) - 0.5, -0.5)
        d.set_xlabel("time in log (s)")
        d.set_title("(d) abnormal segments", loc="left")
        from matplotlib.lines import Line2D

        shown = [u for u in uniq if u in ABNORMAL_COLORS or u == "unspecified"]
        if shown:
            d.legend(
                handles=[
                    Line2D(
                        [],
                        [],
                        color=label_color(ABNORMAL_COLORS, u).hex,
                        lw=PANEL.stats_legend,
                        label=u.replace("_", " "),
                    )
                    for u in shown
                ],
                frameon=False,
                fontsize=7,
                loc="upper center",
                bbox_to_anchor=(0.5, -0.18),
                ncol=len(shown),
            )
        for ax in (a, b, c, d):
            ax.spines[["top", "right"]].set_visible(False)
        hours = 0.0
        for name in df["log"].unique().to_list():
            tt = df.filter(pl.col("log") == name)["t_ns"]
            hours += (tt.max() - tt.min()) / 3.6e12
        fig.suptitle(
            f"Curation: {len(df)} samples from {df['log'].n_unique()} log(s), {hours * 60:.1f} min; "
            f"{int(keep.sum())} kept",
            x=0.01,
            ha="left",
            fontsize=10,
        )
        fig.tight_layout()
        save_figure(fig, out)
    return out
