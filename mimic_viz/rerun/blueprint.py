"""The one blueprint: the views the recording's layers name, laid out for debugging a log.

Which views there are, and where each goes, is declared with the layers
(:class:`~.registry.View` in :mod:`.registry`); this module only turns them
into Rerun containers. Left column: the fisheye image with the projected
future (and goal), under it depth and semantics, then the expansion's views.
Right: the 3-D world following the robot, the time series (motion; GPS vs
odometry), the label lanes (curated beside truth) and the label text log, the
map. A view appears only when one of its layers is in the recording.
"""

from __future__ import annotations

from itertools import groupby

import rerun.blueprint as rrb

from mimic_viz import style
from mimic_viz.rerun import entities
from mimic_viz.rerun.registry import COLUMNS, View, views_of
from mimic_viz.rerun.timeline import FRAME_TIMELINE

#: Relative widths of the columns, and heights of a column's rows: the first row shown gets the lead share.
COLUMN_SHARES = {"left": 5, "right": 4}
FIRST_ROW_SHARES = {"left": 3, "right": 4}
ROW_SHARE = 2

#: The 3-D view's eye, relative to the robot it follows (metres, ENU).
EYE_POSITION = [-6.0, 0.0, 9.0]
EYE_TARGET = [4.0, 0.0, 0.0]

#: Rerun's view class for each :data:`~.registry.VIEW_KINDS` entry.
VIEW_CLASSES = {
    "2d": rrb.Spatial2DView,
    "3d": rrb.Spatial3DView,
    "time_series": rrb.TimeSeriesView,
    "state_timeline": rrb.StateTimelineView,
    "text_log": rrb.TextLogView,
    "map": rrb.MapView,
}


def make_view(view: View):
    """The Rerun view of one :class:`~.registry.View`; 3-D views follow the robot."""
    kwargs = {"name": view.title, "origin": view.origin}
    if view.contents is not None:
        kwargs["contents"] = list(view.contents)
    if view.kind == "3d":
        kwargs["eye_controls"] = rrb.EyeControls3D(tracking_entity=f"/{entities.EGO}", position=EYE_POSITION,
                                                   look_target=EYE_TARGET, eye_up=[0.0, 0.0, 1.0])
        kwargs["background"] = rrb.Background(color=style.VIEWER_BACKGROUND.rgb)
    return VIEW_CLASSES[view.kind](**kwargs)


def _row(views: list[View]):
    shown = [make_view(v) for v in sorted(views, key=lambda v: v.position)]
    if any(v.tabs for v in views):
        return rrb.Tabs(*shown)
    return rrb.Horizontal(*shown) if len(shown) > 1 else shown[0]


def make_blueprint(layers) -> rrb.Blueprint:
    """The blueprint for a recording holding ``layers`` (names from :data:`~.registry.LAYERS`)."""
    views = views_of(layers)
    cols, shares = [], []
    for column in COLUMNS:
        in_column = sorted((v for v in views if v.column == column), key=lambda v: v.row)
        rows = [_row(list(group)) for _, group in groupby(in_column, key=lambda v: v.row)]
        if not rows:
            continue
        row_shares = [FIRST_ROW_SHARES[column]] + [ROW_SHARE] * (len(rows) - 1)
        cols.append(rrb.Vertical(*rows, row_shares=row_shares) if len(rows) > 1 else rows[0])
        shares.append(COLUMN_SHARES[column])
    if not cols:
        cols = [rrb.TextLogView(name="Empty", origin="/")]
    root = rrb.Horizontal(*cols, column_shares=shares) if len(cols) > 1 else cols[0]
    return rrb.Blueprint(root, rrb.TimePanel(timeline=FRAME_TIMELINE), collapse_panels=False)
