"""Training the MIMIC policy: splits, frame cache, dataset, loop, prediction.

- :mod:`.splits`: effective train/val/test splits (whole logs, or time blocks within logs on small data).
- :mod:`.frame_cache`: per-log memory-mapped cache of resized 5 Hz frames.
- :mod:`.data`: the dataset over a catalog (+ ``mimic expand`` outputs), batches as the model reads them.
- :mod:`.loop`: ``train(TrainConfig)``, the training loop (``mimic train``).
- :mod:`.predict`: PREDICTIONS.parquet / SAMPLES.parquet (``mimic predict``).

Nothing here imports torch at package import time; :mod:`.splits` and
:mod:`.frame_cache` need only numpy and polars.
"""
