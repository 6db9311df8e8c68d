"""The one blueprint: which view shows which layer, laid out for debugging a log.

Left: the fisheye image with the projected future (and goal), under it depth
and semantics. Right: the 3-D / bird's-eye world following the robot, the time
series (motion; GPS vs odometry), the label lanes (curated beside truth) and the
label text log. A view appears only when one of its layers is in the recording.
"""

from __future__ import annotations

import rerun.blueprint as rrb

from mimic_viz import style
from mimic_viz.rerun import entities as E
from mimic_viz.rerun.timeline import FRAME_TIMELINE

#: view name -> the layers whose entities it shows.
VIEW_LAYERS = {
    "camera": {"image", "future", "goal"},
    "depth": {"depth"},
    "semantic": {"semantic"},
    "world": {"pose", "gps", "future", "cloud", "goal"},
    "motion": {"series"},
    "gps": {"gps"},
    "labels": {"labels"},
    "label_log": {"labels"},
    "map": {"map"},
    "expansion": {"expansion"},
}


def make_blueprint(layers) -> rrb.Blueprint:
    """The blueprint for a recording holding ``layers`` (names from :data:`~.layers.LAYERS`)."""
    layers = set(layers)
    has = {view for view, ls in VIEW_LAYERS.items() if ls & layers}
    left, right = [], []
    if "camera" in has:
        left.append(rrb.Spatial2DView(name="Camera (fisheye)", origin=E.IMAGE,
                                      contents=[f"/{E.IMAGE}", f"/{E.IMAGE}/**"]))
    aux = []
    if "depth" in has:
        aux.append(rrb.Spatial2DView(name="Depth", origin=E.DEPTH))
    if "semantic" in has:
        aux.append(rrb.Spatial2DView(name="Semantics", origin=E.SEMANTIC))
    if aux:
        left.append(rrb.Horizontal(*aux) if len(aux) > 1 else aux[0])
    if "expansion" in has:
        left.append(rrb.Horizontal(rrb.Spatial2DView(name="Original", origin="expansion/original"),
                                   rrb.Spatial2DView(name="Perturbed (holes)", origin="expansion/perturbed"),
                                   rrb.Spatial2DView(name="Relit", origin="expansion/relit")))
    if "world" in has:
        right.append(rrb.Spatial3DView(
            name="World (ENU, follows the robot)", origin=E.WORLD,
            eye_controls=rrb.EyeControls3D(tracking_entity=f"/{E.EGO}", position=[-6.0, 0.0, 9.0],
                                           look_target=[4.0, 0.0, 0.0], eye_up=[0.0, 0.0, 1.0]),
            background=rrb.Background(color=style.VIEWER_BACKGROUND.rgb)))
    series = []
    if "motion" in has:
        series.append(rrb.TimeSeriesView(name="Speed and yaw rate", origin=f"{E.SERIES}/motion"))
    if "gps" in has:
        series.append(rrb.TimeSeriesView(name="GPS - odometry (m)", origin=f"{E.SERIES}/gps"))
    if series:
        right.append(rrb.Horizontal(*series) if len(series) > 1 else series[0])
    if "labels" in has:
        right.append(rrb.Tabs(
            rrb.StateTimelineView(name="Labels: curated vs truth", origin=E.LABELS),
            rrb.TextLogView(name="Label log", origin=E.LABEL_LOG)))
    if "map" in has:
        right.append(rrb.MapView(name="Map", origin=E.MAP))
    cols = []
    if left:
        cols.append(rrb.Vertical(*left, row_shares=[3, 2, 2][: len(left)]) if len(left) > 1 else left[0])
    if right:
        shares = [4, 2, 2, 2][: len(right)]
        cols.append(rrb.Vertical(*right, row_shares=shares) if len(right) > 1 else right[0])
    if not cols:
        cols = [rrb.TextLogView(name="Empty", origin="/")]
    root = rrb.Horizontal(*cols, column_shares=[5, 4][: len(cols)]) if len(cols) > 1 else cols[0]
    return rrb.Blueprint(root, rrb.TimePanel(timeline=FRAME_TIMELINE), collapse_panels=False)
