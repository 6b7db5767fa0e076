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
