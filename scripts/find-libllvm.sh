#!/usr/bin/env bash
# Prints the path of a libLLVM shared library that Mitsuba 3's LLVM variants
# (Dr.Jit) can use, fetching one when the system has none; exits non-zero with
# a reason on stderr when none can be had.
#
#   export DRJIT_LIBLLVM_PATH="$(scripts/find-libllvm.sh)"
#
# Dr.Jit aborts with Debian 12's LLVM 15 ("Cannot select fmaximum"), so only
# LLVM 16 or newer is taken. Order: $DRJIT_LIBLLVM_PATH if it is such a file,
# an installed libLLVM (19 first), then Debian's libllvm19 package fetched with
# `apt-get download` and unpacked with `dpkg -x` (no installation, no root)
# into the cache folder $AE_LLVM_CACHE (default: ~/.cache/adaptenv/llvm).
set -euo pipefail

MIN_MAJOR=16
WANT_MAJOR="${AE_LLVM_MAJOR:-19}"
CACHE="${AE_LLVM_CACHE:-${XDG_CACHE_HOME:-$HOME/.cache}/adaptenv/llvm}"

major_of() {  # libLLVM.so.19.1 / libLLVM-19.so -> 19
  local b
  b="$(basename "$1")"
  b="${b#libLLVM}"
  b="${b#-}"
  b="${b#.so.}"
  echo "${b%%[.-]*}" | tr -cd '0-9'
}

usable() {
  local f="$1" m missing
  [ -f "$f" ] || return 1
  m="$(major_of "$f")"
  [ -n "$m" ] && [ "$m" -ge "$MIN_MAJOR" ] || return 1
  # An unpacked package brings no dependencies: name the missing ones.
  if command -v ldd >/dev/null 2>&1; then
    missing="$(ldd "$f" 2>/dev/null | awk '/not found/ {print $1}' | tr '\n' ' ')"
    if [ -n "$missing" ]; then
      echo "find-libllvm: $f needs libraries that are not installed: $missing" \
           "(Debian: libedit2 libffi8 libxml2 libz3-4 libzstd1 zlib1g)" >&2
      return 1
    fi
  fi
}

if [ -n "${DRJIT_LIBLLVM_PATH:-}" ] && usable "$DRJIT_LIBLLVM_PATH"; then
  echo "$DRJIT_LIBLLVM_PATH"
  exit 0
fi

# Installed ones (newest wanted major first), and an earlier unpacked copy.
for f in "$CACHE"/usr/lib/*/libLLVM.so.$WANT_MAJOR* "$CACHE"/usr/lib/*/libLLVM-$WANT_MAJOR.so* \
         /usr/lib/llvm-$WANT_MAJOR/lib/libLLVM.so* /usr/lib/*/libLLVM.so.$WANT_MAJOR* \
         /usr/lib/*/libLLVM-$WANT_MAJOR.so*; do
  if usable "$f"; then realpath "$f"; exit 0; fi
done
for f in /usr/lib/llvm-*/lib/libLLVM.so* /usr/lib/*/libLLVM.so.* /usr/lib/*/libLLVM-*.so*; do
  if usable "$f"; then realpath "$f"; exit 0; fi
done

# Fetch Debian's package (needs apt's package lists; `apt-get update` once).
if ! command -v apt-get >/dev/null 2>&1 || ! command -v dpkg >/dev/null 2>&1; then
  echo "find-libllvm: no libLLVM >= $MIN_MAJOR installed, and no apt-get/dpkg to fetch libllvm$WANT_MAJOR" >&2
  exit 1
fi
mkdir -p "$CACHE/deb"
if ! ls "$CACHE"/deb/libllvm"$WANT_MAJOR"_*.deb >/dev/null 2>&1; then
  if ! (cd "$CACHE/deb" && apt-get download "libllvm$WANT_MAJOR" >&2); then
    echo "find-libllvm: 'apt-get download libllvm$WANT_MAJOR' failed (no such package in apt's lists? try 'apt-get update')" >&2
    exit 1
  fi
fi
dpkg -x "$(ls "$CACHE"/deb/libllvm"$WANT_MAJOR"_*.deb | head -n1)" "$CACHE"
for f in "$CACHE"/usr/lib/*/libLLVM.so.$WANT_MAJOR* "$CACHE"/usr/lib/*/libLLVM-$WANT_MAJOR.so*; do
  if usable "$f"; then realpath "$f"; exit 0; fi
done
echo "find-libllvm: libllvm$WANT_MAJOR unpacked into $CACHE, but no usable libLLVM there" >&2
exit 1
