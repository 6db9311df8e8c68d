#!/usr/bin/env bash
# The main job on built-in synthetic data (sets up .venv on first use):
# simulate two 60 s sidewalk logs, describe them, curate them into a catalog
# (audited against the simulator's truth), print the dataset statistics, make
# Rerun recordings, figures and a clip; then train a short cpu-small policy,
# predict the test split (regular and recovery), score it against the
# constant-velocity and goal-line baselines, show its worst failures, let it
# drive the simulated robot in closed loop beside the baselines (a figure and
# a recording of every failed drive), and say where a baseline beats it.
source "$(dirname "${BASH_SOURCE[0]}")/_env.sh"
OUT="${1:-recordings/sample}"
STEPS="${MIMIC_DEMO_STEPS:-300}"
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

# The policy: a short cpu-small run (two logs: the splits are time blocks within each log).
RUN="$OUT/run"
EVAL="$OUT/eval"
if [[ -f "$RUN/run.json" ]]; then
  mimic train --catalog "$OUT/catalog.parquet" --out "$RUN" --max-steps "$STEPS" --threads 1 --resume
else
  mimic train --preset cpu-small --catalog "$OUT/catalog.parquet" --out "$RUN" --max-steps "$STEPS" --threads 1 \
    --lr 1e-3 --sample-weights uniform --eval-interval 100 --ckpt-interval 100
fi
mimic predict "$RUN" "$OUT/catalog.parquet" --split test --recovery --out "$EVAL/PREDICTIONS.parquet"
mimic baseline cv "$EVAL/SAMPLES.parquet" --out "$EVAL/CV.parquet"
mimic baseline goal-line "$EVAL/SAMPLES.parquet" --out "$EVAL/GOAL_LINE.parquet"
for p in CV GOAL_LINE; do
  echo "== baseline $p"
  mimic eval "$EVAL/$p.parquet" --samples "$EVAL/SAMPLES.parquet"
done
echo "== MIMIC (cpu-small, $STEPS steps)"
mimic eval "$EVAL/PREDICTIONS.parquet" --samples "$EVAL/SAMPLES.parquet" --per-sample "$EVAL/errors.parquet"
mimic failures "$EVAL/errors.parquet" --top 3 --predictions "$EVAL/PREDICTIONS.parquet" \
  --samples "$EVAL/SAMPLES.parquet" --anchors "$RUN" --logs "$OUT" --out "$OUT/figures/failures"
mimic view "$OUT" --catalog "$OUT/catalog.parquet" --predictions "$EVAL/PREDICTIONS.parquet" \
  --samples "$EVAL/SAMPLES.parquet" --per-sample "$EVAL/errors.parquet" --anchors "$RUN" \
  --save "$OUT/rrd/policy"
mimic export "$RUN" --onnx "$RUN/onnx"
echo "== fleet analytics: every frame indexed and tagged (the tags checked against the simulator's truth)"
mimic index "$OUT" --catalog "$OUT/catalog.parquet" --out "$OUT/fleet" --workers 2 --audit
mimic query "$OUT/fleet" "pedestrian_close or waiting" --events --top 5 --view "$OUT/rrd/hits.rrd"
mimic query "$OUT/fleet" "scene" --per-sample "$EVAL/errors.parquet"
mimic report "$OUT/fleet" --per-sample "$EVAL/errors.parquet" --out "$OUT/figures/fleet_report.html"
# The released policy (models/cpu-small-online: cpu-small trained on 80 min of simulated driving, then
# fine-tuned on its own closed-loop states relabelled by the privileged expert; its table is beside it).
REL="$(dirname "${BASH_SOURCE[0]}")/../models/cpu-small-online"
mimic predict "$REL" "$OUT/catalog.parquet" --split test --recovery --out "$EVAL/released/PREDICTIONS.parquet"
echo "== the released policy ($REL) on the same test samples"
mimic eval "$EVAL/released/PREDICTIONS.parquet" --samples "$EVAL/released/SAMPLES.parquet"
# Closed loop: the policy drives the simulated robot on seeded short routes with people, and so do the
# baselines on the same routes; failed drives get a figure and a recording each.
# Beside $OUT, not in it: its drives are logs, and the commands above take every log under $OUT.
CL="${OUT%/}-closed-loop"
ROUTES="${MIMIC_DEMO_ROUTES:-6}"
for p in "$REL" "$RUN" goal-line cv; do
  name="$(basename "$p")"
  echo "== closed loop: $name on $ROUTES short routes with pedestrians (route seed 0)"
  # the released policy sees frames rendered at the size it was trained on
  mimic closed-loop "$p" --routes "$ROUTES" --length short --seed 0 --pedestrians --threads 1 \
    $([[ "$p" == "$REL" ]] && echo --size 240x135) \
    --out "$CL/$name" $([[ "$p" != goal-line && "$p" != cv ]] && echo --save-logs --failures "$CL/$name/failures")
done
# Where a baseline beats the policy, say so here, not only in the tables above.
for p in CV GOAL_LINE; do mimic eval "$EVAL/$p.parquet" --samples "$EVAL/SAMPLES.parquet" --json > "$EVAL/$p.json"; done
mimic eval "$EVAL/PREDICTIONS.parquet" --samples "$EVAL/SAMPLES.parquet" --json > "$EVAL/MIMIC.json"
mimic eval "$EVAL/released/PREDICTIONS.parquet" --samples "$EVAL/released/SAMPLES.parquet" --json \
  > "$EVAL/RELEASED.json"
python - "$EVAL" "$CL" "$(basename "$RUN")" "$(basename "$REL")" <<'PY'
import json, sys
from pathlib import Path
ev, cl, names = Path(sys.argv[1]), Path(sys.argv[2]), {"MIMIC": sys.argv[3], "RELEASED": sys.argv[4]}
print("== the policies against the baselines")
for who, name in names.items():
    m = json.loads((ev / f"{who}.json").read_text())
    for base in ("CV", "GOAL_LINE"):
        b = json.loads((ev / f"{base}.json").read_text())
        for subset in ("regular", "recovery"):
            for metric in ("minADE_1s", "minFDE_1s"):
                mv, bv = m.get(subset, {}).get(metric), b.get(subset, {}).get(metric)
                if mv is not None and bv is not None and bv < mv:
                    print(f"   open loop: {base} beats {name} on {subset} {metric} ({bv:.3f} m against {mv:.3f} m)")
reach = {p: json.loads((cl / p / "results.json").read_text())["summary"] for p in (*names.values(), "goal-line", "cv")}
line = ", ".join(f"{p} {s['outcomes']['reached']}/{s['routes']}" for p, s in reach.items())
print(f"   closed loop, goals reached: {line}")
for name in names.values():
    for p in ("goal-line", "cv"):
        if reach[p]["goal_reaching"] >= reach[name]["goal_reaching"]:
            print(f"   closed loop: {p} reaches as many goals as {name} or more on these routes")
PY
# A Foxglove companion per log (the test split's modes live in whichever logs hold test blocks).
for f in "$OUT"/log_*.mcap; do
  [[ "$f" == *.companion.mcap ]] && continue
  mimic export-foxglove "$f" --catalog "$OUT/catalog.parquet" --predictions "$EVAL/PREDICTIONS.parquet" \
    --out "${f%.mcap}.companion.mcap"
done
echo
echo "Made in $OUT/: the logs, catalog.parquet, Rerun recordings in rrd/, figures and a clip in figures/,"
echo "  a trained policy in run/ (checkpoints, metrics.csv, tb/, onnx/), its predictions and errors in eval/,"
echo "  and its worst failures (figure + recording each) in figures/failures/."
echo "Open the recordings:   .venv/bin/rerun $OUT/rrd/*.rrd"
echo "The failures:          $OUT/figures/failures/*.png (and an .rrd of each failure's window)"
echo "The policy's modes:    .venv/bin/rerun $OUT/rrd/policy/*.rrd   (errors per sample: scrub to the spikes)"
echo "Training curves:       .venv/bin/tensorboard --logdir $RUN/tb"
echo "Closed loop:           $CL/{$(basename "$REL"),$(basename "$RUN"),goal-line,cv}/table.md; failed drives:"
echo "                       $CL/$(basename "$REL")/failures/ and $CL/$(basename "$RUN")/failures/"
echo "                       the released policy's drives as logs: .venv/bin/mimic serve $CL/$(basename "$REL")/logs"
echo "The released policy:   $REL (its closed-loop table: $REL/table.md; predictions in $EVAL/released/)"
echo "The web UI:            .venv/bin/mimic serve $OUT --catalog $OUT/catalog.parquet --predictions $EVAL/PREDICTIONS.parquet \\"
echo "                         --samples $EVAL/SAMPLES.parquet --per-sample $EVAL/errors.parquet --checkpoint $RUN"
echo "                       then open http://127.0.0.1:8080 (scrub, failures, 'what if')"
echo "Fleet analytics:       $OUT/figures/fleet_report.html (open from disk); the hits: .venv/bin/rerun $OUT/rrd/hits.rrd"
echo "                       .venv/bin/mimic query $OUT/fleet \"crossing_street and pedestrian_crossing_ahead\" --events"
echo "                       .venv/bin/mimic serve $OUT/fleet --query \"pedestrian_close\"   (a hit browser; docs/fleet.md)"
echo "Open a log directly:   .venv/bin/rerun $OUT/log_000.mcap   (Rerun's native MCAP support)"
echo "In Foxglove/Lichtblick: open a log and its .companion.mcap together, e.g. $OUT/log_001.mcap + $OUT/log_001.companion.mcap (docs/foxglove.md)"
