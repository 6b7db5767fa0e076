#!/usr/bin/env bash
# The main job: builds the example renderer, renders the default interior
# (a room lit only through two windows, sun-and-sky map) in classical and
# adaptive modes at equal time, and prints the error ratio, the effective
# speedup, and where the images and plots are.
#
# Usage: scripts/main_job.sh [SECONDS]     (equal-time budget per mode, default 20)
# Environment: AE_MAIN_JOB_BUILD (build tree, default build-render),
#              AE_MAIN_JOB_OUT (outputs, default out/main_job).
# Needs the Debian packages of scripts/install-deps.sh and Python 3 with
# numpy and matplotlib (installed with pip when missing).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_MODE="${1:-20}"
BUILD="${AE_MAIN_JOB_BUILD:-build-render}"
OUT="${AE_MAIN_JOB_OUT:-out/main_job}"

scripts/install-deps.sh
if ! python3 -c "import numpy, matplotlib" 2>/dev/null; then
  echo "main_job: installing numpy and matplotlib with pip"
  python3 -m pip install --quiet numpy matplotlib
fi

cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j"$(nproc)" --target ae_render

# Reference (cached under $OUT/ref), the error-vs-time ladder for the
# effective speedup, and the equal-time pair. The full log goes to $OUT.log.
mkdir -p "$OUT"
python3 bench/time_vs_error/time_vs_error.py --build "$BUILD" --out "$OUT" \
  --scenes interior --direct "" --modes classical,adaptive --ladder 2,4,8,16 --ref-spp 256 \
  --equal-time "$SECONDS_PER_MODE" | tee "$OUT.log" | grep -E "^(equal time|effective_speedup|\[time_vs_error\] equal)"

echo
echo "main_job: images: $OUT/renders/interior_classical_equal${SECONDS_PER_MODE}s.png and"
echo "          $OUT/renders/interior_adaptive_equal${SECONDS_PER_MODE}s.png (EXR beside them)"
echo "main_job: plots:  $OUT/equal_time_interior.png (equal-time images side by side),"
echo "          $OUT/error_vs_time_interior.png, $OUT/crops_interior.png"
echo "main_job: table:  $OUT/results.md, JSON: $OUT/results.json"
