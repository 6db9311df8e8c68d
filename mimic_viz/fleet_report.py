"""``mimic report``: one self-contained HTML page about a fleet index (and a policy's errors over it).

The page opens from disk with no network: plotly.js is embedded once, in the
first figure, and the other figures use it. What it shows (the tables of
:mod:`mimic_core.fleet.summary` and :mod:`mimic_core.fleet.query`):

- the fleet's logs, hours and km; hours and km per tag, split by lighting;
- the tags' co-occurrence (hours of frames that carry both);
- the distributions of speed and curvature (hours per bin);
- the catalog's abnormal segments (when the index has catalog columns);
- with a per-sample errors file: the error and failure rate per tag, and per
  tag its worst samples, each with the ``mimic view`` command that opens it;
- with ``closed_loop``, over an index of saved closed-loop drives: the failure
  rate per tag and the failures at each tag
  (:func:`~mimic_core.fleet.closed_loop.failures_by_tag`), and the failed drives,
  each with the command that opens its failure.
"""

from __future__ import annotations

import html
import os
import shlex
from datetime import UTC, datetime
from pathlib import Path

import polars as pl

from mimic_core.fleet import query as q
from mimic_core.fleet import summary as s
from mimic_core.fleet.closed_loop import AT_WINDOW_S, failures_by_tag
from mimic_core.io.atomic import atomic_write_text
from mimic_viz import style

#: seconds of log either side of a hit in the commands the page lists
VIEW_WINDOW_S = 4.0
#: worst samples listed per tag
WORST_PER_TAG = 5


def view_command(path: str | os.PathLike, at_s: float, window_s: float = VIEW_WINDOW_S) -> str:
    """The ``mimic view`` command that opens the log at ``path`` ``window_s`` either side of ``at_s``
    (seconds from the log's start)."""
    start = max(0.0, at_s - window_s)
    return f"mimic view {shlex.quote(str(path))} --start {start:.1f} --end {at_s + window_s:.1f} --spawn"


def _table(df: pl.DataFrame, formats: dict[str, str] | None = None, code: tuple[str, ...] = ()) -> str:
    formats = formats or {}
    head = "".join(f"<th>{html.escape(c)}</th>" for c in df.columns)
    body = []
    for r in df.iter_rows(named=True):
        cells = []
        for c, v in r.items():
            if v is None:
                text = "-"
            elif c in formats and isinstance(v, (int, float)):
                text = format(v, formats[c])
            else:
                text = str(v)
            cell = f"<code>{html.escape(text)}</code>" if c in code else html.escape(text)
            num = isinstance(v, (int, float)) and not isinstance(v, bool)
            cells.append(f"<td class='num'>{cell}</td>" if num else f"<td>{cell}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


class _Figures:
    """Figures as HTML divs; the first one carries plotly.js."""

    def __init__(self):
        self.count = 0

    def div(self, fig) -> str:
        import plotly.io as pio

        fig.update_layout(template="plotly_white", margin={"l": 60, "r": 20, "t": 50, "b": 60}, height=380)
        out = pio.to_html(
            fig,
            full_html=False,
            include_plotlyjs=self.count == 0,
            config={"displaylogo": False, "responsive": True},
            div_id=f"fig{self.count}",
        )
        self.count += 1
        return f'<div class="fig">{out}</div>'


def _amount_bars(figs: _Figures, amounts: pl.DataFrame, value: str, unit: str) -> str:
    import plotly.graph_objects as go

    fig = go.Figure()
    tags = amounts.filter(pl.col("tag") != "(all)")["tag"].unique().sort().to_list()
    order = ["(all)", *tags]
    for light, color in style.LIGHTING_COLORS.items():
        part = amounts.filter(pl.col("lighting") == light)
        if part.is_empty():
            continue
        got = dict(zip(part["tag"].to_list(), part[value].to_list()))
        fig.add_bar(name=light, x=order, y=[got.get(t, 0.0) for t in order], marker_color=color.hex)
    fig.update_layout(barmode="stack", title=f"{unit} per tag and lighting", yaxis_title=unit, legend_title="lighting")
    return figs.div(fig)


def _heatmap(figs: _Figures, tags: list[str], m: list[list[float]]) -> str:
    import plotly.graph_objects as go

    fig = go.Figure(
        go.Heatmap(
            z=m,
            x=tags,
            y=tags,
            colorscale="Blues",
            text=[[f"{v:.3g}" for v in row] for row in m],
            texttemplate="%{text}",
            colorbar={"title": "hours"},
        )
    )
    fig.update_layout(title="Tag co-occurrence: hours of frames carrying both", height=max(380, 40 * len(tags) + 160))
    return figs.div(fig)


def _hist(figs: _Figures, h: pl.DataFrame, title: str, unit: str) -> str:
    import plotly.graph_objects as go

    mid = ((h["left"] + h["right"]) / 2).to_list()
    fig = go.Figure(
        go.Bar(x=mid, y=h["hours"].to_list(), marker_color=style.ODOMETRY.hex, width=(h["right"] - h["left"]).to_list())
    )
    fig.update_layout(title=title, xaxis_title=unit, yaxis_title="hours", bargap=0.02)
    return figs.div(fig)


def _errors_fig(figs: _Figures, table: pl.DataFrame, metric: str, fail_above: float) -> str:
    from plotly.subplots import make_subplots

    t = table.filter(pl.col("samples") > 0)
    fig = make_subplots(specs=[[{"secondary_y": True}]])
    fig.add_bar(x=t["tag"].to_list(), y=t["mean"].to_list(), name=f"mean {metric} (m)", marker_color=style.GPS.hex)
    fig.add_scatter(
        x=t["tag"].to_list(),
        y=[100 * v for v in t["failure_rate"].to_list()],
        name=f"failure rate (% above {fail_above:g} m)",
        mode="markers+lines",
        marker={"size": 10, "color": style.FAILURE_RATE.hex},
        secondary_y=True,
    )
    fig.update_layout(title=f"{metric} and failure rate per tag")
    fig.update_yaxes(title_text=f"{metric} (m)", secondary_y=False)
    fig.update_yaxes(title_text="failure rate (%)", secondary_y=True, rangemode="tozero")
    return figs.div(fig)


def _failures_fig(figs: _Figures, table: pl.DataFrame) -> str:
    from plotly.subplots import make_subplots

    t = table.filter(pl.col("drives") > 0)
    fig = make_subplots(specs=[[{"secondary_y": True}]])
    fig.add_bar(
        x=t["tag"].to_list(), y=t["drives"].to_list(), name="drives that met the tag", marker_color=style.GPS.hex
    )
    for col, name, dash in (("failure_rate", "failure rate (%)", None), ("at_rate", "failed at the tag (%)", "dot")):
        fig.add_scatter(
            x=t["tag"].to_list(),
            y=[100 * v for v in t[col].to_list()],
            name=name,
            mode="markers+lines",
            marker={"size": 10, "color": style.FAILURE_RATE.hex},
            line={"dash": dash},
            secondary_y=True,
        )
    fig.update_layout(title="Closed-loop failure rate per tag")
    fig.update_yaxes(title_text="drives", secondary_y=False)
    fig.update_yaxes(title_text="failure rate (%)", secondary_y=True, rangemode="tozero")
    return figs.div(fig)


CSS = """
body { font-family: system-ui, sans-serif; margin: 24px auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { margin-top: 1.6em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.85em; margin: 8px 0; }
th, td { border: 1px solid #ddd; padding: 3px 8px; text-align: left; }
th { background: #f4f4f4; } td.num { text-align: right; }
code { font-size: 0.95em; white-space: nowrap; } .note { color: #666; font-size: 0.85em; }
.fig { margin: 12px 0; }
"""


def build_report(
    fleet_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    per_sample: str | os.PathLike | None = None,
    metric: str = "minADE_1s",
    fail_above: float = 1.0,
    logs: list[str | os.PathLike] | None = None,
    closed_loop: bool = False,
    at_window_s: float = AT_WINDOW_S,
) -> dict:
    """Write the report of the index at ``fleet_dir`` (with the errors ``per_sample``; with ``closed_loop`` the
    drives' failures per tag, a failure at a tag up to ``at_window_s`` after it) to ``out``; returns what it
    holds (``figures``, ``tags``, totals)."""
    frames = q.open_frames(fleet_dir)
    schema = frames.collect_schema()
    tags = q.tag_names(schema)
    totals = s.fleet_totals(frames)
    figs = _Figures()
    parts: list[str] = []
    parts.append(
        f"<h1>Fleet report: {html.escape(str(fleet_dir))}</h1>"
        f"<p>{totals['logs']} logs, {totals['frames']:,} frames, {totals['hours']:.2f} hours, {totals['km']:.2f} km; "
        f"{len(tags)} tags: {html.escape(', '.join(tags) or 'none')}.</p>"
        f"<p class='note'>Written {datetime.now(UTC):%Y-%m-%d %H:%M} UTC. Lighting: night where the night tag "
        f"holds, dusk where the sky's mean luma (the image's top quarter) is below {s.DUSK_SKY_BRIGHTNESS:g} "
        f"(the whole image's below {s.DUSK_BRIGHTNESS:g} in an index without it), else day.</p>"
    )
    amounts = s.amounts_by_tag(frames)
    parts.append("<h2>How much of each scenario</h2>")
    parts.append(_amount_bars(figs, amounts, "hours", "hours"))
    parts.append(_amount_bars(figs, amounts, "km", "km"))
    wide = (
        amounts.pivot(on="lighting", index="tag", values="hours", aggregate_function="sum")
        .fill_null(0.0)
        .join(amounts.group_by("tag").agg(pl.col("hours").sum(), pl.col("km").sum()), on="tag")
        .sort("hours", descending=True)
    )
    parts.append(_table(wide, {c: ".3f" for c in wide.columns if c != "tag"}))
    if tags:
        names, m = s.cooccurrence(frames)
        parts.append("<h2>Which scenarios come together</h2>")
        parts.append(_heatmap(figs, names, m))
    parts.append("<h2>Speed and curvature</h2>")
    parts.append(_hist(figs, s.histogram(frames, "speed"), "Speed (hours per bin)", "speed (m/s)"))
    parts.append(
        _hist(figs, s.histogram(frames, "curvature", clip=(-2.0, 2.0)), "Curvature (hours per bin)", "curvature (1/m)")
    )
    parts.append("<h2>Abnormal segments</h2>")
    has_catalog = frames.select(pl.col("abnormal").is_not_null().any()).collect().item()
    starts_needed: set[str] = set()
    ab = s.abnormal_segments(frames) if has_catalog else None
    if ab is None:
        parts.append("<p class='note'>The index has no catalog columns (mimic index --catalog adds them).</p>")
    elif ab.is_empty():
        parts.append("<p>No abnormal segments.</p>")
    else:
        starts_needed |= set(ab["log"].to_list())
    worst_rows = None
    per_tag = None
    if per_sample is not None:
        from mimic_core.eval.per_sample import read_per_sample

        errors = read_per_sample(per_sample)
        per_tag, placed, info = q.errors_by_tag(fleet_dir, errors, metric=metric, fail_above=fail_above, frames=frames)
        worst = [
            q.worst_hits(placed, metric, tag=t, top=WORST_PER_TAG).with_columns(pl.lit(t).alias("tag")) for t in tags
        ]
        worst_rows = pl.concat(worst) if worst else None
        if worst_rows is not None:
            starts_needed |= set(worst_rows["log"].to_list())
    cl = failures_by_tag(fleet_dir, window_s=at_window_s, frames=frames) if closed_loop else None
    if cl is not None:
        starts_needed |= set(cl[1].filter(pl.col("failed"))["log"].to_list())
    starts = q.log_first_frames(frames, sorted(starts_needed))
    paths = q.log_paths(fleet_dir, sorted(starts_needed), logs)

    def command(log: str, t_ns: int) -> str:
        if log not in paths:
            return f"(log {log} not found; --logs DIR)"
        return view_command(paths[log], (t_ns - starts.get(log, t_ns)) / 1e9)

    if ab is not None and not ab.is_empty():
        shown = ab.select(
            pl.col("name").alias("kind"),
            "log",
            ((pl.col("start_ns") - pl.col("log").replace_strict(starts, default=None)) / 1e9).alias("start s"),
            pl.col("duration_s").alias("duration s"),
            pl.struct("log", "peak_ns")
            .map_elements(lambda r: command(r["log"], r["peak_ns"]), return_dtype=pl.String)
            .alias("open"),
        )
        parts.append(_table(shown, {"start s": ".1f", "duration s": ".1f"}, code=("open",)))
    if per_tag is not None:
        parts.append(f"<h2>The policy's {html.escape(metric)} per tag</h2>")
        parts.append(
            f"<p class='note'>{html.escape(str(per_sample))}: {info['placed']} of {info['samples']} samples placed "
            f"on an indexed frame (nearest in time); failure: {html.escape(metric)} above {fail_above:g} m. A sample "
            "counts for every tag of its frame. Fleet hours and km: how much of the tag there is to learn from.</p>"
        )
        parts.append(_errors_fig(figs, per_tag, metric, fail_above))
        parts.append(
            _table(
                per_tag,
                {
                    "mean": ".3f",
                    "median": ".3f",
                    "p90": ".3f",
                    "failure_rate": ".1%",
                    "fleet_hours": ".3f",
                    "fleet_km": ".3f",
                },
            )
        )
        if worst_rows is not None and worst_rows.height:
            parts.append(f"<h3>Worst samples per tag (the {WORST_PER_TAG} largest {html.escape(metric)})</h3>")
            shown = worst_rows.select(
                "tag",
                "log",
                ((pl.col("frame_t_ns") - pl.col("log").replace_strict(starts, default=None)) / 1e9).alias("time s"),
                "frame",
                pl.col(metric),
                pl.struct("log", "frame_t_ns")
                .map_elements(lambda r: command(r["log"], r["frame_t_ns"]), return_dtype=pl.String)
                .alias("open"),
            )
            parts.append(_table(shown, {"time s": ".1f", metric: ".3f"}, code=("open",)))
    if cl is not None:
        cl_table, drives, cl_info = cl
        parts.append("<h2>Closed-loop failures per tag</h2>")
        parts.append(
            f"<p class='note'>{cl_info['drives']} drives. A drive counts for every tag one of its frames carries; "
            "failed: its outcome is not reached; failed at the tag: it failed within one of the tag's events or up "
            f"to {at_window_s:g} s after it.</p>"
        )
        parts.append(_failures_fig(figs, cl_table))
        parts.append(_table(cl_table, {"failure_rate": ".1%", "at_rate": ".1%"}))
        failed = drives.filter(pl.col("failed"))
        if failed.height:
            parts.append("<h3>Failed drives</h3>")
            shown = failed.select(
                "log",
                "kind",
                pl.col("end_s").alias("failed at s"),
                pl.col("tags_at").list.join(", ").alias("at tags"),
                pl.struct("log", "end_ns")
                .map_elements(lambda r: command(r["log"], r["end_ns"]), return_dtype=pl.String)
                .alias("open"),
            )
            parts.append(_table(shown, {"failed at s": ".1f"}, code=("open",)))
    page = (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>Fleet report: {html.escape(Path(fleet_dir).name)}</title><style>{CSS}</style></head><body>"
        + "\n".join(parts)
        + "</body></html>"
    )
    atomic_write_text(out, page)
    return {"figures": figs.count, "tags": tags, **totals, "path": str(out)}


__all__ = ["VIEW_WINDOW_S", "build_report", "view_command"]
