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
from mimic_viz.rerun.registry import COLUMNS, View, camera_views, views_of
from mimic_viz.rerun.timeline import FRAME_TIMELINE

#: Relative widths of the columns, and heights of a column's rows: the first row shown gets the lead share.
COLUMN_SHARES = {"left": 5, "right": 4}
FIRST_ROW_SHARES = {"left": 3, "right": 4}
ROW_SHARE = 2

#: The 3-D view's eye looks along EYE_TARGET - EYE_POSITION (metres, ENU: from the west, down at ~42 degrees).
#: Rerun takes only this direction from them while it tracks an entity: each frame it puts the orbit centre on
#: the tracked entity's bounding box and the eye at the orbit radius set when tracking began (1.5 times that
#: box's bounding sphere). It tracks an entity that draws something (the ring of the pose layer, which sets the
#: radius); an entity holding only a transform has no box, and the eye then stays at these world coordinates.
EYE_POSITION = [-6.0, 0.0, 9.0]
EYE_TARGET = [4.0, 0.0, 0.0]
#: The layer whose entity the 3-D eye follows, and that entity.
TRACKED_LAYER = "pose"
TRACKED_ENTITY = f"/{entities.EGO_RING}"

#: Rerun's view class for each :data:`~.registry.VIEW_KINDS` entry.
VIEW_CLASSES = {
    "2d": rrb.Spatial2DView,
    "3d": rrb.Spatial3DView,
    "time_series": rrb.TimeSeriesView,
    "state_timeline": rrb.StateTimelineView,
    "text_log": rrb.TextLogView,
    "map": rrb.MapView,
}


def make_view(view: View, follow: bool = True):
    """The Rerun view of one :class:`~.registry.View`; 3-D views follow the robot when ``follow``
    (the recording holds :data:`TRACKED_LAYER`), else their eye is the view's own (``View.eye``) or frames
    the whole scene."""
    kwargs = {"name": view.title, "origin": view.origin}
    if view.contents is not None:
        kwargs["contents"] = list(view.contents)
    if view.kind == "3d":
        if follow and view.follow:
            kwargs["eye_controls"] = rrb.EyeControls3D(
                tracking_entity=TRACKED_ENTITY, position=EYE_POSITION, look_target=EYE_TARGET, eye_up=[0.0, 0.0, 1.0]
            )
        elif view.eye is not None:
            position, target = view.eye
            kwargs["eye_controls"] = rrb.EyeControls3D(
                position=list(position), look_target=list(target), eye_up=[0.0, 0.0, 1.0]
            )
        kwargs["background"] = rrb.Background(color=style.VIEWER_BACKGROUND.rgb)
    return VIEW_CLASSES[view.kind](**kwargs)


def _row(views: list[View], follow: bool):
    shown = [make_view(v, follow) for v in sorted(views, key=lambda v: v.position)]
    if any(v.tabs for v in views):
        return rrb.Tabs(*shown)
    return rrb.Horizontal(*shown) if len(shown) > 1 else shown[0]


def _views(layers, cameras) -> list[View]:
    views = views_of(layers)
    if "cameras" in layers:
        views += camera_views(cameras)
    return views


def make_blueprint(layers, timeline: str = FRAME_TIMELINE, header=(), cameras=()) -> rrb.Blueprint:
    """The blueprint for a recording holding ``layers`` (names from :data:`~.registry.LAYERS`), its time
    panel on ``timeline``; ``header``: views in a low row above the layers' (a recording of hits: which hit);
    ``cameras``: the log's other cameras, each a 2-D view beside the selected camera's (with the cameras
    layer)."""
    views = _views(layers, cameras)
    follow = TRACKED_LAYER in layers
    cols, shares = [], []
    for column in COLUMNS:
        in_column = sorted((v for v in views if v.column == column), key=lambda v: v.row)
        rows = [_row(list(group), follow) for _, group in groupby(in_column, key=lambda v: v.row)]
        if not rows:
            continue
        row_shares = [FIRST_ROW_SHARES[column]] + [ROW_SHARE] * (len(rows) - 1)
        cols.append(rrb.Vertical(*rows, row_shares=row_shares) if len(rows) > 1 else rows[0])
        shares.append(COLUMN_SHARES[column])
    if not cols:
        cols = [rrb.TextLogView(name="Empty", origin="/")]
    root = rrb.Horizontal(*cols, column_shares=shares) if len(cols) > 1 else cols[0]
    if header:
        root = rrb.Vertical(rrb.Horizontal(*header) if len(header) > 1 else header[0], root, row_shares=[1, 8])
    return rrb.Blueprint(root, rrb.TimePanel(timeline=timeline), collapse_panels=False)


def view_regions(layers, cameras=()) -> dict[str, tuple[float, float, float, float]]:
    """Where each view of :func:`make_blueprint` lies in the viewport, as fractions (x0, y0, x1, y1) of its
    width and height (title bars included). Of a row of tabs only the first (the one shown) is given.

    The same shares as the blueprint, so a screenshot of the viewer can be checked view by view.
    """
    views = _views(layers, cameras)
    columns = [c for c in COLUMNS if any(v.column == c for v in views)]
    total = sum(COLUMN_SHARES[c] for c in columns) if len(columns) > 1 else 1
    out, x = {}, 0.0
    for column in columns:
        width = COLUMN_SHARES[column] / total if len(columns) > 1 else 1.0
        in_column = sorted((v for v in views if v.column == column), key=lambda v: v.row)
        rows = [sorted(group, key=lambda v: v.position) for _, group in groupby(in_column, key=lambda v: v.row)]
        shares = [FIRST_ROW_SHARES[column]] + [ROW_SHARE] * (len(rows) - 1)
        y = 0.0
        for row, share in zip(rows, shares):
            height = share / sum(shares)
            shown = row[:1] if any(v.tabs for v in row) else row
            for i, v in enumerate(shown):
                out[v.title] = (x + width * i / len(shown), y, x + width * (i + 1) / len(shown), y + height)
            y += height
        x += width
    return out
