"""Clips for presenters: the camera stream with the figure overlays and a bird's-eye inset, as MP4.

Drawn with OpenCV (antialiased lines), not matplotlib, so a minute of log
renders in seconds. Colours and widths come from :mod:`mimic_viz.style`, as the figures' do.
"""

from __future__ import annotations

import os
from pathlib import Path

import cv2
import numpy as np

from mimic_core.errors import ConfigError, MimicError
from mimic_core.io import open_log
from mimic_core.io.atomic import atomic_write
from mimic_viz import style
from mimic_viz.excerpt import LogExcerpt, project_ego_ground, true_runs, world_to_ego_xy
from mimic_viz.figures.panels import _ego_future, _ego_past, caption_text
from mimic_viz.style import CLIP

_BLACK = style.BLACK.bgr
_WHITE = style.WHITE.bgr


def _poly(img, uv: np.ndarray, color, thick: int, scale: float) -> None:
    pts = np.round(uv * scale * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], False, _BLACK, thick + CLIP.outline_extra, cv2.LINE_AA, shift=4)
    cv2.polylines(img, [pts], False, color, thick, cv2.LINE_AA, shift=4)


def render_frame(excerpt: LogExcerpt, i: int, scale: float = 2.0, image: np.ndarray | None = None) -> np.ndarray:
    """Frame i of the excerpt with overlays: (H*scale, W*scale, 3) uint8 BGR."""
    rgb = excerpt.frames.image(int(excerpt.frame_numbers[i])) if image is None else image
    h, w = rgb.shape[:2]
    img = cv2.resize(
        cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), (int(w * scale), int(h * scale)), interpolation=cv2.INTER_CUBIC
    )
    thick = CLIP.over_image(scale)
    fut = _ego_future(excerpt, i)
    if len(fut) >= 2:
        s = np.linspace(0, len(fut) - 1, (len(fut) - 1) * 4 + 1)
        dense = np.column_stack([np.interp(s, np.arange(len(fut)), fut[:, j]) for j in range(2)])
        uv, ok = project_ego_ground(excerpt.camera, excerpt.mount, dense)
        for a, b in true_runs(ok):
            if b - a >= 2:
                _poly(img, uv[a:b], style.TRUTH.bgr, thick, scale)
    ov = excerpt.overlay(i)
    for p in ov.marks_uv:
        c = tuple(int(v) for v in np.round(p * scale))
        cv2.circle(img, c, thick + 2, _BLACK, -1, cv2.LINE_AA)
        cv2.circle(img, c, thick + 1, style.TRUTH.bgr, -1, cv2.LINE_AA)
    if ov.goal_uv is not None:
        c = tuple(int(v) for v in np.round(ov.goal_uv * scale))
        cv2.drawMarker(img, c, _BLACK, cv2.MARKER_STAR, 8 * thick, thick + CLIP.outline_extra, cv2.LINE_AA)
        cv2.drawMarker(img, c, style.GOAL.bgr, cv2.MARKER_STAR, 8 * thick, thick, cv2.LINE_AA)
    _inset(img, excerpt, i, fut)
    _caption(img, caption_text(excerpt, i))
    return img


def _inset(img, excerpt: LogExcerpt, i: int, fut: np.ndarray) -> None:
    H, W = img.shape[:2]
    size = int(min(H, W) * 0.42)
    x0, y0 = W - size - 8, 8
    roi = img[y0 : y0 + size, x0 : x0 + size]
    roi[:] = (roi * 0.25 + np.array(style.INSET_BACKGROUND.bgr) * 0.75).astype(np.uint8)
    cv2.rectangle(img, (x0, y0), (x0 + size - 1, y0 + size - 1), _WHITE, CLIP.inset_frame, cv2.LINE_AA)
    span = max(10.0, float(np.max(fut[:, 0])) + 2.0 if len(fut) else 10.0)
    px = size / (span + 3.0)

    def to_px(xy):  # ego (forward up, left left) -> inset pixels
        return np.column_stack([x0 + size / 2 - xy[:, 1] * px, y0 + size - 3.0 * px - xy[:, 0] * px])

    for r in range(5, int(span) + 5, 5):  # range rings, drawn into the inset only (clipped there)
        cv2.ellipse(
            roi,
            (int(size / 2), int(size - 3.0 * px)),
            (int(r * px), int(r * px)),
            0,
            180,
            360,
            style.INSET_RING.bgr,
            CLIP.inset_ring,
            cv2.LINE_AA,
        )
    past = _ego_past(excerpt, i)
    if len(past) >= 2:
        _poly(img, to_px(past), style.PAST.bgr, CLIP.inset_path, 1.0)
    if len(fut) >= 2:
        _poly(img, to_px(fut), style.TRUTH.bgr, CLIP.inset_path, 1.0)
    lab = excerpt.labels_at(int(excerpt.frame_t_ns[i])).get("curated", {})
    gx, gy = lab.get("goal_x"), lab.get("goal_y")
    if gx is not None and gy is not None and np.isfinite(gx) and np.isfinite(gy):
        s = excerpt.frame_states
        g = world_to_ego_xy(np.array([[[gx, gy]]]), s["x"][i : i + 1], s["y"][i : i + 1], s["yaw"][i : i + 1])[0]
        c = tuple(int(v) for v in to_px(g)[0])
        cv2.drawMarker(img, c, style.GOAL.bgr, cv2.MARKER_STAR, 12, CLIP.inset_path, cv2.LINE_AA)
    tri = to_px(np.array([[0.45, 0.0], [-0.35, 0.28], [-0.35, -0.28]])).astype(np.int32)
    cv2.fillConvexPoly(img, tri, _WHITE, cv2.LINE_AA)
    cv2.putText(
        img,
        f"{int(round(span + 3))} m",
        (x0 + 5, y0 + size - 6),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.4,
        style.INSET_TEXT.bgr,
        CLIP.text,
        cv2.LINE_AA,
    )


def _caption(img, text: str) -> None:
    text = text.replace("\u00b7", "|")
    H, W = img.shape[:2]
    bar = 26
    img[H - bar :] = (img[H - bar :] * 0.35).astype(np.uint8)
    cv2.putText(img, text, (10, H - 8), cv2.FONT_HERSHEY_SIMPLEX, 0.55, _WHITE, CLIP.text, cv2.LINE_AA)


def render_clip(
    log_path: str | os.PathLike,
    out: str | os.PathLike,
    *,
    start_s: float | None = None,
    end_s: float | None = None,
    catalog=None,
    scale: float = 2.0,
    fps: float | None = None,
    progress=None,
) -> Path:
    """Write frames [start_s, end_s) of a log with overlays to ``out`` (.mp4); returns the path."""
    out = Path(out)
    if out.suffix.lower() not in (".mp4", ".avi"):
        raise ConfigError(f"{out}: the clip must be .mp4 (or .avi)")
    with open_log(log_path) as log:
        excerpt = LogExcerpt(log, start_s, end_s, catalog=catalog)
        if not len(excerpt.frame_numbers):
            raise ConfigError(f"{log.path}: no camera frames between {start_s} s and {end_s} s")
        if fps is None:
            dt = np.diff(excerpt.frame_t_ns)
            fps = float(1e9 / np.median(dt)) if len(dt) else 20.0
        first = render_frame(excerpt, 0, scale)
        h, w = first.shape[:2]
        fourcc = cv2.VideoWriter_fourcc(*("mp4v" if out.suffix.lower() == ".mp4" else "MJPG"))
        with atomic_write(out) as tmp:
            wr = cv2.VideoWriter(str(tmp), fourcc, fps, (w, h))
            if not wr.isOpened():
                raise MimicError(f"{out}: OpenCV cannot write this video format here")
            try:
                wr.write(first)
                for i in range(1, len(excerpt.frame_numbers)):
                    wr.write(render_frame(excerpt, i, scale))
                    if progress:
                        progress(i + 1, len(excerpt.frame_numbers))
            finally:
                wr.release()
    return out
