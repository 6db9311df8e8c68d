"""The paper's tables on simulated data (``mimic experiment``): plan, run, tables.

- :mod:`mimic_core.experiment.plan`: the experiments' rows (:data:`~mimic_core.experiment.plan.EXPERIMENTS`)
  and the scales (:data:`~mimic_core.experiment.plan.SCALES`: tiny, small, paper)
- :mod:`mimic_core.experiment.run`: :func:`run_experiment`, resumable, over the toolkit's own
  simulate, curate, expand, train, predict and evaluate functions
- :mod:`mimic_core.experiment.table`: ``table.md`` (mean ± std over seeds) and ``results.json``
"""

from mimic_core.experiment.plan import EXPERIMENTS, SCALES, Scale, Variant, scale, variants
from mimic_core.experiment.run import ExperimentResult, run_experiment

__all__ = ["EXPERIMENTS", "SCALES", "ExperimentResult", "Scale", "Variant", "run_experiment", "scale", "variants"]
