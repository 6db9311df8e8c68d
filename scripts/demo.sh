#!/usr/bin/env bash
# The main job on built-in synthetic data (sets up .venv on first use):
# simulate two 60 s sidewalk logs, describe them, curate them into a catalog
# (audited against the simulator's truth) and print the dataset statistics.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
OUT="${1:-recordings/sample}"
mimic simulate "$OUT" --logs 2 --seconds 60 --seed 0
for f in "$OUT"/*.mcap; do
  mimic info "$f"
done
mimic curate "$OUT" --out "$OUT/catalog.parquet" --audit
mimic stats "$OUT/catalog.parquet"
echo
echo "Sample logs and their catalog are in $OUT/."
echo "Open a log in Rerun (native MCAP support):  .venv/bin/rerun $OUT/log_000.mcap"
