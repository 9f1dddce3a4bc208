#!/usr/bin/env bash
# Builds dragd3d's renderer with the CUDA rasteriser against a CUDA LibTorch (the one of the
# Python torch on this machine) and runs the CPU-vs-CUDA forward + gradient comparison
# (RasterizeCuda.*) plus the CPU render tests, on a machine with an NVIDIA GPU and nvcc.
#   scripts/gpu-render-check.sh [build-folder]
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build-gpu-render}
prefix=$(python3 -c 'import torch; print(torch.utils.cmake_prefix_path)')
arch=$(nvidia-smi --query-gpu=compute_cap --format=csv,noheader | head -1 | tr -d '.')
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DDRAGD3D_CUDA=ON \
  -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_CUDA_ARCHITECTURES="${arch:-90}" -DDRAGD3D_BUILD_BENCH=OFF
cmake --build "$build" --target render_tests -j"$(nproc)"
"$build/tests/render_tests" --gtest_filter='RasterizeCuda.*' --gtest_also_run_disabled_tests
"$build/tests/render_tests" --gtest_brief=1
