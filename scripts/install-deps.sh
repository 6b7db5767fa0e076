#!/usr/bin/env bash
# Installs every Debian package that adaptenv's build, tests, benchmarks and
# examples use, on a bare Debian 12 as well as on a developer's machine.
# Idempotent and non-interactive: when every package is already installed it
# does nothing (no `apt-get update`), so a second run takes a second.
# scripts/test.sh and scripts/main_job.sh call it first; it needs root or sudo
# only when something is missing.
#
# Usage: scripts/install-deps.sh
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive

# ---- core build and tests ------------------------------------------------
CORE_PACKAGES=(
  ca-certificates    # HTTPS for pip and cargo
  cmake
  ninja-build
  make               # CMake's default generator, used by adaptenv-sys's build script
  pkg-config
  gcc
  g++
  binutils           # readelf and nm for the package tests
  clang              # warning-free build check, libFuzzer
  libclang-rt-14-dev # clang's sanitizer and fuzzer runtimes
  libopenexr-dev     # adaptenv_exr (OpenEXRCore C API)
  libstb-dev         # stb_image / stb_image_write (examples, tests)
)

# ---- examples, OpenCL, bindings ---------------------------------------------
EXTRA_PACKAGES=(
  libembree-dev        # examples/ renderer (Embree 3)
  pocl-opencl-icd      # OpenCL CPU device for the OpenCL backend's tests
  ocl-icd-opencl-dev   # OpenCL ICD loader (OpenCL::OpenCL)
  opencl-headers
  clinfo
  libtinyobjloader-dev # OBJ scenes for the examples
  libclang-dev         # bindings/rust: bindgen regenerates adaptenv-sys's bindings in its test
  python3              # bindings/python, the benchmarks' scripts
  python3-dev          # Python.h for the cffi extension
  python3-venv         # the project's virtual environments (Debian refuses system-wide pip)
  doxygen              # the API reference (ae_docs), built with warnings as errors by test.sh
  libllvm19            # Mitsuba 3's LLVM variants (Dr.Jit aborts with Debian's LLVM 15)
)

PACKAGES=("${CORE_PACKAGES[@]}" "${EXTRA_PACKAGES[@]}")

# install_packages PKG...: installs those of PKG that are not installed yet.
install_packages() {
  local missing=() pkg status
  for pkg in "$@"; do
    status=$(dpkg-query -W -f='${db:Status-Status}' "$pkg" 2>/dev/null || true)
    [ "$status" = "installed" ] || missing+=("$pkg")
  done
  if [ "${#missing[@]}" -eq 0 ]; then
    return 0
  fi
  local sudo=()
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
      sudo=(sudo -E)
    else
      echo "install-deps: not root and no sudo; install these packages: ${missing[*]}" >&2
      exit 1
    fi
  fi
  echo "install-deps: installing ${missing[*]}"
  "${sudo[@]}" apt-get update -q
  "${sudo[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}" </dev/null
}

install_packages "${PACKAGES[@]}"
echo "install-deps: all ${#PACKAGES[@]} Debian packages installed"

# ---- Rust -----------------------------------------------------------------
# bindings/rust needs Rust 1.85 or newer (edition 2024). A rustup toolchain
# (on PATH or in ~/.cargo/bin) is used when there is one; otherwise Debian 12's
# cargo-web / rustc-web (a current Rust, kept up to date by Debian security
# updates, installed as /usr/bin/cargo and /usr/bin/rustc) is installed.
if [ -x "$HOME/.cargo/bin/cargo" ]; then export PATH="$HOME/.cargo/bin:$PATH"; fi
rust_ok() {
  command -v cargo >/dev/null 2>&1 || return 1
  local v
  v=$(cargo --version 2>/dev/null | sed -n 's/^cargo \([0-9]*\)\.\([0-9]*\).*/\1 \2/p')
  [ -n "$v" ] || return 1
  set -- $v
  [ "$1" -gt 1 ] || [ "$2" -ge 85 ]
}
if ! rust_ok; then
  install_packages cargo-web rustc-web
  rust_ok || { echo "install-deps: cargo 1.85 or newer is still missing" >&2; exit 1; }
fi
echo "install-deps: $(cargo --version)"
