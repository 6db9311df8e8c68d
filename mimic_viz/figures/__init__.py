"""Static figures and clips for presenters (matplotlib / OpenCV; no Rerun needed).

- :func:`frame_figure` (:mod:`.panels`): camera panels with projected trajectories, bird's-eye inset, caption.
- :func:`render_clip` (:mod:`.clip`): the camera stream with the same overlays, as MP4.
- :func:`plot_curation_stats` (:mod:`.stats`): curation plots from a catalog (``mimic stats --plot``).
- :func:`drive_figure` (:mod:`.closed_loop`): a closed-loop drive from above (``mimic closed-loop --failures``).
- :func:`distributions_figure` (:mod:`.distributions`): training goals vs closed-loop goals (``mimic distributions``).
- :func:`goal_sweep_figure` (:mod:`.probe`): a policy's modes against swept goal bearings (``mimic probe``).
"""

from __future__ import annotations

from pathlib import Path

from mimic_core._lazy import lazy_getattr
from mimic_core.errors import ConfigError


def save_figure(fig, out) -> None:
    """Save a matplotlib figure atomically (temporary file, then rename) and close it."""
    import matplotlib.pyplot as plt

    from mimic_core.io.atomic import atomic_write

    try:
        with atomic_write(out) as tmp:
            fig.savefig(tmp)
    finally:
        plt.close(fig)


FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def check_figure_path(out):
    """``out`` as a Path; ConfigError unless it ends in .png, .pdf or .svg (checked before any work)."""
    out = Path(out)
    if out.suffix.lower() not in FIGURE_SUFFIXES:
        raise ConfigError(f"{out}: the figure must be .png, .pdf or .svg")
    return out


_EXPORTS = {
    "frame_figure": "panels",
    "draw_frame": "panels",
    "Modes": "panels",
    "caption_text": "panels",
    "render_clip": "clip",
    "render_frame": "clip",
    "plot_curation_stats": "stats",
    "distributions_figure": "distributions",
    "drive_figure": "closed_loop",
    "draw_drive": "closed_loop",
    "goal_sweep_figure": "probe",
}
__all__ = sorted(_EXPORTS)


__getattr__ = lazy_getattr(__name__, _EXPORTS)
