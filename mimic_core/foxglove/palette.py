"""The colours and line widths of a companion MCAP (RGBA floats in [0, 1], as Foxglove's Color takes them).

The toolkit's viewers pass their own palette (``mimic export-foxglove`` builds
one from the viewer's colours, so a companion looks like a Rerun recording);
:data:`DEFAULT_PALETTE` is what a Python caller gets without one.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

from mimic_core.eval.mode_rank import mode_ramp

RGBA = tuple[float, float, float, float]


def _mix(a: RGBA, b: RGBA, t: float) -> RGBA:
    t = min(1.0, max(0.0, float(t)))
    return tuple(x + (y - x) * t for x, y in zip(a, b))  # type: ignore[return-value]


@dataclass(frozen=True)
class CompanionPalette:
    """What a companion draws with.

    Colours: ``truth`` (the recorded future), ``goal``, ``best_mode`` (the
    highest-scoring predicted mode) and the ramp ``mode_low`` -> ``mode_high``
    the other modes take by score. Widths: ``line_m`` / ``best_line_m``
    (metres, 3-D lines), ``line_px`` / ``best_line_px`` and ``mark_px``
    (pixels, image annotations; ``mark_px`` is a marker's diameter), ``text_px``
    (label font size); ``lift_m``: lines float this high above the ground in
    3-D so the ground grid does not hide them.
    """

    truth: RGBA = (1.0, 0.77, 0.0, 1.0)
    goal: RGBA = (0.0, 0.9, 1.0, 1.0)
    best_mode: RGBA = (0.0, 0.9, 0.46, 1.0)
    mode_low: RGBA = (0.36, 0.42, 0.75, 1.0)
    mode_high: RGBA = (0.7, 0.9, 0.99, 1.0)
    text: RGBA = (1.0, 1.0, 1.0, 1.0)
    text_background: RGBA = (0.0, 0.0, 0.0, 0.6)
    line_m: float = 0.05
    best_line_m: float = 0.08
    line_px: float = 2.0
    best_line_px: float = 3.0
    mark_px: float = 7.0
    text_px: float = 12.0
    lift_m: float = 0.03

    def mode_colors(self, scores: Iterable[float]) -> list[RGBA]:
        """One colour per mode of a sample: the highest score ``best_mode``, the others on the ramp by score
        (min-max over the sample; ties with the best: the lower index is the best)."""
        return [self.best_mode if t is None else _mix(self.mode_low, self.mode_high, t) for t in mode_ramp(scores)]


DEFAULT_PALETTE = CompanionPalette()
