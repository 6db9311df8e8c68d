#!/usr/bin/env bash
# The main job on built-in synthetic data (sets up .venv on first use):
# simulate two 60 s sidewalk logs, describe them, curate them into a catalog
# (audited against the simulator's truth), print the dataset statistics, and
# make a Rerun recording and presenter figures of them.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
OUT="${1:-recordings/sample}"
mimic simulate "$OUT" --logs 2 --seconds 60 --seed 0
for f in "$OUT"/*.mcap; do
  mimic info "$f"
done
mimic curate "$OUT" --out "$OUT/catalog.parquet" --audit
mimic stats "$OUT/catalog.parquet" --plot "$OUT/figures/curation.png"
mimic view "$OUT" --catalog "$OUT/catalog.parquet" --save "$OUT/rrd"
mimic figure "$OUT/log_000.mcap" --frames 200,500,800,1100 --catalog "$OUT/catalog.parquet" \
  --out "$OUT/figures/log_000.png"
mimic clip "$OUT/log_000.mcap" --start 10 --end 25 --catalog "$OUT/catalog.parquet" --out "$OUT/figures/log_000.mp4"
echo
echo "Made in $OUT/: the logs, catalog.parquet, Rerun recordings in rrd/, figures and a clip in figures/."
echo "Open the recordings:   .venv/bin/rerun $OUT/rrd/*.rrd"
echo "Open a log directly:   .venv/bin/rerun $OUT/log_000.mcap   (Rerun's native MCAP support)"
