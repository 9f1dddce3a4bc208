#!/usr/bin/env bash
# Proof, without a GPU, that the carried folder of scripts/gpu-pack.sh is all a bare machine needs:
# a `debootstrap --variant=minbase bookworm` root that gets only a compiler, CMake, Ninja and a
# LibTorch (Debian's libtorch-dev standing in for the GPU machine's PyTorch) builds the project
# against the carried folder alone and runs the CPU tests there (docs/gpu.md).
#   scripts/bare-root-check.sh ROOT DEPS            make ROOT if needed, build, run the tests
#   scripts/bare-root-check.sh --prepare ROOT       only make ROOT (debootstrap + the four packages)
# ROOT is reused when it already holds a prepared root; DEPS is a folder gpu-pack.sh made. Needs
# root (chroot), debootstrap and the Debian archive. JOBS (default nproc) sets the build's jobs.
set -euo pipefail
cd "$(dirname "$0")/.."
repo=$(pwd)
me=bare-root-check.sh
prepare_only=0
[ "${1:-}" = --prepare ] && { prepare_only=1; shift; }
case "${1:-}" in -h|--help|"") sed -n '2,9p' "$0"; exit 0 ;; esac
root=$(mkdir -p "$1" && cd "$1" && pwd)
deps=${2:-}
if [ "$prepare_only" = 0 ]; then
  [ -n "$deps" ] && [ -f "$deps/MANIFEST.txt" ] || { echo "$me: DEPS must be a folder made by scripts/gpu-pack.sh" >&2; exit 2; }
  deps=$(cd "$deps" && pwd)
fi
[ "$(id -u)" -eq 0 ] || { echo "$me: needs root (debootstrap, chroot)" >&2; exit 2; }
command -v debootstrap >/dev/null || { echo "$me: needs debootstrap (apt-get install debootstrap)" >&2; exit 3; }
start=$(date +%s)
say() { echo "==> $me [$(( $(date +%s) - start ))s]: $*"; }

mounts=()
cleanup() { for m in "${mounts[@]}"; do umount -l "$m" 2>/dev/null || true; done; }
trap cleanup EXIT
mount_in() {  # SOURCE TARGET-IN-ROOT [mount options...]
  local src=$1 dst=$root$2; shift 2
  mkdir -p "$dst"
  mount "$@" "$src" "$dst"
  mounts=("$dst" "${mounts[@]}")
}

if [ ! -f "$root/.dragd3d-prepared" ]; then
  # The archive this machine's apt uses (deb822 or one-line sources).
  mirror=$(sed -n 's/^URIs: *\([^ ]*\).*/\1/p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -1)
  [ -n "$mirror" ] || mirror=$(awk '$1 == "deb" && $3 ~ /^bookworm/ {print $2; exit}' /etc/apt/sources.list 2>/dev/null)
  [ -n "$mirror" ] || { echo "$me: no Debian archive found in /etc/apt/sources*" >&2; exit 3; }
  say "debootstrap --variant=minbase bookworm into $root"
  debootstrap --variant=minbase bookworm "$root" "$mirror" >"$root.debootstrap.log" 2>&1 ||
    { tail -20 "$root.debootstrap.log"; exit 1; }
  cp /etc/resolv.conf "$root/etc/resolv.conf" 2>/dev/null || true
  mount_in proc /proc -t proc
  say "installing only g++, cmake, ninja-build and libtorch-dev (the stand-in for PyTorch's LibTorch)"
  chroot "$root" apt-get update -qq
  chroot "$root" env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    g++ cmake ninja-build libtorch-dev >"$root.apt.log" 2>&1 || { tail -20 "$root.apt.log"; exit 1; }
  chroot "$root" apt-get clean
  touch "$root/.dragd3d-prepared"
  cleanup; mounts=()
fi
say "the root has $(chroot "$root" dpkg-query -W -f='${Package}\n' | wc -l) packages;" \
  "-dev ones: $(chroot "$root" dpkg-query -W -f='${Package}\n' | grep -E -- '-dev$' | tr '\n' ' ')"
[ "$prepare_only" = 1 ] && exit 0

# The working tree (committed files) and the carried folder, nothing else.
rm -rf "$root/work" && mkdir -p "$root/work"
git -C "$repo" archive --format=tar HEAD | tar -x -C "$root/work" --one-top-level=repo
cp -a "$deps" "$root/work/gpu-deps"
mount_in proc /proc -t proc
jobs=${JOBS:-$(nproc)}
say "configure + build in the root against /work/gpu-deps ($jobs jobs)"
chroot "$root" /bin/bash -c "cd /work/repo && cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release \
  -DDRAGD3D_DEPS_PREFIX=/work/gpu-deps >/work/configure.log 2>&1" || { tail -30 "$root/work/configure.log"; exit 1; }
chroot "$root" /bin/bash -c "cd /work/repo && cmake --build build -j $jobs >/work/build.log 2>&1" ||
  { grep -m5 -B2 -A5 'error' "$root/work/build.log"; exit 1; }
# Every library the binaries load comes from the root's own system or from /work/gpu-deps.
chroot "$root" /bin/bash -c "ldd /work/repo/build/app/dragd3d" | tee "$root/work/ldd.txt" | grep -E 'not found|gpu-deps' || true
! grep -q 'not found' "$root/work/ldd.txt" || { echo "$me: the binary has unresolved libraries" >&2; exit 1; }
say "CPU tests in the root (ctest -LE package: the install-tree and .deb tests need dpkg-dev and the -dev packages)"
chroot "$root" /bin/bash -c "cd /work/repo && ctest --test-dir build -LE package -j $jobs --output-on-failure" \
  >"$root/work/ctest.log" 2>&1 || true
tail -25 "$root/work/ctest.log"
grep -q "tests passed, 0 tests failed" "$root/work/ctest.log" || { echo "$me: tests failed in the bare root" >&2; exit 1; }
say "OK: built and tested in a bare root with only the carried folder"
