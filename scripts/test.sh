#!/usr/bin/env bash
# Installs what vkflow needs, checks the style, builds everything and runs every test (C++ and
# Python).
#   bash scripts/test.sh            # from the repository root
# Environment: VKFLOW_SHARED (default ../shared) points at the shared test data; BUILD_DIR
# (default build) is the CMake build tree. Under CI=true the build treats warnings as errors
# (-DVKFLOW_WERROR=ON). VKFLOW_LINT=0 skips the style checks outside CI (scripts/lint.sh runs
# them on its own).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ "${CI:-}" = true ] || [ "${VKFLOW_LINT:-1}" != 0 ]; then
  bash scripts/lint.sh
fi
build=${BUILD_DIR:-build}
werror=OFF
[ "${CI:-}" = true ] && werror=ON
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=Release -DVKFLOW_WERROR="$werror"
cmake --build "$build" -j"$(nproc)"
ctest --test-dir "$build" --output-on-failure -j"$(nproc)" --timeout 1200
