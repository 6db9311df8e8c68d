"""How a sample's predicted modes are told apart when drawn: the best one, and the others by score.

Every viewer (Rerun, figures, the web UI, the Foxglove companion) colours modes
by this one rule, each with its own colours.
"""

from __future__ import annotations


def mode_ramp(scores) -> list[float | None]:
    """Per mode of one sample: ``None`` for the best (the highest score; ties: the lower index), else its
    position in [0, 1] on the ramp from the lowest score (0) to the best score (1), min-max over the
    sample; every mode is at 1 when all scores are equal."""
    scores = [float(s) for s in scores]
    if not scores:
        return []
    best = max(range(len(scores)), key=lambda i: (scores[i], -i))
    lo, hi = min(scores), scores[best]
    span = hi - lo
    return [None if i == best else ((s - lo) / span if span > 0 else 1.0) for i, s in enumerate(scores)]
