#!/usr/bin/env bash
# Installs what vkflow needs, builds everything and runs every test (C++ and Python).
#   bash scripts/test.sh            # from the repository root
# Environment: VKFLOW_SHARED (default ../shared) points at the shared test data; BUILD_DIR
# (default build) is the CMake build tree.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
build=${BUILD_DIR:-build}
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release
cmake --build "$build" -j"$(nproc)"
ctest --test-dir "$build" --output-on-failure -j"$(nproc)" --timeout 1200
