#!/usr/bin/env bash
# The main job on built-in synthetic data (sets up .venv on first use):
# simulate two 60 s sidewalk logs, then describe each of them.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
OUT="${1:-recordings/sample}"
mimic simulate "$OUT" --logs 2 --seconds 60 --seed 0
for f in "$OUT"/*.mcap; do
  mimic info "$f"
done
echo
echo "Sample logs are in $OUT/. Open them in Rerun with:  .venv/bin/rerun $OUT/*.mcap  (needs: pip install rerun-sdk)"
echo "or in Python:  from mimic_core.io import open_log; log = open_log('$(ls "$OUT"/*.mcap | head -1)')"
