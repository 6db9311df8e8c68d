"""Static figures and clips for presenters (matplotlib / OpenCV; no Rerun needed).

- :func:`frame_figure` (:mod:`.panels`): camera panels with projected trajectories, bird's-eye inset, caption.
- :func:`render_clip` (:mod:`.clip`): the camera stream with the same overlays, as MP4.
- :func:`plot_curation_stats` (:mod:`.stats`): curation plots from a catalog (``mimic stats --plot``).
"""

from __future__ import annotations

import importlib

_EXPORTS = {"frame_figure": "panels", "draw_frame": "panels", "Modes": "panels", "caption_text": "panels",
            "render_clip": "clip", "render_frame": "clip", "plot_curation_stats": "stats"}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{mod}"), name)
