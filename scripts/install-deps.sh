#!/usr/bin/env bash
# Installs the Debian packages that adaptenv's build, tests, benchmarks and
# examples need. Idempotent and non-interactive: when every package is already
# installed it does nothing (no `apt-get update`), so a second run is fast.
#
# Usage: scripts/install-deps.sh        (as root, or with sudo available)
set -euo pipefail

export DEBIAN_FRONTEND=noninteractive

# ---- core build and tests ------------------------------------------------
CORE_PACKAGES=(
  cmake
  ninja-build
  pkg-config
  gcc
  g++
  clang              # warning-free build check, libFuzzer
  libclang-rt-14-dev # clang's sanitizer and fuzzer runtimes
  libopenexr-dev     # adaptenv_exr (OpenEXRCore C API)
  libstb-dev         # stb_image / stb_image_write (examples, tests)
)

# ---- declared dependencies of later parts -----------------------------------
# THE TEAM EXTENDS THIS LIST: add one package per line, with what needs it.
EXTRA_PACKAGES=(
  libembree-dev        # examples/ renderer (Embree 3)
  pocl-opencl-icd      # OpenCL CPU device for the OpenCL backend's tests
  ocl-icd-opencl-dev   # OpenCL ICD loader (OpenCL::OpenCL)
  opencl-headers
  clinfo
  libtinyobjloader-dev # OBJ scenes for the examples
  libclang-dev         # bindings/rust: bindgen regenerates adaptenv-sys's bindings in its test
)

PACKAGES=("${CORE_PACKAGES[@]}" "${EXTRA_PACKAGES[@]}")

missing=()
for pkg in "${PACKAGES[@]}"; do
  status=$(dpkg-query -W -f='${db:Status-Status}' "$pkg" 2>/dev/null || true)
  if [ "$status" != "installed" ]; then
    missing+=("$pkg")
  fi
done

if [ "${#missing[@]}" -eq 0 ]; then
  echo "install-deps: all ${#PACKAGES[@]} Debian packages already installed"
else
  SUDO=()
  if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
      SUDO=(sudo -E)
    else
      echo "install-deps: not root and no sudo; install these packages: ${missing[*]}" >&2
      exit 1
    fi
  fi
  echo "install-deps: installing ${missing[*]}"
  "${SUDO[@]}" apt-get update -q
  "${SUDO[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}" </dev/null
fi

# ---- Python and Rust (later issues) -------------------------------------
# HOOK: the Python binding's tooling (e.g. `python3 -m pip install cffi pytest
# numpy`) and the Rust binding's (cargo via rustup, already on the machine) go
# here, each guarded so that a second run is fast.
#
# Python: scripts/test.sh makes its own venv (build/venv) and pip-installs
# cffi, numpy, pytest and matplotlib there; only the venv module is needed
# (Debian's python3 keeps it in python3-venv; pyenv's python3 has it).
if command -v python3 >/dev/null 2>&1 && ! python3 -c "import venv, ensurepip" >/dev/null 2>&1; then
  echo "install-deps: installing python3-venv (for scripts/test.sh's Python venv)"
  SUDO=()
  if [ "$(id -u)" -ne 0 ] && command -v sudo >/dev/null 2>&1; then SUDO=(sudo -E); fi
  "${SUDO[@]}" apt-get update -q
  "${SUDO[@]}" apt-get install -y -q --no-install-recommends python3-venv python3-pip </dev/null
fi
#
# Rust: cargo (rustup) is preinstalled on the machines; bindings/rust needs
# only cargo's own package registry, which cargo reaches by itself. Say so early when it is missing.
if ! command -v cargo >/dev/null 2>&1; then
  echo "install-deps: cargo not found: scripts/test.sh's Rust steps need a Rust toolchain (rustup)" >&2
fi
