"""The hit browser: a fleet query's events listed, one click from their peak frame (``mimic serve FLEET --query``).

:func:`fleet_hits` runs the query over the index (:func:`~mimic_core.fleet.query.query_events`) and places
each event's log in the served folder (``served_log``: its path relative to the folder, None when the log is
not under it). :class:`HitTable` orders them (by log and time, or longest first); :class:`HitBrowser`
shows a page of them as buttons in the control panel, the same way as the failure browser
(:mod:`mimic_viz.web.failures`); a click opens the hit's log at its peak frame, in the session of the
browser that clicked. A "Tag" dropdown keeps the hits during which a tag was also true (``night`` among the
hits of ``pedestrian_close``), each tag offered with its number of hits.
"""

from __future__ import annotations

import html
import os
from collections import Counter
from pathlib import Path, PurePosixPath

import polars as pl

from mimic_core.errors import ConfigError
from mimic_core.fleet.query import event_tags, log_first_frames, log_paths, open_frames, query_events
from mimic_viz.web.callbacks import when_open
from mimic_viz.web.pages import PAGE_ROWS, RowPages

ORDERS = ("by log and time", "longest first")
#: the Tag dropdown's first entry: no filter
EVERY_HIT = "every hit"


class FleetHits:
    """A query's events over a fleet index and where their logs are: ``folder`` (the folder to serve: the
    one ``--logs`` names, else the one most of the hits' logs were indexed under), ``events`` (with
    ``served_log``, ``peak_s``, seconds from the log's first indexed frame, and ``tags``, those true on
    one of the event's frames)."""

    def __init__(self, fleet_dir: str | os.PathLike, query: str, logs: list[str | os.PathLike] | None = None):
        self.fleet_dir = Path(fleet_dir)
        self.query = query
        ev = query_events(fleet_dir, query)
        keys = ev["log"].unique().to_list()
        paths = log_paths(fleet_dir, keys, logs)
        if logs:
            folder = Path(logs[0]).resolve()
        else:
            roots = open_frames(fleet_dir).filter(pl.col("log").is_in(keys)).select("log", "log_root").unique()
            root_of = dict(roots.collect().iter_rows())
            counts = Counter(root_of[k] for k in ev["log"].to_list() if k in paths and k in root_of)
            if not counts:
                raise ConfigError(
                    f"{fleet_dir}: none of the {len(keys)} log(s) of the query's hits is where it was indexed "
                    "(--logs DIR names where they are now)"
                    if keys
                    else f"{fleet_dir}: the query {query!r} has no hits"
                )
            folder = Path(counts.most_common(1)[0][0]).resolve()
        served = {}
        for k, p in paths.items():
            try:
                served[k] = Path(p).resolve().relative_to(folder).as_posix()
            except ValueError:
                continue
        starts = log_first_frames(open_frames(fleet_dir), keys)
        self.folder = folder
        self.events = ev.with_columns(
            pl.col("log").replace_strict(served, default=None, return_dtype=pl.String).alias("served_log"),
            ((pl.col("peak_ns") - pl.col("log").replace_strict(starts, default=None)) / 1e9).alias("peak_s"),
            event_tags(fleet_dir, ev),
        )

    @property
    def initial(self) -> str | None:
        """The first served hit's log (relative to the folder): what the UI opens first."""
        served = self.events["served_log"].drop_nulls()
        return served[0] if len(served) else None


class HitTable:
    """The events of a :class:`FleetHits`, in one of :data:`ORDERS`, numbered 1.. in that order; with a
    tag, only the events during which it was true (numbered among themselves)."""

    def __init__(self, events: pl.DataFrame):
        self.table = events

    def tag_counts(self) -> dict[str, int]:
        """Tag -> number of events during which it was true, for the tags of at least one (index order)."""
        if "tags" not in self.table.columns:
            return {}
        counts = Counter(t for tags in self.table["tags"].to_list() for t in tags or [])
        order = list(dict.fromkeys(t for tags in self.table["tags"].to_list() for t in tags or []))
        return {t: counts[t] for t in sorted(order, key=order.index)}

    def select(self, order: str = ORDERS[0], tag: str | None = None) -> pl.DataFrame:
        if order not in ORDERS:
            raise ConfigError(f"unknown order {order!r} (orders: {', '.join(ORDERS)})")
        df = self.table
        if tag is not None:
            if tag not in self.tag_counts():
                raise ConfigError(f"no hit has the tag {tag!r} (tags of hits: {', '.join(self.tag_counts())})")
            df = df.filter(pl.col("tags").list.contains(tag))
        df = (
            df.sort("log", "start_ns")
            if order == ORDERS[0]
            else df.sort("duration_s", descending=True, maintain_order=True)
        )
        return df.with_row_index("rank", offset=1)


def tag_choice(tag: str, n: int) -> str:
    """A Tag dropdown entry: the tag and its number of hits (``night (3)``)."""
    return f"{tag} ({n})"


def hit_label(row: dict) -> str:
    """A hit's button text: number, log, peak time and frame, duration."""
    name = str(PurePosixPath(str(row["log"]).replace("\\", "/")).with_suffix(""))  # the key: robots apart
    at = "" if row.get("peak_s") is None else f" at {row['peak_s']:.1f} s"
    return f"#{row['rank']}  {name}{at} · frame {row['peak_frame']} · {row['duration_s']:.1f} s"


class HitBrowser(RowPages):
    """The "Hits" folder of the control panel (see the module docstring)."""

    def __init__(self, app, hits: FleetHits):
        self.app = app
        self.hits = hits
        self.table = HitTable(hits.events)
        gui = app.server.gui
        with gui.add_folder("Hits", order=1, expand_by_default=True):
            self.title = gui.add_html(
                f'<div style="font-size:0.85em">query <code>{html.escape(hits.query)}</code></div>'
            )
            self.order = gui.add_dropdown("Order", ORDERS)
            self.choices = {tag_choice(t, n): t for t, n in self.table.tag_counts().items()}
            self.tag = gui.add_dropdown("Tag", (EVERY_HIT, *self.choices))
            self.add_rows(gui)
        self.order.on_update(when_open(lambda _e: self.refresh(reset_page=True)))
        self.tag.on_update(when_open(lambda _e: self.refresh(reset_page=True)))
        self.refresh(reset_page=True)

    def current(self):
        return self.table.select(self.order.value, self.choices.get(self.tag.value))

    def label(self, row: dict) -> str:
        return hit_label(row)

    def opens_at(self, row: dict) -> str:
        return "at its peak"

    def summary_text(self, df, shown: str, pages: int) -> str:
        not_served = int(df["served_log"].is_null().sum())
        more = f" · {not_served} not under the served folder" if not_served else ""
        during = self.choices.get(self.tag.value)
        of = f" during {during} (of {self.table.table.height})" if during else ""
        return f"{df.height} hits{of} · showing {shown} · page {self.page + 1} / {pages}{more}"

    def target(self, row: dict) -> tuple[int, int | None]:
        return int(row["peak_ns"]), int(row["peak_frame"])


__all__ = ["EVERY_HIT", "ORDERS", "PAGE_ROWS", "FleetHits", "HitBrowser", "HitTable", "hit_label", "tag_choice"]
