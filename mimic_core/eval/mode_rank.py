"""How a sample's predicted modes are told apart when drawn: the best one, and the others by score.

Every viewer (Rerun, figures, the web UI, the Foxglove companion) picks the
best mode with :func:`best_mode` and colours the others by :func:`mode_ramp`,
each with its own colours, among the :data:`MODES_SHOWN` it reads.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import numpy as np

#: the final modes a viewer draws per sample: the highest-scoring six, as ``mimic eval`` scores them
#: (``read_predictions(max_modes=MODES_SHOWN)``)
MODES_SHOWN = 6


def best_mode(scores: Sequence[float] | np.ndarray) -> int:
    """The best mode's index among one sample's modes: the highest score (ties: the lower index).

    The one tie-break of every viewer and of ``mimic probe``; the metrics' vectorised
    :func:`~mimic_core.eval.metrics.best_mode` breaks ties the same way. ``scores`` must not be empty."""
    s = [float(v) for v in scores]
    return max(range(len(s)), key=lambda k: (s[k], -k))


def mode_ramp(scores: Iterable[float] | np.ndarray) -> list[float | None]:
    """Per mode of one sample: ``None`` for the best (:func:`best_mode`), else its
    position in [0, 1] on the ramp from the lowest score (0) to the best score (1), min-max over the
    sample; every mode is at 1 when all scores are equal."""
    scores = [float(s) for s in scores]
    if not scores:
        return []
    best = best_mode(scores)
    lo, hi = min(scores), scores[best]
    span = hi - lo
    return [None if i == best else ((s - lo) / span if span > 0 else 1.0) for i, s in enumerate(scores)]


def best_last(scores: Sequence[float] | np.ndarray) -> list[int]:
    """One sample's mode indices in drawing order: the others in index order, the best (:func:`best_mode`) last,
    so that it is drawn on top."""
    n = len(scores)
    if not n:
        return []
    best = best_mode(scores)
    return [k for k in range(n) if k != best] + [best]
