#!/usr/bin/env bash
# Installs what vkflow needs, checks the style, builds everything and runs every test (C++ and
# Python), then the runtime tests again under ASan+UBSan.
#   bash scripts/test.sh            # from the repository root
# Environment: VKFLOW_SHARED (default ../shared) points at the shared test data; BUILD_DIR
# (default build) is the CMake build tree. Under CI=true the build treats warnings as errors
# (-DVKFLOW_WERROR=ON). VKFLOW_LINT=0 skips the style checks outside CI (scripts/lint.sh runs
# them on its own). The sanitizer step is scripts/sanitize.sh in $BUILD_DIR-asan (leak detection
# on), building and running only the test executables in VKFLOW_SANITIZE_TARGETS: by default
# vkflow_runtime_tests (4.3 CPU-minutes on a fresh clone without ccache, what fits CI's time);
# "vkflow_runtime_tests vkflow_api_tests" adds the C++ API tests (13.6 CPU-minutes in all).
# VKFLOW_SANITIZE=0 skips the step. The whole C++ suite that way is `bash scripts/sanitize.sh`
# (hours on lavapipe).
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
if [ "${VKFLOW_SANITIZE:-1}" != 0 ]; then
  # The official-weights fixture just made (torchvision on a Sintel pair, minutes): its stamp
  # (tests/accuracy/prepare_official.sh) lets the sanitizer build reuse it.
  if [ -d "$build/official" ]; then
    mkdir -p "$build-asan" && cp -a "$build/official" "$build-asan/"
  fi
  BUILD_DIR="$build-asan" SANITIZE_TARGETS="${VKFLOW_SANITIZE_TARGETS:-vkflow_runtime_tests}" \
    bash scripts/sanitize.sh
fi
