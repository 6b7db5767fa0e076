#!/usr/bin/env bash
# Builds the libFuzzer targets of fuzz/ with clang (-fsanitize=fuzzer,
# address,undefined; the library instrumented too) and fuzzes each one for a
# bounded time, starting from the seed corpus in fuzz/corpus/<target>/.
# New inputs go to a scratch corpus in the build tree (the repository's seeds
# are only read); crash / leak / timeout reproducers to
# <build>/artifacts/<target>/. Exits non-zero if any target found a crash.
#
# Environment knobs (all optional):
#   AE_FUZZ_SECONDS=N     seconds per target (default 60)
#   AE_FUZZ_TARGETS="a b" targets to run (default: every one built)
#   AE_FUZZ_BUILD=DIR     build tree (default <repo>/build-fuzz)
#   AE_FUZZ_JOBS=N        build jobs (default 2)
#   AE_FUZZ_RSS_MB=N      libFuzzer -rss_limit_mb (default 4096)
#   AE_FUZZ_MALLOC_MB=N   libFuzzer -malloc_limit_mb (default AE_FUZZ_RSS_MB)
#   AE_FUZZ_FLAGS="..."   extra libFuzzer flags
# Reproduce a crash: <build>/fuzz/<target> <artifact>, or, in any ordinary
# build, <build>/fuzz/<target>_replay <artifact>.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BUILD="${AE_FUZZ_BUILD:-$ROOT/build-fuzz}"
SECONDS_EACH="${AE_FUZZ_SECONDS:-60}"
JOBS="${AE_FUZZ_JOBS:-2}"
RSS_MB="${AE_FUZZ_RSS_MB:-4096}"
MALLOC_MB="${AE_FUZZ_MALLOC_MB:-$RSS_MB}"
# -gline-tables-only, not -g: clang 14 crashes (segfault in instruction
# selection) on lib/batch/batch_avx512.c with full debug info at -O1 and above.
SAN="-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer -gline-tables-only"

cmake -S "$ROOT" -B "$BUILD" -G Ninja \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1" \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1" \
  -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_C_FLAGS="$SAN" -DCMAKE_CXX_FLAGS="$SAN" \
  -DAE_SANITIZE=ON -DAE_TSAN=OFF -DAE_BUILD_FUZZERS=ON \
  -DAE_BUILD_TESTS=OFF -DAE_BUILD_BENCH=OFF -DAE_BUILD_EXAMPLES=OFF >/dev/null

ALL=()
BUILT="$(ninja -C "$BUILD" -t targets all 2>/dev/null || true)"
for src in "$ROOT"/fuzz/fuzz_*.c; do
  t="$(basename "$src" .c)"
  if grep -q "^fuzz/$t:" <<< "$BUILT"; then ALL+=("$t"); fi
done
read -r -a TARGETS <<< "${AE_FUZZ_TARGETS:-${ALL[*]}}"
cmake --build "$BUILD" --parallel "$JOBS" --target "${TARGETS[@]}"

export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}allocator_may_return_null=1:detect_leaks=1"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:+$UBSAN_OPTIONS:}halt_on_error=1:print_stacktrace=1"
export TMPDIR="${TMPDIR:-/tmp}"

FAILED=()
for t in "${TARGETS[@]}"; do
  work="$BUILD/corpus/$t"
  art="$BUILD/artifacts/$t"
  mkdir -p "$work" "$art"
  echo "==== [fuzz.sh] $t for ${SECONDS_EACH}s"
  set +e
  "$BUILD/fuzz/$t" -max_total_time="$SECONDS_EACH" -rss_limit_mb="$RSS_MB" \
    -malloc_limit_mb="$MALLOC_MB" -timeout=30 -print_final_stats=1 \
    -artifact_prefix="$art/" ${AE_FUZZ_FLAGS:-} "$work" "$ROOT/fuzz/corpus/$t" \
    > "$BUILD/$t.log" 2>&1
  rc=$?
  set -e
  grep -E "^(#[0-9]+ +DONE|stat::number_of_executed_units|stat::peak_rss_mb)" "$BUILD/$t.log" || true
  if [ "$rc" -ne 0 ]; then
    FAILED+=("$t")
    echo "[fuzz.sh] $t FAILED (exit $rc); log $BUILD/$t.log; artifacts:"
    ls -1 "$art" || true
    # The report itself (CI shows this output, not the log): what failed,
    # where, and each reproducer of at most 16 KiB in base64.
    grep -m1 -A40 -E "ERROR: |invariant failed" "$BUILD/$t.log" | head -45 || true
    for a in "$art"/*; do
      [ -f "$a" ] && [ "$(stat -c %s "$a")" -le 16384 ] || continue
      echo "[fuzz.sh] $(basename "$a") in base64:"; base64 -w0 "$a"; echo
    done
  fi
done
if [ "${#FAILED[@]}" -ne 0 ]; then
  echo "[fuzz.sh] crashes in: ${FAILED[*]}"
  exit 1
fi
echo "[fuzz.sh] no crash in ${TARGETS[*]} (${SECONDS_EACH}s each)"
