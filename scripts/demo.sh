#!/usr/bin/env bash
# Installs the dependencies, builds adaptenv (Release, in build/) and runs the
# example ae_sample_map, which writes out/sample_map.png; prints where it is.
#
# Usage: scripts/demo.sh [extra ae_sample_map options]
#   AE_DEMO_BUILD_DIR=DIR   build tree to use (default: <repo>/build)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${AE_DEMO_BUILD_DIR:-$ROOT/build}"
OUT_DIR="$ROOT/out"
PNG="$OUT_DIR/sample_map.png"
JOBS="${AE_DEMO_JOBS:-2}"

bash "$ROOT/scripts/install-deps.sh"

echo "demo: configuring and building Release in $BUILD"
cmake -S "$ROOT" -B "$BUILD" -G Ninja -DCMAKE_BUILD_TYPE=Release -DAE_BUILD_EXAMPLES=ON
cmake --build "$BUILD" --parallel "$JOBS" --target ae_sample_map

EXE="$(find "$BUILD" -type f -name ae_sample_map -perm -u+x -print -quit)"
if [ -z "$EXE" ]; then
  echo "demo: ae_sample_map was not built (looked under $BUILD)" >&2
  exit 1
fi

mkdir -p "$OUT_DIR"
rm -f "$PNG"
echo "demo: running $EXE --out $PNG $*"
"$EXE" --out "$PNG" "$@"

if [ ! -s "$PNG" ]; then
  echo "demo: ae_sample_map did not write $PNG" >&2
  exit 1
fi
echo
echo "demo: the PNG is at $PNG"
