"""Open-loop evaluation: the PREDICTIONS/SAMPLES contract, metrics, analytic baselines.

- :mod:`mimic_core.eval.contract`: schemas, :func:`write_predictions`, :func:`write_samples`,
  :func:`prediction_rows`, :func:`sample_rows`, :func:`read_samples`, :func:`read_predictions` (validated dense arrays)
- :mod:`mimic_core.eval.metrics`: minADE/minFDE at 1 s, L2 at 1/2/4/8 s, mAP; :func:`evaluate`,
  :func:`per_sample_table` (the definitions are in that module's docstring)
- :mod:`mimic_core.eval.baselines`: constant velocity and a straight line to the goal
- :mod:`mimic_core.eval.reference`: a plain-Python reference of the metrics, for checks
- :mod:`mimic_core.eval.per_sample`: the per-sample errors file read back (:func:`read_per_sample`) and
  its worst samples (:func:`worst_samples`)
- :mod:`mimic_core.eval.anchors_file`: the policy's ``anchors.safetensors`` as arrays (:func:`read_anchors`,
  :func:`find_anchors`)
- :mod:`mimic_core.eval.mode_rank` and :mod:`mimic_core.eval.hold`: what every viewer shows of the predictions
  (the best mode and the others by score; the sample shown at a time, held 0.5 s)
"""

from mimic_core._lazy import lazy_getattr

# Names -> their module, imported on first use: the viewers' colours need mode_rank alone, and importing
# every module here (polars, the contract's schemas) would cost each `mimic` command a tenth of a second.
_EXPORTS = {
    **dict.fromkeys(
        (
            "BASELINES",
            "baseline_predictions",
            "baseline_trajectories",
            "constant_velocity",
            "goal_line",
            "write_baseline",
        ),
        "baselines",
    ),
    **dict.fromkeys(
        (
            "HEAD_STEPS",
            "HEADS",
            "PREDICTIONS_SCHEMA",
            "SAMPLES_OPTIONAL_SCHEMA",
            "SAMPLES_SCHEMA",
            "ContractError",
            "HeadModes",
            "Predictions",
            "Samples",
            "check_predictions",
            "check_samples",
            "prediction_rows",
            "read_eval_inputs",
            "read_metadata",
            "read_predictions",
            "read_samples",
            "sample_rows",
            "write_predictions",
            "write_samples",
        ),
        "contract",
    ),
    **dict.fromkeys(("AnchorsFileError", "find_anchors", "read_anchors"), "anchors_file"),
    **dict.fromkeys(("METRICS", "evaluate", "per_sample_table", "sample_errors", "summarize"), "metrics"),
    **dict.fromkeys(("read_per_sample", "worst_samples"), "per_sample"),
}


__getattr__ = lazy_getattr(__name__, _EXPORTS)


__all__ = [
    "BASELINES",
    "HEAD_STEPS",
    "HEADS",
    "METRICS",
    "PREDICTIONS_SCHEMA",
    "SAMPLES_OPTIONAL_SCHEMA",
    "SAMPLES_SCHEMA",
    "AnchorsFileError",
    "ContractError",
    "HeadModes",
    "Predictions",
    "Samples",
    "baseline_predictions",
    "baseline_trajectories",
    "check_predictions",
    "check_samples",
    "constant_velocity",
    "evaluate",
    "find_anchors",
    "goal_line",
    "per_sample_table",
    "prediction_rows",
    "read_anchors",
    "read_eval_inputs",
    "read_metadata",
    "read_per_sample",
    "read_predictions",
    "read_samples",
    "sample_errors",
    "sample_rows",
    "summarize",
    "worst_samples",
    "write_baseline",
    "write_predictions",
    "write_samples",
]
