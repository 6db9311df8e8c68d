"""A page of row buttons: the list the failure browser and the hit browser share.

:class:`RowPages` keeps a page of at most :data:`PAGE_ROWS` rows of a polars
frame as buttons in the control panel, with a previous / next pager and a
summary line; a row whose log is served (``served_log`` not null) is one click
from its frame, in the session of the browser that clicked. A browser gives
the rows (:meth:`RowPages.current`), a button's text and hint, the summary
and the moment a row opens at.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mimic_viz import style
from mimic_viz.web.callbacks import when_open

#: rows shown per page
PAGE_ROWS = 8
_PREVIOUS, _NEXT = "\u25c0 previous", "next \u25b6"


class RowPages:
    """The page, its buttons and pager (see the module docstring); call :meth:`add_rows` inside the browser's
    folder, after its own controls, then :meth:`refresh` on any change of them."""

    app: Any  # the web app: jump_to(log, t_ns, frame) opens a row in the session that clicked
    page: int = 0
    rows: list[dict]

    def add_rows(self, gui) -> None:
        """The summary, the row buttons and the pager (in the folder being built)."""
        self.page = 0
        self.rows = []
        self.summary = gui.add_html("")
        self.buttons = [gui.add_button("", visible=False) for _ in range(PAGE_ROWS)]
        self.pager = gui.add_button_group("Page", (_PREVIOUS, _NEXT))
        for b, button in enumerate(self.buttons):
            button.on_click(when_open(self._jump(b)))

        @self.pager.on_click
        @when_open
        def _(_event) -> None:
            self.page += -1 if self.pager.value == _PREVIOUS else 1
            self.refresh()

    # -- what a browser gives --------------------------------------------------------------------
    def current(self):
        """The rows for the controls' values, in order (a polars frame with ``served_log``)."""
        raise NotImplementedError

    def label(self, row: dict) -> str:
        raise NotImplementedError

    def opens_at(self, row: dict) -> str:
        """Where a served row opens, for its hint ("at this sample")."""
        raise NotImplementedError

    def summary_text(self, df, shown: str, pages: int) -> str:
        raise NotImplementedError

    def target(self, row: dict) -> tuple[int, int | None]:
        """(t_ns, camera frame number or None) a row opens at."""
        raise NotImplementedError

    # -- shared --------------------------------------------------------------------------------------
    def refresh(self, reset_page: bool = False) -> None:
        df = self.current()
        pages = max(1, -(-df.height // PAGE_ROWS))
        self.page = 0 if reset_page else int(np.clip(self.page, 0, pages - 1))
        start = self.page * PAGE_ROWS
        self.rows = df.slice(start, PAGE_ROWS).to_dicts()
        for button, row in zip(self.buttons, self.rows + [None] * PAGE_ROWS):
            if row is None:
                button.visible = False
                continue
            button.label = self.label(row)
            served = row["served_log"] is not None
            button.disabled = not served
            button.hint = (
                f"open {row['served_log']} {self.opens_at(row)}"
                if served
                else f"{row['log']} is not under the served folder"
            )
            button.visible = True
        shown = f"{start + 1}\u2013{start + len(self.rows)}" if self.rows else "none"
        self.summary.content = (
            f'<div style="font-size:0.85em;color:{style.INSET_TEXT.hex}">{self.summary_text(df, shown, pages)}</div>'
        )

    def _jump(self, b: int):
        def cb(_event) -> None:
            self.open_row(b)

        return cb

    def open_row(self, b: int) -> None:
        """Open row ``b`` of the current page where it opens."""
        row = self.rows[b]
        if row["served_log"] is None:
            return
        t_ns, frame = self.target(row)
        self.app.jump_to(row["served_log"], t_ns, frame)


__all__ = ["PAGE_ROWS", "RowPages"]
