#!/usr/bin/env bash
# Regenerates docs/results.md (issue "multi-layer obstacle pipeline", section Show) in one
# command: `bash scripts/results.sh`. Everything is deterministic for the settings below.
#
#   benchmark: tod synth, default scene config, seed 1, 192 train / 96 test frames at
#              2048x1024 (test scenes are disjoint from training scenes)
#   models:    Ours@1..Ours@4 (tod train --layers K --ucm: the release blend with the
#              ultrametric contour map, every layer at the frame's scale), the baseline (one layer, plain fused
#              edges, no superpixels or occlusion classifier, same Edge Boxes and regressor),
#              and the variants (farthest layer upscaled, release fusion, no UCM, nearest layer
#              at half scale, and that with the per-layer size prior; that with the UCM
#              by affinity, and with the fused floor; Ours@1 with the fused floor), and the
#              shipped models/tod-default.todm: the per-layer-prior variant trained on the
#              first 48 training frames (--limit 48),
#              all with the edge forest of $EDGES
#   runs:      tod detect (fixed point) on the test split, Ours@4 also with --float, the
#              real road frame, tod eval, tod results-table, tod bench
# Takes about an hour on the 2-core development machine. Intermediate files go to
# $OUT (default out/results); docs/results.md and docs/results-*.png are overwritten.
#
# `bash scripts/results.sh --reuse` keeps the bundles, detections and evaluations already in
# $OUT and re-runs only `tod bench` and the report: for changes that leave every output of
# training and detection as it was (speed work). It first re-detects Ours@4 on the test split
# and stops if any box list or probability map differs from the stored one.
set -euo pipefail
cd "$(dirname "$0")/.."
REUSE=0
if [ "${1:-}" = "--reuse" ]; then REUSE=1; fi
OUT=${OUT:-out/results}
EDGES=${EDGES:-models/edges-bsds-small.todm}
REAL=${REAL:-../shared/data/road-frames/01_Hanns_Klemm_Str_45_000000_000270_leftImg8bit.jpg}
# 96 test frames (168 instances): on 24, one instance moved a band's recall by 0.04-0.14.
# 192 training frames: with 48, R_1 (the box of every training obstacle) left a third of the
# near road unsearched. The first 48 training frames and the first 24 test frames are those
# of the earlier 48/24 set; the test frames are the same for any TRAIN.
SEED=1 TRAIN=192 TEST=96
cargo build --release -q -p tod-host
tod=target/release/tod
mkdir -p "$OUT"
start=$SECONDS

# The marker names the set, so a folder of another seed or size is generated again.
if [ "$(cat "$OUT/data/.complete" 2>/dev/null)" != "seed $SEED train $TRAIN test $TEST" ]; then
  if [ $REUSE = 1 ] && [ -d "$OUT/data" ]; then
    echo "--reuse: $OUT/data is not the set of seed $SEED, $TRAIN/$TEST frames; run without --reuse" >&2
    exit 1
  fi
  $tod synth --out "$OUT/data" --train $TRAIN --test $TEST --seed $SEED --force
  echo "seed $SEED train $TRAIN test $TEST" > "$OUT/data/.complete"
fi

train() { # name args...
  local name=$1; shift
  if [ $REUSE = 1 ] && [ -f "$OUT/$name.todm" ]; then return; fi
  local t=$SECONDS
  $tod train --dataset "$OUT/data" --edges "$EDGES" --out "$OUT/$name.todm" --force "$@" \
    | tee "$OUT/$name.train.txt"
  echo "train $name: $((SECONDS - t)) s" | tee -a "$OUT/times.txt"
}
evaluate() { # name bundle [detect args...]
  local name=$1 bundle=$2; shift 2
  if [ $REUSE = 1 ] && [ -f "$OUT/eval-$name/metrics.json" ]; then return; fi
  local t=$SECONDS
  $tod detect --model "$OUT/$bundle.todm" --input "$OUT/data" --split test \
    --out "$OUT/det-$name" --force "$@"
  $tod eval --dataset "$OUT/data" --split test --predictions "$OUT/det-$name" \
    --out "$OUT/eval-$name" --force > /dev/null
  echo "detect+eval $name: $((SECONDS - t)) s" | tee -a "$OUT/times.txt"
}

if [ $REUSE = 1 ]; then
  # The stored detections must be what this build gives.
  check="$OUT/reuse-check"
  $tod detect --model "$OUT/ours4.todm" --input "$OUT/data" --split test --out "$check" --force > /dev/null
  for f in "$check"/*_boxes.json "$check"/*_prob.png; do
    if ! cmp -s "$f" "$OUT/det-ours4/$(basename "$f")"; then
      echo "--reuse: $(basename "$f") differs from $OUT/det-ours4; run without --reuse" >&2
      exit 1
    fi
  done
  echo "--reuse: this build reproduces the stored Ours@4 detections"
else
  : > "$OUT/times.txt"
fi
for k in 1 2 3 4; do train "ours$k" --layers $k --ucm; done
train baseline --layers 1 --plain-edges
train ours4-up --layers 4 --shifts 0,0,0,1 --ucm
train ours4-release --layers 4 --fusion release --ucm
train ours4-noucm --layers 4
train ours4-half --layers 4 --shifts -1,0,0,0 --ucm
train ours4-lp --layers 4 --shifts -1,0,0,0 --ucm --layer-prior
train ours4-aff --layers 4 --shifts -1,0,0,0 --ucm --ucm-affinity --layer-prior
train ours4-floor --layers 4 --shifts -1,0,0,0 --ucm --layer-prior --fused-floor
train ours1-floor --layers 1 --ucm --fused-floor
train shipped --layers 4 --shifts -1,0,0,0 --ucm --layer-prior --limit 48
for k in 1 2 3 4; do evaluate "ours$k" "ours$k"; done
evaluate baseline baseline
evaluate ours4-up ours4-up
evaluate ours4-release ours4-release
evaluate ours4-noucm ours4-noucm
evaluate ours4-half ours4-half
evaluate ours4-lp ours4-lp
evaluate ours4-aff ours4-aff
evaluate ours4-floor ours4-floor
evaluate ours1-floor ours1-floor
evaluate shipped shipped
evaluate ours4-float ours4 --float
evaluate ours4-proposals ours4 --boxes proposals
evaluate baseline-proposals baseline --boxes proposals
if [ -f "$REAL" ] && { [ $REUSE = 0 ] || [ ! -d "$OUT/real" ]; }; then
  $tod detect --model "$OUT/ours4.todm" --input "$REAL" --out "$OUT/real" --resize --force
fi
RAYON_NUM_THREADS=1 $tod bench --model "$OUT/ours4.todm" --runs 2 | tee "$OUT/bench.txt"
RAYON_NUM_THREADS=1 $tod bench --model "$OUT/ours4-half.todm" --runs 2 | tee "$OUT/bench-half.txt"
RAYON_NUM_THREADS=1 $tod bench --model "$OUT/ours4-lp.todm" --runs 2 | tee "$OUT/bench-lp.txt"
RAYON_NUM_THREADS=1 $tod bench --model "$OUT/shipped.todm" --runs 2 | tee "$OUT/bench-shipped.txt"

runs=()
for k in 1 2 3 4; do runs+=(--run "Ours@$k=$OUT/eval-ours$k"); done
runs+=(--run "Baseline (1 layer, edges, Edge Boxes, same regressor)=$OUT/eval-baseline")
runs+=(--run "Ours@4, float reference=$OUT/eval-ours4-float")
$tod results-table "${runs[@]}" --compare "Ours@4,Ours@4, float reference" --out "$OUT/tables.md" --force
$tod results-table --run "Ours@4 proposals (before the regressor)=$OUT/eval-ours4-proposals" \
  --run "Baseline proposals=$OUT/eval-baseline-proposals" --out "$OUT/proposal-tables.md" --force

$tod results-table --run "Ours@4=$OUT/eval-ours4" \
  --run "Ours@4, farthest layer upscaled x2 (--shifts 0,0,0,1)=$OUT/eval-ours4-up" \
  --run "Ours@4, release fusion (--fusion release)=$OUT/eval-ours4-release" \
  --run "Ours@4, U from the boundary's fused strength (no --ucm)=$OUT/eval-ours4-noucm" \
  --run "Ours@4, nearest layer at half scale (--shifts -1,0,0,0)=$OUT/eval-ours4-half" \
  --run "Ours@4, nearest layer at half scale, per-layer size prior (--shifts -1,0,0,0 --layer-prior)=$OUT/eval-ours4-lp" \
  --run "the same, UCM by the forest's affinities (--ucm-affinity)=$OUT/eval-ours4-aff" \
  --run "Ours@4, half scale, per-layer prior, fused floor (--fused-floor)=$OUT/eval-ours4-floor" \
  --run "Ours@4, half scale, per-layer prior, first 48 training frames (the shipped bundle)=$OUT/eval-shipped" \
  --run "Ours@1, fused floor (--layers 1 --fused-floor)=$OUT/eval-ours1-floor" \
  --out "$OUT/variant-tables.md" --force

cp "$OUT/eval-ours4/roc.png" docs/results-roc-ours4.png
cp "$OUT/eval-ours4/recall_vs_iou.png" docs/results-recall-ours4.png
first=$(ls "$OUT/det-ours4" | grep '_overlay.png$' | head -1)
cp "$OUT/det-ours4/$first" docs/results-overlay-synth.png
if [ -d "$OUT/real" ]; then
  real=$(ls "$OUT/real" | grep '_overlay.png$' | head -1)
  cp "$OUT/real/$real" docs/results-overlay-real.png
  cp "$OUT/real/${real%_overlay.png}_prob.png" docs/results-prob-real.png
fi

{
  echo "# Results of the multi-layer pipeline"
  echo
  if [ $REUSE = 1 ]; then
    echo "Regenerated by \`bash scripts/results.sh --reuse\` ($(date -u +%Y-%m-%d), $(nproc) cores:"
    echo "the bundles and evaluations of the last full run, checked to be reproduced by this"
    echo "build, any bundle missing from it trained and evaluated now, and a new \`tod bench\`)."
    echo "Benchmark: \`tod synth\` with the default scene config"
  else
    echo "Regenerated by \`bash scripts/results.sh\` ($(date -u +%Y-%m-%d), $(nproc) cores;"
    echo "$((SECONDS - start)) s). Benchmark: \`tod synth\` with the default scene config"
  fi
  echo "(configs/synth-default.toml), seed $SEED, $TRAIN training and $TEST test frames at"
  echo "2048x1024; test scenes never appear in training. Edge forest: \`$EDGES\`."
  if cmp -s "$OUT/shipped.todm" models/tod-default.todm; then
    echo "The shipped \`models/tod-default.todm\` is byte-identical to the bundle trained here as"
    echo "\"Ours@4, half scale, per-layer prior, first 48 training frames\" (\`--limit 48\`)."
  else
    echo "The shipped \`models/tod-default.todm\` differs from every bundle trained here."
  fi
  echo
  echo "## Pixel and box metrics (fixed-point core unless marked)"
  echo
  cat "$OUT/tables.md"
  echo
  echo "## Variants of Ours@4: the farthest layer upscaled x2, the release's fusion, no UCM, R_1 at half scale (with and without the per-layer size prior, and that with the UCM by affinity)"
  echo
  cat "$OUT/variant-tables.md"
  echo
  echo "## The proposal stage alone (pooled Edge Boxes by objectness, before the regressor)"
  echo
  cat "$OUT/proposal-tables.md"
  echo
  echo "![ROC of Ours@4](results-roc-ours4.png) ![Recall vs IoU of Ours@4](results-recall-ours4.png)"
  echo
  echo "Overlay of a synthetic test frame (Ours@4): ![](results-overlay-synth.png)"
  echo
  if [ -d "$OUT/real" ]; then
    echo "The real road frame (resized to 2048x1024, Ours@4): overlay and probability map"
    echo
    echo "![](results-overlay-real.png) ![](results-prob-real.png)"
    echo
  fi
  echo "## Speed and memory (tod bench, one thread, Ours@4, 2048x1024)"
  echo
  echo '```'
  cat "$OUT/bench.txt"
  echo '```'
  echo
  echo "The variant with the nearest layer at half scale (\`--shifts -1,0,0,0\`), same frame:"
  echo
  echo '```'
  grep -E "^(shared|L1 |frame |scratch|then, |or, for)" "$OUT/bench-half.txt"
  echo '```'
  echo
  echo "That variant with the per-layer size prior (\`--shifts -1,0,0,0 --layer-prior\`), same"
  echo "frame:"
  echo
  echo '```'
  cat "$OUT/bench-lp.txt"
  echo '```'
  echo
  echo "The same configuration trained on the first 48 training frames (smaller regions and size"
  echo "limits: the shipped \`models/tod-default.todm\`), same frame:"
  echo
  echo '```'
  cat "$OUT/bench-shipped.txt"
  echo '```'
  echo
  echo "## Training layers and times"
  echo
  echo '```'
  for k in 1 2 3 4; do echo "Ours@$k:"; grep -E "layer|trained|classifier" "$OUT/ours$k.train.txt"; done
  echo "Ours@4, nearest layer at half scale:"; grep -E "layer|trained|classifier" "$OUT/ours4-half.train.txt"
  echo "Ours@4, nearest layer at half scale, per-layer size prior:"; grep -E "layer|trained|classifier" "$OUT/ours4-lp.train.txt"
  echo "The same on the first 48 training frames (the shipped bundle):"; grep -E "layer|trained|classifier" "$OUT/shipped.train.txt"
  cat "$OUT/times.txt"
  echo '```'
  echo
  if [ -f docs/results-notes.md ]; then cat docs/results-notes.md; fi
} > docs/results.md
echo "docs/results.md written ($((SECONDS - start)) s)"
