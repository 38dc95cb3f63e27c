#!/usr/bin/env bash
# The core's edge detector against OpenCV's (ximgproc `StructuredEdgeDetection`) with the same
# trees, on the BSDS500 test images, one thread: `bash scripts/opencv-edges.sh`. The numbers
# are in docs/edges.md, "Against OpenCV".
#
# Installs opencv-contrib-python-headless and numpy from PyPI into a venv under $OUT (default
# out/opencv) on first use, writes the shipped forest as an OpenCV model (example
# `opencv_model`), times OpenCV (scripts/opencv_edges.py) and the core (example
# `edges_timing`) image by image, and scores OpenCV's maps with `tod eval-edges`. OpenCV has
# no sharpening and no thinning in `detectEdges`, so the like-for-like row of the core is
# sharpening 0, unthinned. Takes about 5 minutes. Not part of the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${OUT:-out/opencv}
BSDS=${BSDS:-../shared/data/bsds500}
MODEL=${MODEL:-models/edges-bsds.todm}
IMAGES="$BSDS/images/test"
[ -d "$IMAGES" ] || { echo "$IMAGES: no such folder (set BSDS)" >&2; exit 1; }
mkdir -p "$OUT"
if [ ! -x "$OUT/venv/bin/python" ]; then
  python3 -m venv "$OUT/venv"
  "$OUT/venv/bin/pip" install -q opencv-contrib-python-headless numpy
fi
cargo build --release -q -p tod-host --bin tod --example opencv_model --example edges_timing
./target/release/examples/opencv_model "$MODEL" "$OUT/forest.yml"
"$OUT/venv/bin/python" scripts/opencv_edges.py "$OUT/forest.yml" "$IMAGES" "$OUT/maps" \
  | tee "$OUT/opencv.txt"
: > "$OUT/core.txt"
for run in "0 unthinned" "0 thin" "1 thin" "2 thin"; do
  # shellcheck disable=SC2086
  ./target/release/examples/edges_timing "$MODEL" "$IMAGES" $run | tee -a "$OUT/core.txt"
done
./target/release/tod eval-edges --bsds "$BSDS" --split test --predictions "$OUT/maps" \
  --out "$OUT/eval" --force | grep -E "^\| (ODS|OIS) \||^AP"
