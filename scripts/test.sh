#!/usr/bin/env bash
# THE one command that runs every test of adaptenv, and what CI runs. It first
# installs what the tests need (scripts/install-deps.sh, a no-op when all is
# there), so it works by itself on a bare Debian 12. Exits non-zero on the
# first failure.
#
# Trees (all git-ignored, reused between runs so a second run is incremental):
#   build/        gcc, Release: build everything, run ctest, build the API reference
#   build-asan/   gcc, -DAE_SANITIZE=ON (ASan+UBSan), asserts on: build, run ctest
#   build-clang/  clang, -DAE_WERROR=ON: build every target warning-free, NO tests.
#                 The clang tree only builds: the tests already run twice with
#                 gcc (optimised and sanitized); what clang adds is its warning
#                 set, which is a compile-time property, so running the suite a
#                 third time would cost minutes and find nothing new.
#   build-tsan/   gcc, -DAE_TSAN=ON: the concurrent-learning and stress tests only
#   build-fuzz/   clang libFuzzer+ASan+UBSan: scripts/fuzz.sh, every target for
#                 AE_FUZZ_SECONDS (default 60) seconds
#   build/venv/   the Python bindings: venv, pip install (bundled C build in
#                 build/python-lib), pytest, the example (also with AE_TEST_QUICK=1)
#   bindings/rust/target/  the Rust bindings: cargo test, cargo doc, the example
#                 (also with AE_TEST_QUICK=1)
#
# Environment knobs (all optional):
#   AE_TEST_BUILD_PREFIX=DIR  tree names become DIR, DIR-asan, DIR-clang
#                             (default: <repo>/build)
#   AE_TEST_QUICK=1           only the Release tree (for a fast local loop)
#   AE_TEST_JOBS=N            parallel build/test jobs (default 2)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PREFIX="${AE_TEST_BUILD_PREFIX:-$ROOT/build}"
JOBS="${AE_TEST_JOBS:-2}"

# Sanitizer runtime settings: stop at the first report, with a stack trace.
export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}halt_on_error=1:print_stacktrace=1:detect_leaks=1"
export UBSAN_OPTIONS="${UBSAN_OPTIONS:+$UBSAN_OPTIONS:}halt_on_error=1:print_stacktrace=1"
# PoCL and LLVM keep allocations alive until exit: not ours to report.
export LSAN_OPTIONS="${LSAN_OPTIONS:+$LSAN_OPTIONS:}suppressions=$ROOT/tests/lsan.supp"

START=$SECONDS
SUMMARY=()

# step NAME COMMAND...: runs one step, records its time; set -e stops on failure.
step() {
  local name="$1"; shift
  local t0=$SECONDS
  echo
  echo "==== [test.sh] $name"
  if "$@"; then
    SUMMARY+=("ok    $(printf '%4d' $((SECONDS - t0)))s  $name")
  else
    local rc=$?
    SUMMARY+=("FAIL  $(printf '%4d' $((SECONDS - t0)))s  $name")
    print_summary
    echo "[test.sh] FAILED at step: $name (exit $rc)" >&2
    exit "$rc"
  fi
}

print_summary() {
  echo
  echo "==== [test.sh] summary ($((SECONDS - START)) s in all)"
  printf '  %s\n' "${SUMMARY[@]}"
}

# configure DIR ARGS...: (re)configure a Ninja tree. Every option is given
# explicitly (ARGS override), so a tree reused with other cache values still
# builds and tests everything.
configure() {
  local dir="$1"; shift
  cmake -S "$ROOT" -B "$dir" -G Ninja \
    -DAE_BUILD_TESTS=ON -DAE_BUILD_BENCH=ON -DAE_BUILD_EXAMPLES=ON \
    -DAE_SANITIZE=OFF -DAE_TSAN=OFF -DAE_WERROR=OFF "$@"
}
build() { cmake --build "$1" --parallel "$JOBS"; }
run_ctest() {
  ctest --test-dir "$1" --output-on-failure --parallel "$JOBS" --no-tests=error
}

# ---- 0. what the tests need --------------------------------------------------
step "install dependencies (scripts/install-deps.sh)" bash "$ROOT/scripts/install-deps.sh"
# rustup's default place, for shells that did not source its profile.
if ! command -v cargo >/dev/null 2>&1 && [ -x "$HOME/.cargo/bin/cargo" ]; then
  export PATH="$HOME/.cargo/bin:$PATH"
fi

# ---- 1. gcc Release ---------------------------------------------------------
REL="$PREFIX"
step "configure gcc Release ($REL)" configure "$REL" \
  -DCMAKE_BUILD_TYPE=Release -DCMAKE_C_COMPILER=gcc -DCMAKE_CXX_COMPILER=g++
step "build gcc Release" build "$REL"
step "ctest gcc Release" run_ctest "$REL"
step "API reference (Doxygen, warnings as errors)" cmake --build "$REL" --target ae_docs

if [ "${AE_TEST_QUICK:-0}" != "1" ]; then
  # ---- 2. gcc ASan+UBSan ------------------------------------------------------
  # -O1 -g without NDEBUG: readable stack traces, assert() active, still fast.
  ASAN="$PREFIX-asan"
  step "configure gcc ASan+UBSan ($ASAN)" configure "$ASAN" \
    -DAE_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_C_FLAGS_RELWITHDEBINFO="-O1 -g" -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g" \
    -DCMAKE_C_COMPILER=gcc -DCMAKE_CXX_COMPILER=g++
  step "build gcc ASan+UBSan" build "$ASAN"
  step "ctest gcc ASan+UBSan" run_ctest "$ASAN"

  # ---- 3. clang -Werror (build only, see the header) ---------------------------
  CLANG="$PREFIX-clang"
  step "configure clang -Werror ($CLANG)" configure "$CLANG" \
    -DAE_WERROR=ON -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++
  step "build clang -Werror (all targets)" build "$CLANG"

  # ---- 4. ThreadSanitizer: concurrent learning and the stress test -------------
  # Only the tests that run many threads at once (the rest run in the trees above).
  TSAN="$PREFIX-tsan"
  step "configure gcc TSan ($TSAN)" configure "$TSAN" \
    -DAE_TSAN=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo -DAE_WITH_OPENEXR=OFF \
    -DAE_BUILD_EXAMPLES=OFF -DAE_BUILD_BENCH=OFF \
    -DCMAKE_C_COMPILER=gcc -DCMAKE_CXX_COMPILER=g++
  step "build TSan tests" cmake --build "$TSAN" --parallel "$JOBS" \
    --target test_light_grid_threads test_stress
  step "ctest TSan (concurrent learning, stress)" env TSAN_OPTIONS=halt_on_error=1 \
    ctest --test-dir "$TSAN" -R '^(test_light_grid_threads|test_stress)$' \
    --output-on-failure --no-tests=error

  # ---- 5. fuzzing: every libFuzzer target for a bounded time (clang) -----------
  # The corpora also replay as ordinary ctest tests in the trees above.
  step "fuzz (${AE_FUZZ_SECONDS:-60} s per target)" \
    env AE_FUZZ_BUILD="$PREFIX-fuzz" "$ROOT/scripts/fuzz.sh"
fi

# ---- 6. language bindings --------------------------------------
# Python (bindings/python, cffi): a virtual environment under the Release tree
# ($REL/venv) gets cffi, numpy, pytest, matplotlib and mitsuba; `pip install` of the
# package builds the C library itself (bundled CMake build, in
# $REL/python-lib), exactly as a user's `pip install ./bindings/python` does;
# then pytest (its exit code 5, no test collected, fails the step) and the
# example script (PNG into $REL/python-out).
PY_VENV="$REL/venv"
py_venv() {
  bash "$ROOT/scripts/python-venv.sh" "$PY_VENV" cffi numpy pytest matplotlib setuptools wheel mitsuba
}
py_install() {
  ADAPTENV_BUILD_DIR="$REL/python-lib" "$PY_VENV/bin/python" -m pip install -q \
    --disable-pip-version-check --no-build-isolation --no-deps "$ROOT/bindings/python"
}
py_test() {
  local rc=0
  # The Mitsuba tests must run here, not skip (libllvm19 is in install-deps.sh).
  (cd "$ROOT/bindings/python" && ADAPTENV_REQUIRE_MITSUBA=1 \
    "$PY_VENV/bin/python" -m pytest -q -p no:cacheprovider tests) || rc=$?
  if [ "$rc" -eq 5 ]; then echo "[test.sh] pytest collected no tests" >&2; return 1; fi
  return "$rc"
}
py_example() {
  "$PY_VENV/bin/python" "$ROOT/bindings/python/examples/light_grid_demo.py" "$REL/python-out"
}
step "python venv ($PY_VENV)" py_venv
step "pip install bindings/python" py_install
step "pytest bindings/python" py_test
step "python example light_grid_demo" py_example
#
# Rust (bindings/rust, a cargo workspace with its Cargo.lock): adaptenv-sys
# builds the C library itself through the CMake project (cmake crate, Release,
# static) into bindings/rust/target/, exactly as a user's `cargo build` does.
# ADAPTENV_REQUIRE_BINDGEN=1: the test that regenerates src/bindings.rs with
# bindgen and compares must run (libclang-dev is in install-deps.sh), never skip.
RUST_WS="$ROOT/bindings/rust"
cargo_ws() {
  local sub="$1"; shift
  (cd "$RUST_WS" && ADAPTENV_REQUIRE_BINDGEN=1 cargo "$sub" --locked "$@")
}
rust_doc() {
  (cd "$RUST_WS" && RUSTDOCFLAGS="${RUSTDOCFLAGS:+$RUSTDOCFLAGS }-D warnings" \
    cargo doc --workspace --no-deps)
}
step "cargo test bindings/rust" cargo_ws test --workspace
step "cargo test bindings/rust (exr feature)" cargo_ws test -p adaptenv --features exr --test exr
step "cargo doc bindings/rust" rust_doc
step "cargo run --example sky_light" cargo_ws run -p adaptenv --example sky_light -- --samples 20000

print_summary
echo "[test.sh] all steps passed"
