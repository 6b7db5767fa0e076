#!/usr/bin/env bash
# The main job: installs what it needs, builds the example renderer, renders
# the default interior (a room lit only through two windows, sun-and-sky map)
# in classical and adaptive modes at equal time, and prints the error ratio,
# the effective speedup, and where the images and plots are. Works by itself
# on a bare Debian 12 (scripts/install-deps.sh, a venv for numpy/matplotlib).
#
# Usage: scripts/main_job.sh [SECONDS]     (equal-time budget per mode, default 20)
# Environment: AE_MAIN_JOB_BUILD (build tree, default build-render),
#              AE_MAIN_JOB_OUT (outputs, default out/main_job).
set -euo pipefail
cd "$(dirname "$0")/.."

SECONDS_PER_MODE="${1:-20}"
BUILD="${AE_MAIN_JOB_BUILD:-build-render}"
OUT="${AE_MAIN_JOB_OUT:-out/main_job}"
START=$SECONDS

bash scripts/install-deps.sh
bash scripts/python-venv.sh "$BUILD/venv" numpy matplotlib

echo "main_job: building ae_render (Release) in $BUILD"
cmake -S . -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$BUILD" -j"$(nproc)" --target ae_render

# Reference (cached under $OUT/ref), the error-vs-time ladder for the
# effective speedup, and the equal-time pair; one line per render as it ends.
# The full log, with the renderer's own output, goes to $OUT.log.
mkdir -p "$OUT"
echo "main_job: rendering (reference, then the 2-16 spp ladder of each mode, then ${SECONDS_PER_MODE} s per mode)"
"$BUILD/venv/bin/python" -u bench/time_vs_error/time_vs_error.py --build "$BUILD" --out "$OUT" \
  --scenes interior --direct "" --modes classical,adaptive --ladder 2,4,8,16 --ref-spp 256 \
  --equal-time "$SECONDS_PER_MODE" | tee "$OUT.log" | grep --line-buffered -E "^(\[time_vs_error\]|equal time|effective_speedup)"

echo
echo "main_job: images: $OUT/renders/interior_classical_equal${SECONDS_PER_MODE}s.png and"
echo "          $OUT/renders/interior_adaptive_equal${SECONDS_PER_MODE}s.png (EXR beside them)"
echo "main_job: plots:  $OUT/equal_time_interior.png (equal-time images side by side),"
echo "          $OUT/error_vs_time_interior.png, $OUT/crops_interior.png"
echo "main_job: table:  $OUT/results.md, JSON: $OUT/results.json"
echo "main_job: done in $((SECONDS - START)) s"
