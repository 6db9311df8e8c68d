# %% [markdown]
# # Auditing curation against the simulator's truth
#
# Compare the catalog's behaviour class with `/sim/truth` sample by sample,
# list where they disagree, and plot the curation statistics. In the Rerun
# recording the same comparison is the `labels/check/*` lanes.

# %%
import numpy as np
import polars as pl
from _nb import catalog_path, setup

from mimic_core.io import open_log
from mimic_core.io.discover import find_logs
from mimic_core.io.truth import read_truth
from mimic_viz.figures import plot_curation_stats

logs, out = setup()
cat = pl.read_parquet(catalog_path(logs))

# %% behaviour agreement per log
rows = []
for log_path in find_logs(logs):
    with open_log(log_path) as log:
        truth = read_truth(log)
    mine = cat.filter(pl.col("log") == log_path.name).sort("t_ns")
    if truth is None or not len(mine):
        continue
    tt = truth["t_ns"].to_numpy()
    j = np.clip(np.searchsorted(tt, mine["t_ns"].to_numpy()), 0, len(tt) - 1)
    true_b = np.asarray(truth["behavior"].to_list(), dtype=object)[j]
    agree = np.asarray(mine["behavior"].to_list(), dtype=object) == true_b
    rows.append({"log": log_path.name, "samples": len(mine), "behaviour_accuracy": float(agree.mean())})
    bad = mine.with_columns(pl.Series("truth", true_b.tolist())).filter(~pl.Series(agree))
    print(log_path.name, "disagreements:", bad.select("t_ns", "behavior", "truth").head(5).to_dicts())
summary = pl.DataFrame(rows)
print(summary)

# %% the curation plots (what `mimic stats --plot` shows)
png = plot_curation_stats(cat, out / "curation_stats.png")
print("wrote", png)
assert png.exists() and len(summary) >= 1
