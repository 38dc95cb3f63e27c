#!/usr/bin/env bash
# Accuracy regression check of a bundle on the small CI benchmark (docs/regression.md):
# 4 synthetic 2048x1024 test frames of seed 2028 (generated here, deterministic) and the real
# frame ../shared/data/road-frames/01_Hanns_Klemm_Str_45_000000_000270_leftImg8bit.jpg
# (TOD_DATA overrides ../shared/data), detected with the bundle, evaluated and compared with
# tests/baselines/default/metrics.json. Exit status 1 when a metric is worse than its
# tolerance (the table is printed and written to target/regression/eval/comparison.md).
#
#   bash scripts/regression.sh                       # the check (scripts/test.sh runs it)
#   bash scripts/regression.sh --update              # regenerate the baseline (after an
#                                                    # intended change or a retrained bundle)
#   bash scripts/regression.sh --model X.todm --allow-other-bundle   # compare another bundle
#
# Any other arguments go to `tod eval` (e.g. --tolerance 0.02, --tolerances FILE.toml).
set -euo pipefail
cd "$(dirname "$0")/.."

MODEL=models/tod-default.todm
BASELINE=tests/baselines/default
OUT=target/regression
SEED=2028
FRAMES=4
UPDATE=0
EXTRA=()
while [ $# -gt 0 ]; do
    case "$1" in
        --update) UPDATE=1 ;;
        --model) MODEL="$2"; shift ;;
        --out) OUT="$2"; shift ;;
        *) EXTRA+=("$1") ;;
    esac
    shift
done

DATA="${TOD_DATA:-../shared/data}"
REAL="$DATA/road-frames/01_Hanns_Klemm_Str_45_000000_000270_leftImg8bit.jpg"
if [ ! -f "$REAL" ]; then
    echo "regression: the benchmark's real frame $REAL is missing;" \
         "the project's data lives in ../shared/data (set TOD_DATA=/path/to/data)" >&2
    exit 1
fi
BENCH="synth-seed${SEED}-test${FRAMES}-2048x1024+real-01_Hanns_Klemm_Str_45_000000_000270"

SECONDS=0
cargo build --release -q -p tod-host
TOD=target/release/tod
rm -rf "$OUT"
"$TOD" synth --out "$OUT/data" --test "$FRAMES" --seed "$SEED"
"$TOD" detect --model "$MODEL" --input "$OUT/data" --split test --out "$OUT/pred"
"$TOD" detect --model "$MODEL" --input "$REAL" --resize --out "$OUT/pred" --force
EVAL=("$TOD" eval --dataset "$OUT/data" --split test --predictions "$OUT/pred"
      --out "$OUT/eval" --bundle "$MODEL" --benchmark "$BENCH" --unlabeled "$REAL")
if [ "$UPDATE" = 1 ]; then
    "${EVAL[@]}" "${EXTRA[@]}" > "$OUT/eval.log"
    rm -rf "$BASELINE"
    mkdir -p "$BASELINE"
    cp "$OUT/eval/metrics.json" "$OUT/eval/metrics.md" "$BASELINE/"
    cp -r "$OUT/eval/thumbs" "$BASELINE/thumbs"
    echo "regression: baseline of $MODEL on $BENCH written to $BASELINE (commit it)"
else
    status=0
    "${EVAL[@]}" --baseline "$BASELINE/metrics.json" "${EXTRA[@]}" || status=$?
    echo "regression: ${SECONDS} s (build check, synth, detect, eval, comparison)"
    exit $status
fi
