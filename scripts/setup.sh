#!/usr/bin/env bash
# One command for a fresh Debian 12 machine: installs every dependency from Debian's archive,
# extracts the CGAL demo meshes to data/, installs the editor's npm packages (web/), builds the dragd3d binary, the
# Python module build/python/dragd3d/ and the Blender add-on build/blender/dragd3d_blender.zip (Release; only
# what they need: scripts/test.sh builds the tests and benchmarks) and runs an example edit right after the
# binary, before the other two. Prints each phase's wall time at the end. Compiles through ccache (installed
# here) in batches (a unity build), so a first build is about 6 minutes on 2 cores and a rebuild is quick.
#   scripts/setup.sh                everything
#   scripts/setup.sh --no-example   skip the example edit
#   scripts/setup.sh --deps-only    only install packages and data (CI)
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/phases.sh

run_example=1; build=1
for arg in "$@"; do
  case "$arg" in
    --no-example) run_example=0 ;;
    --deps-only) build=0; run_example=0 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "setup.sh: unknown option '$arg' (see --help)" >&2; exit 2 ;;
  esac
done

packages=(
  build-essential cmake ninja-build pkg-config git
  libtorch-dev libopenblas0-openmp            # LibTorch; OpenBLAS instead of the reference BLAS (~30x matmul)
  libdnnl-dev                                 # oneDNN headers: LibTorch's own oneDNN, for Winograd convolutions
  libeigen3-dev libsuitesparse-dev            # Eigen + CHOLMOD
  libcgal-dev libcgal-demo                    # ARAP baseline; real test meshes in its data.tar.gz
  libtinyobjloader-dev libtinygltf-dev libstb-dev nlohmann-json3-dev
  libcli11-dev libspdlog-dev libcpp-httplib-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  clang libclang-rt-14-dev                    # libFuzzer targets
  ccache dpkg-dev                             # compiler cache; dpkg-shlibdeps for the .deb
  chromium                                    # the editor's browser test (Playwright drives it)
  slurm-wlm munge                             # dragd3d batch --slurm: the single-node cluster test
  blender xvfb xauth                          # the Blender add-on's tests (ctest -L blender; Xvfb: its window test)
  python3-dev pybind11-dev python3-numpy python3-torch python3-pytest   # import dragd3d (python3-torch: libtorch-dev's LibTorch)
  python3-scipy python3-mypy                  # dragd3d.operators' scipy.sparse matrices; the stubs' mypy --strict test
  python3-setuptools python3-venv python3-pip # pyproject.toml: pip install --no-build-isolation . into a venv (its test)
)
# The editor's npm packages need Node.js and npm: Debian's, unless the machine already has both
# (a NodeSource nodejs bundles npm and conflicts with Debian's npm package).
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then packages+=(nodejs npm); fi
phase "Debian packages"
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "==> installing ${#missing[@]} Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

phase "CGAL demo meshes"
if [ ! -d data/cgal/meshes ]; then
  echo "==> extracting CGAL demo meshes to data/cgal"
  mkdir -p data/cgal.tmp
  tar -xzf /usr/share/doc/libcgal-dev/data.tar.gz -C data/cgal.tmp --strip-components=1 data/meshes
  rm -rf data/cgal && mv data/cgal.tmp data/cgal
fi

phase "the editor's npm packages (web/)"
if [ -f web/package-lock.json ]; then
  if [ ! -d web/node_modules ] || [ web/package-lock.json -nt web/node_modules/.package-lock.json ]; then
    echo "==> npm ci in web/ (three.js, playwright-core; versions from web/package-lock.json)"
    (cd web && npm ci --no-audit --no-fund --loglevel=error)
  fi
fi

# The binary first and its example edit at once (the first result), then the Python module and
# the Blender add-on.
if [ "$build" = 1 ]; then
  phase "configure (Release, build/)"
  cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
  phase "build the dragd3d binary"
  cmake --build build --target dragd3d
fi

if [ "$run_example" = 1 ]; then
  phase "example edit: examples/elephant_trunk.json"
  ./build/app/dragd3d edit examples/elephant_trunk.json --out out/elephant_trunk
  echo "==> first result (out/elephant_trunk) $(phases_elapsed) after setup.sh started"
fi

if [ "$build" = 1 ]; then
  phase "build the Python module and the Blender add-on's zip"
  cmake --build build --target dragd3d_python dragd3d_blender_zip
fi
phases_done setup.sh
if [ "$run_example" = 1 ]; then
  echo "==> done: results in out/elephant_trunk (open report.html: before/after, loss curves, timings; the mesh, previews, log.jsonl)"
  echo "    the binary is build/app/dragd3d; scripts/test.sh runs the test suite; README \"Install\" installs it"
fi
