#!/usr/bin/env bash
# Proves that the README's two commands work by themselves on a bare Debian 12:
# builds a minimal Debian 12 root (debootstrap minbase plus git), clones the
# current commit into two copies of it, and runs `scripts/main_job.sh` in one
# and `scripts/test.sh` in the other, each timed. The host's CA bundle and pip
# configuration are copied in so that downloads work as on the host; its
# Debian mirror is taken from its apt sources. Run by hand before a release
# (it takes the better part of an hour on 2 cores); it writes its result to
# docs/bare-debian.md and the full logs beside the roots.
#
# Usage (as root): scripts/check-bare-debian.sh [WORK_DIR]   (default /var/tmp/adaptenv-bare)
#   AE_BARE_ONLY=main|test   run only one of the two commands
#   AE_DEBIAN_MIRROR=URL     the Debian mirror (default: the host's)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
WORK="${1:-/var/tmp/adaptenv-bare}"
ONLY="${AE_BARE_ONLY:-}"
[ "$(id -u)" -eq 0 ] || { echo "check-bare-debian: needs root (debootstrap, chroot)" >&2; exit 1; }

mirror="${AE_DEBIAN_MIRROR:-}"
if [ -z "$mirror" ]; then
  # The first Debian archive URI of the host's apt sources (deb822 or one-line).
  mirror=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '/^URIs:/ && $2 ~ /\/debian\/?$/ {print $2; exit}')
  [ -n "$mirror" ] || mirror=$(grep -hE '^deb [^ ]*/debian/? ' /etc/apt/sources.list 2>/dev/null | awk '{print $2; exit}')
fi
[ -n "$mirror" ] || { echo "check-bare-debian: no Debian mirror found; set AE_DEBIAN_MIRROR" >&2; exit 1; }

if ! command -v debootstrap >/dev/null 2>&1; then
  apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends debootstrap
fi

commit=$(git -C "$ROOT" rev-parse --short HEAD)
[ -z "$(git -C "$ROOT" status --porcelain --untracked-files=no)" ] ||
  echo "check-bare-debian: note: uncommitted changes are not tested (the root clones $commit)"
mkdir -p "$WORK"
BASE="$WORK/base"
T0=$SECONDS

# ---- 1. the minimal root, made once and copied for each command --------------
if [ ! -x "$BASE/usr/bin/git" ]; then
  rm -rf "$BASE"
  echo "check-bare-debian: debootstrap bookworm (minbase + git) into $BASE"
  debootstrap --variant=minbase --include=git bookworm "$BASE" "$mirror" >"$WORK/debootstrap.log" 2>&1 ||
    { tail -20 "$WORK/debootstrap.log"; exit 1; }
  # apt sources like the host's Debian ones (updates and security too), if it has them.
  if [ -f /etc/apt/sources.list.d/debian.sources ]; then
    cp /etc/apt/sources.list.d/debian.sources "$BASE/etc/apt/sources.list.d/"
    : > "$BASE/etc/apt/sources.list"
  fi
fi
T_BASE=$((SECONDS - T0))

# run_in NAME COMMAND: a fresh copy of the base root, the repository cloned into
# /root/adaptenv, COMMAND run there by a login-less root shell with a bare
# environment; sets RC (its exit status) and DT (the seconds it took).
mounted=()
cleanup() {
  local i
  for ((i = ${#mounted[@]} - 1; i >= 0; i--)); do umount -l "${mounted[i]}" 2>/dev/null || true; done
}
trap cleanup EXIT
run_in() {
  local name="$1" cmd="$2" r="$WORK/$1"
  rm -rf "$r"
  cp -a "$BASE" "$r"
  # The host's CA bundle, both as the bundle itself and as local certificates
  # that survive the ca-certificates package's own update; its pip configuration.
  mkdir -p "$r/etc/ssl/certs" "$r/usr/local/share/ca-certificates"
  cp /etc/ssl/certs/ca-certificates.crt "$r/etc/ssl/certs/ca-certificates.crt"
  awk -v d="$r/usr/local/share/ca-certificates" '
    /BEGIN CERTIFICATE/ {n++; f = sprintf("%s/host-%04d.crt", d, n)}
    f {print > f}
    /END CERTIFICATE/ {close(f); f = ""}' /etc/ssl/certs/ca-certificates.crt
  [ -f /etc/pip.conf ] && cp /etc/pip.conf "$r/etc/pip.conf"
  cp /etc/resolv.conf "$r/etc/resolv.conf" 2>/dev/null || true
  git clone -q --no-hardlinks "$ROOT" "$r/root/adaptenv"
  git -C "$r/root/adaptenv" checkout -q "$commit"
  for m in proc sys dev dev/pts; do
    mount --bind "/$m" "$r/$m"; mounted+=("$r/$m")
  done
  mkdir -p "$r/dev/shm"; mount -t tmpfs tmpfs "$r/dev/shm"; mounted+=("$r/dev/shm")
  local t0=$SECONDS rc=0
  chroot "$r" /usr/bin/env -i HOME=/root TERM=dumb LANG=C.UTF-8 \
    PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin \
    /bin/bash -c "cd /root/adaptenv && $cmd" </dev/null >"$WORK/$name.log" 2>&1 || rc=$?
  DT=$((SECONDS - t0)) RC=$rc
  cleanup
  mounted=()
}

results=()
summarise() {  # NAME CMD RC SECONDS
  local status=passed
  [ "$3" -eq 0 ] || status="FAILED (exit $3)"
  results+=("| \`$2\` | $status | $(($4 / 60)) min $(($4 % 60)) s | \`$commit\`, $(date -u +%Y-%m-%d) |")
  echo "check-bare-debian: $2: $status in $4 s (log: $WORK/$1.log)"
  [ "$3" -eq 0 ] || tail -30 "$WORK/$1.log"
}
overall=0
if [ "$ONLY" != "test" ]; then
  run_in main "scripts/main_job.sh"
  summarise main "scripts/main_job.sh" "$RC" "$DT"; [ "$RC" -eq 0 ] || overall=1
fi
if [ "$ONLY" != "main" ]; then
  run_in test "scripts/test.sh"
  summarise test "scripts/test.sh" "$RC" "$DT"; [ "$RC" -eq 0 ] || overall=1
fi

# ---- the result, for docs/ -------------------------------------------------
# A run of one command keeps the other command's last row.
DOC="$ROOT/docs/bare-debian.md"
if [ -n "$ONLY" ] && [ -f "$DOC" ]; then
  other="scripts/test.sh"; [ "$ONLY" = "test" ] && other="scripts/main_job.sh"
  row=$(grep -F "| \`$other\` |" "$DOC" || true)
  [ -n "$row" ] && results+=("$row")
fi
{
  echo "# Both README commands on a bare Debian 12"
  echo
  echo "Written by \`scripts/check-bare-debian.sh\`, run by hand before a release. Each command"
  echo "ran alone, as root, in its own fresh Debian 12 root (debootstrap \`minbase\` plus \`git\`;"
  echo "the host's CA bundle and pip configuration copied in), on a clone of the commit named."
  echo
  echo "- host: $(nproc) cores, $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo), $(grep -m1 'model name' /proc/cpuinfo | sed 's/.*: //')"
  if [ "$T_BASE" -gt 0 ]; then
    echo "- the minimal root: made in $T_BASE s"
  else
    echo "- the minimal root: kept from an earlier run of this script, copied afresh for each command"
  fi
  echo
  echo "| command | result | time | commit, date |"
  echo "|---|---|---|---|"
  printf '%s\n' "${results[@]}"
  echo
  echo "The times include installing every Debian and pip package and every crate the"
  echo "command uses, and building from scratch."
} > "$DOC"
echo "check-bare-debian: wrote docs/bare-debian.md"
exit "$overall"
