"""Curation plots from a catalog: classes before and after balancing, speeds, abnormal segments.

``plot_curation_stats(catalog_df, out_path)`` is what ``mimic stats --plot``
calls. The catalog needs ``log`` and ``t_ns``; ``behavior``, ``keep``,
``weight``, ``abnormal``, ``abnormal_kind`` and ``v`` are used when present.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import polars as pl

from mimic_core.errors import ConfigError
from mimic_viz import style
from mimic_viz.figures import save_figure
from mimic_viz.style import ABNORMAL_COLORS, BEHAVIOR_COLORS, PANEL, label_color

BEHAVIORS = ["straight", "turn_left", "turn_right", "stopped", "reversing"]


def plot_curation_stats(catalog_df, out_path: str | os.PathLike, *, max_logs: int = 30) -> Path:
    """Save a 2x2 panel of curation statistics to ``out_path`` (.png, .pdf, .svg); returns the path.

    (a) behaviour classes before and after balancing (all samples, kept samples);
    (b) speed distribution, all vs kept; (c) abnormal samples by kind;
    (d) abnormal segments on a timeline per log (the first ``max_logs`` logs).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from mimic_viz.excerpt import load_catalog

    out = Path(out_path)
    if out.suffix.lower() not in (".png", ".pdf", ".svg"):
        raise ConfigError(f"{out}: the plot must be .png, .pdf or .svg")
    df = load_catalog(catalog_df)
    if not len(df):
        raise ConfigError("the catalog is empty: nothing to plot")
    keep = df["keep"].fill_null(True).to_numpy().astype(bool)
    abnormal = _Abnormal.of(df)
    with plt.rc_context(style.MATPLOTLIB_RC):
        fig, axes = plt.subplots(2, 2, figsize=(9.0, 6.2))
        (a, b), (c, d) = axes
        _classes_panel(a, df, keep)
        _speed_panel(b, df, keep)
        _abnormal_panel(c, abnormal, len(df))
        _timeline_panel(d, df, abnormal, max_logs)
        for ax in (a, b, c, d):
            ax.spines[["top", "right"]].set_visible(False)
        fig.suptitle(
            f"Curation: {len(df)} samples from {df['log'].n_unique()} log(s), {_log_minutes(df):.1f} min; "
            f"{int(keep.sum())} kept",
            x=0.01,
            ha="left",
            fontsize=10,
        )
        fig.tight_layout()
        save_figure(fig, out)
    return out


@dataclass
class _Abnormal:
    """Per sample: flagged abnormal (the flag or a kind), and its kind ("unspecified" when none);
    ``kinds``: the kinds flagged, sorted."""

    flagged: np.ndarray  # (N,) bool
    kind: list[str]
    kinds: list[str]

    @classmethod
    def of(cls, df) -> _Abnormal:
        kinds = df["abnormal_kind"].cast(pl.Utf8)
        flagged = df["abnormal"].fill_null(False).to_numpy().astype(bool) | kinds.is_not_null().to_numpy()
        kind = [k if k else "unspecified" for k in kinds.to_list()]
        return cls(flagged, kind, sorted({k for k, f in zip(kind, flagged) if f}))


def _classes_panel(ax, df, keep: np.ndarray) -> None:
    """(a) samples per behaviour class, all beside kept (balanced), counts on the bars."""
    beh = df["behavior"].fill_null("unknown").cast(pl.Utf8)
    present = set(beh.to_list())
    names = [n for n in BEHAVIORS if n in present] + sorted(present - set(BEHAVIORS))
    before = np.array([(beh == n).sum() for n in names], float)
    after = np.array([((beh == n).to_numpy() & keep).sum() for n in names], float)
    x = np.arange(len(names))
    colors = [label_color(BEHAVIOR_COLORS, n).hex for n in names]
    ax.bar(x - 0.2, before, 0.4, color=colors, alpha=0.35, label="all samples", edgecolor="none")
    ax.bar(x + 0.2, after, 0.4, color=colors, label="kept (balanced)", edgecolor="none")
    for xi, (b0, b1) in enumerate(zip(before, after)):
        ax.text(xi - 0.2, b0, f"{int(b0)}", ha="center", va="bottom", fontsize=7, color=style.MUTED_TEXT.hex)
        ax.text(xi + 0.2, b1, f"{int(b1)}", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(x, [n.replace("_", " ") for n in names])
    ax.set_ylabel("samples (5 Hz)")
    ax.set_title("(a) behaviour classes before and after balancing", loc="left")
    ax.legend(frameon=False, fontsize=7)


def _speed_panel(ax, df, keep: np.ndarray) -> None:
    """(b) histogram of forward speed, all and kept; a note when the catalog has no ``v``."""
    ax.set_title("(b) speed distribution", loc="left")
    if "v" not in df.columns:
        ax.text(0.5, 0.5, "no speed column (v) in the catalog", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return
    v = df["v"].cast(pl.Float64).to_numpy()
    ok = np.isfinite(v)
    lo = min(-2.5, np.nanmin(v[ok]) if ok.any() else 0)
    hi = max(2.5, np.nanmax(v[ok]) if ok.any() else 1)
    bins = np.linspace(lo, hi, 46)
    ax.hist(v[ok], bins=bins, color=style.ALL_SAMPLES.hex, label="all")
    ax.hist(v[ok & keep], bins=bins, color=style.KEPT_SAMPLES.hex, alpha=0.85, label="kept")
    ax.axvline(0, color=style.BLACK.hex, lw=PANEL.stats_zero_line)
    ax.set_xlabel("forward speed (m/s)")
    ax.set_ylabel("samples")
    ax.legend(frameon=False, fontsize=7)


def _abnormal_panel(ax, abnormal: _Abnormal, n_samples: int) -> None:
    """(c) abnormal samples per kind, with their share of all samples."""
    ax.set_title("(c) abnormal samples by kind", loc="left")
    kinds = abnormal.kinds
    if not kinds:
        ax.text(0.5, 0.5, "no abnormal samples", ha="center", va="center", transform=ax.transAxes)
        ax.set_axis_off()
        return
    counts = [sum(1 for k, f in zip(abnormal.kind, abnormal.flagged) if f and k == u) for u in kinds]
    y = np.arange(len(kinds))
    ax.set_ylim(-0.8, max(2, len(kinds)) - 0.2)
    ax.barh(y, counts, height=0.55, color=[label_color(ABNORMAL_COLORS, u).hex for u in kinds])
    ax.set_yticks(y, [u.replace("_", " ") for u in kinds])
    for yi, n in zip(y, counts):
        ax.text(n, yi, f" {n} ({100 * n / n_samples:.1f}%)", va="center", fontsize=7)
    ax.set_xlim(0, max(counts) * 1.35)
    ax.set_xlabel("samples")


def flagged_runs(flagged: np.ndarray, kind: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) sample indices of each run of consecutive flagged samples of one kind."""
    runs, i = [], 0
    while i < len(flagged):
        if not flagged[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(flagged) and flagged[j + 1] and kind[j + 1] == kind[i]:
            j += 1
        runs.append((i, j))
        i = j + 1
    return runs


def _timeline_panel(ax, df, abnormal: _Abnormal, max_logs: int) -> None:
    """(d) one lane per log (time from its first sample), abnormal runs coloured by kind; a legend
    of the kinds that have a colour of their own."""
    from matplotlib.lines import Line2D

    logs = df["log"].unique(maintain_order=True).to_list()[:max_logs]
    t = df["t_ns"].to_numpy()
    log_of = np.array(df["log"].to_list(), dtype=object)
    kind = np.array(abnormal.kind, dtype=object)
    for row, name in enumerate(logs):
        m = log_of == name
        secs = (t[m] - t[m].min()) / 1e9
        order = np.argsort(secs)
        secs, flagged, kk = secs[order], abnormal.flagged[m][order], kind[m][order]
        ax.plot(
            [secs[0], secs[-1]], [row, row], color=style.LANE_BACKGROUND.hex, lw=PANEL.stats_lane, solid_capstyle="butt"
        )
        dt = np.median(np.diff(secs)) if len(secs) > 1 else 0.2
        for i, j in flagged_runs(flagged, kk):
            color = label_color(ABNORMAL_COLORS, kk[i]).hex
            ax.plot([secs[i], secs[j] + dt], [row, row], lw=PANEL.stats_lane, solid_capstyle="butt", color=color)
    ax.set_yticks(range(len(logs)), [Path(str(n)).stem for n in logs], fontsize=7)
    ax.set_ylim(max(2, len(logs)) - 0.5, -0.5)
    ax.set_xlabel("time in log (s)")
    ax.set_title("(d) abnormal segments", loc="left")
    shown = [u for u in abnormal.kinds if u in ABNORMAL_COLORS or u == "unspecified"]
    if shown:
        handles = [
            Line2D([], [], color=label_color(ABNORMAL_COLORS, u).hex, lw=PANEL.stats_legend, label=u.replace("_", " "))
            for u in shown
        ]
        ax.legend(
            handles=handles, frameon=False, fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=len(shown)
        )


def _log_minutes(df) -> float:
    """The catalog's logs' spans (first to last sample), summed, in minutes."""
    return 60.0 * sum(
        (tt.max() - tt.min()) / 3.6e12 for tt in (df.filter(pl.col("log") == n)["t_ns"] for n in df["log"].unique())
    )
