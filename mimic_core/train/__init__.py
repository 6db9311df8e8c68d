"""Training the MIMIC policy: frame cache, dataset, loop, prediction.

The effective train/val/test splits are the catalog's (:mod:`mimic_core.curation.splits`).

- :mod:`.frame_cache`: per-log memory-mapped cache of resized 5 Hz frames.
- :mod:`.data`: the dataset over a catalog (+ ``mimic expand`` outputs), batches as the model reads them.
- :mod:`.config`: ``TrainConfig``, one run's settings (torch-free; ``mimic train``'s option defaults).
- :mod:`.loop`: ``train(TrainConfig)``, the training loop (``mimic train``).
- :mod:`.predict`: PREDICTIONS.parquet / SAMPLES.parquet (``mimic predict``).

Nothing here imports torch at package import time; :mod:`.frame_cache`
needs only numpy and polars.
"""
