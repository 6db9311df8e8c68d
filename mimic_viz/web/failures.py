"""The failure browser: the policy's samples sorted by any error, filtered, one click from their frame.

:class:`FailureTable` is the table logic (no viser): the per-sample errors
(``--per-sample``, else computed from ``--predictions``), sorted by one of
:data:`~mimic_core.eval.per_sample.RANKABLE_METRICS` (worst first, or best
first), filtered by behaviour class, subset and split, each row placed in
the served folder's log of its name (or marked not served).
:class:`FailureBrowser` shows a page of rows as buttons; a click opens the
row's log at its frame (:meth:`~mimic_viz.web.session.ClientSession.jump_to`), in the
session of the browser that clicked.
"""

from __future__ import annotations

from pathlib import Path, PurePosixPath

import polars as pl

from mimic_core.eval.contract import ContractError
from mimic_core.eval.per_sample import RANKABLE_METRICS, rank_samples
from mimic_core.io.discover import naming_log
from mimic_viz.web.callbacks import when_open
from mimic_viz.web.pages import PAGE_ROWS, RowPages

#: the filter value that keeps every row
ALL = "all"
FILTER_COLUMNS = ("behavior", "subset", "split")


class FailureTable:
    """The per-sample errors (polars, :data:`~mimic_core.eval.metrics.PER_SAMPLE_COLUMNS`) over a served folder.

    ``served``: the served logs (paths relative to ``folder``, the served folder); a row's
    ``served_log`` is the one its ``log`` (a key, :mod:`mimic_core.io.discover`) names: the log whose
    path ends with the key, or, for an older file's bare name, the first of that file name or stem
    (None when the folder has no such log).
    """

    def __init__(self, errors, served: list[str], folder: str | Path | None = None):
        base = Path(folder).resolve() if folder is not None else Path("/")
        where = {rel: base / rel for rel in served}
        placed_by_key: dict[str, str | None] = {}
        for key in errors["log"].unique().to_list():
            hits = [rel for rel in served if naming_log([str(key)], where[rel])[0]]
            placed_by_key[key] = hits[0] if hits else None
        placed = [placed_by_key[k] for k in errors["log"].to_list()]
        self.table = errors.with_columns(pl.Series("served_log", placed, dtype=pl.String))

    def options(self, column: str) -> list[str]:
        """The filter choices of ``column``: :data:`ALL` and its values, sorted (nulls left out)."""
        values = self.table[column].drop_nulls().unique().sort().to_list()
        return [ALL] + [str(v) for v in values]

    def select(self, metric: str = "minFDE_1s", worst_first: bool = True, **filters: str):
        """The rows with ``metric``, filtered (``behavior=``, ``subset=``, ``split=``; :data:`ALL` keeps
        all), sorted by it (worst = largest first), with ``rank`` 1.. in that order."""
        df = self.table
        for column, value in filters.items():
            if column not in FILTER_COLUMNS:
                raise ContractError("filter", f"unknown column {column!r} (filters: {', '.join(FILTER_COLUMNS)})")
            if value not in (None, ALL):
                df = df.filter(pl.col(column) == value)
        return rank_samples(df, metric, worst_first=worst_first)


def row_label(row: dict, metric: str) -> str:
    """A row's button text: rank, log, time, the metric."""
    name = str(PurePosixPath(str(row["log"]).replace("\\", "/")).with_suffix(""))  # the key: robots apart
    where = f"frame {row['frame']}" if row.get("frame") is not None else f"{int(row['t_ns'])} ns"
    return f"#{row['rank']}  {name} · {where} · {metric} {row[metric]:.2f} m"


class FailureBrowser(RowPages):
    """The "Failures" folder of the control panel (see the module docstring)."""

    def __init__(self, app):
        self.app = app
        self.table = FailureTable(app.policy.errors, app.root.logs, app.root.folder)
        gui = app.server.gui
        with gui.add_folder("Failures", order=2, expand_by_default=False):
            self.metric = gui.add_dropdown("Sort by", RANKABLE_METRICS, initial_value="minFDE_1s")
            self.order = gui.add_dropdown("Order", ("worst first", "best first"))
            self.filters = {c: gui.add_dropdown(c.capitalize(), self.table.options(c)) for c in FILTER_COLUMNS}
            self.add_rows(gui)
        for handle in (self.metric, self.order, *self.filters.values()):
            handle.on_update(when_open(lambda _e: self.refresh(reset_page=True)))
        self.refresh(reset_page=True)

    def current(self):
        """The selected rows for the controls' values (a polars frame)."""
        return self.table.select(
            self.metric.value, self.order.value == "worst first", **{c: h.value for c, h in self.filters.items()}
        )

    def label(self, row: dict) -> str:
        return row_label(row, self.metric.value)

    def opens_at(self, row: dict) -> str:
        return "at this sample"

    def summary_text(self, df, shown: str, pages: int) -> str:
        return (
            f"{df.height} of {self.table.table.height} samples match · showing {shown} · page {self.page + 1} / {pages}"
        )

    def target(self, row: dict) -> tuple[int, int | None]:
        return int(row["t_ns"]), None if row.get("frame") is None else int(row["frame"])


__all__ = ["ALL", "FILTER_COLUMNS", "PAGE_ROWS", "FailureBrowser", "FailureTable", "row_label"]
