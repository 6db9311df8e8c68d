"""Closed-loop metrics over a suite of routes (as the paper's Tab. V) and the table that shows them.

- ``goal_reaching``: share of routes whose outcome is ``reached``;
- ``pedestrian_avoidance``: of the crossing pedestrians the robot met (it
  got to where they cross, or hit them), the share it did not hit; None when
  it met none (no ``--pedestrians``, or it never got that far);
- ``spl``: mean over routes of S_i L_i / max(P_i, L_i): S_i success (0/1),
  L_i the route's shortest length, P_i the distance the robot drove (an
  intervention's jump is not driven);
- ``interventions_per_route``: mean interventions per route (long routes;
  short routes end at their first failure, so 0 there);
- ``outcomes``: routes per outcome; ``collisions``: per collision kind;
- ``mean_time_s`` of the routes reached, ``step_ms``: mean wall time per 5 Hz
  step (render, policy, control).
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from mimic_core.eval.closed_loop.outcomes import OUTCOMES


def summarize(results: list) -> dict:
    """Metrics of a list of :class:`~.runner.RouteResult` (see the module docstring)."""
    n = len(results)
    met = [e for r in results for e in r.encounters if e["met"]]
    reached = [r for r in results if r.success]
    kinds = Counter(r.detail for r in results if r.outcome == "collision")
    for r in results:
        for iv in r.interventions:
            if iv["cause"] == "collision":
                kinds[iv["detail"]] += 1
    steps = sum(r.steps for r in results)
    timing = {
        k: round(sum(r.timing_ms.get(k, 0.0) * r.steps for r in results) / max(steps, 1), 3)
        for k in ("render", "policy", "control")
    }
    return {
        "routes": n,
        "goal_reaching": round(len(reached) / n, 4) if n else None,
        "pedestrian_avoidance": round(sum(not e["hit"] for e in met) / len(met), 4) if met else None,
        "pedestrians_met": len(met),
        "spl": round(float(np.mean([r.spl for r in results])), 4) if n else None,
        "interventions_per_route": round(float(np.mean([len(r.interventions) for r in results])), 3) if n else None,
        "outcomes": {o: sum(r.outcome == o for r in results) for o in OUTCOMES},
        "collisions": dict(sorted(kinds.items())),
        "mean_time_s": round(float(np.mean([r.time_s for r in reached])), 2) if reached else None,
        "step_ms": timing,
    }


def _pct(v) -> str:
    return "n/a" if v is None else f"{100.0 * v:.0f}%"


def table_markdown(policy: str, length: str, summary: dict, settings: dict) -> str:
    """DIR/table.md: one row of the metrics, the outcomes and what was run."""
    s = summary
    head = (
        "| policy | routes | goal reaching | pedestrian avoidance | SPL | interventions / route | "
        + " | ".join(OUTCOMES)
        + " |"
    )
    sep = "|" + " --- |" * (6 + len(OUTCOMES))
    row = (
        f"| {policy} | {s['routes']} | {_pct(s['goal_reaching'])} | "
        f"{_pct(s['pedestrian_avoidance'])} ({s['pedestrians_met']} met) | "
        f"{'n/a' if s['spl'] is None else format(s['spl'], '.3f')} | "
        f"{'n/a' if s['interventions_per_route'] is None else format(s['interventions_per_route'], '.2f')} | "
        + " | ".join(str(s["outcomes"][o]) for o in OUTCOMES)
        + " |"
    )
    coll = ", ".join(f"{k} {v}" for k, v in s["collisions"].items()) or "none"
    lines = [
        f"# Closed loop: {policy} on {s['routes']} {length} routes",
        "",
        head,
        sep,
        row,
        "",
        f"Collisions by kind (route ends and interventions): {coll}.",
        "",
        "Settings: " + ", ".join(f"{k} {v}" for k, v in settings.items()) + ".",
        "",
        f"Mean wall time per 5 Hz step: render {s['step_ms']['render']:.1f} ms, policy "
        f"{s['step_ms']['policy']:.1f} ms, control and checks {s['step_ms']['control']:.1f} ms.",
    ]
    return "\n".join(lines) + "\n"


__all__ = ["summarize", "table_markdown"]
