#!/usr/bin/env bash
# Builds vkflow with AddressSanitizer and UndefinedBehaviorSanitizer in build-asan and runs the
# C++ test suite there with leak detection on; any finding fails the run.
#   bash scripts/sanitize.sh                   # every C++ test (slow on lavapipe: hours)
#   bash scripts/sanitize.sh -R '^(Api|Cli)'   # arguments go to ctest (here: a subset)
#   SANITIZE_TARGETS="vkflow_runtime_tests vkflow_api_tests" bash scripts/sanitize.sh
#                                              # builds only those GoogleTest executables (and
#                                              # what they link) and runs only their tests
#   SANITIZE_TARGETS="vkflow_c_api_test vkflow_c_api_parity_test" \
#     SANITIZE_TESTS="api_c_test|api_c_parity_test" bash scripts/sanitize.sh
#                                              # programs without GoogleTest: their ctest names
# Environment: BUILD_DIR (default build-asan), JOBS (default nproc). The golden fixtures are
# made by the build's own fixture tests, as in the normal build. The Python tests are left out
# (the interpreter is not instrumented). Leaks inside the Vulkan loader, Mesa's lavapipe and the
# validation layer, which vkflow cannot free, are suppressed by scripts/lsan.supp (each entry
# says why); a leak in vkflow's own code is still reported.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${BUILD_DIR:-build-asan}
jobs=${JOBS:-$(nproc)}
flags="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined"
cmake -S . -B "$build" -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo \
  -DCMAKE_C_FLAGS="$flags" -DCMAKE_CXX_FLAGS="$flags" \
  -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" \
  -DCMAKE_SHARED_LINKER_FLAGS="-fsanitize=address,undefined"
targets=${SANITIZE_TARGETS:-}
if [ -z "$targets" ]; then
  cmake --build "$build" -j"$jobs"
  only=()
else
  # shellcheck disable=SC2086 # a space-separated list of targets
  cmake --build "$build" -j"$jobs" --target $targets
  # Only the tests of the built executables (the others would be "not built" failures): their
  # names from the files gtest_discover_tests writes after each build, as one anchored regex.
  names=$(for t in $targets; do
    find "$build" -name "$t\[*\]_tests.cmake" \
      -exec sed -n 's/^add_test(\[=\[\(.*\)\]=\].*/\1/p' {} +
  done | sed 's/[][\\.^$*+?(){}|]/\\&/g' | paste -sd'|')
  # Plus tests named outright (programs that are not GoogleTest executables).
  extra=${SANITIZE_TESTS:-}
  names=$(printf '%s\n%s\n' "$names" "$extra" | sed '/^$/d' | paste -sd'|')
  [ -n "$names" ] || { echo "sanitize: no tests found for: $targets" >&2; exit 1; }
  only=(-R "^($names)\$")
fi

# The loader unloads the driver and the layer with the last instance, and LeakSanitizer then
# cannot name the library of what they left (an "<unknown module>"): preloaded, they stay
# mapped, so their frames are named and the suppressions match. ASan still comes first (it is
# linked into every test), hence verify_asan_link_order=0.
lib=/usr/lib/x86_64-linux-gnu
preload=""
for so in "$lib/libvulkan_lvp.so" "$lib/libVkLayer_khronos_validation.so"; do
  [ -e "$so" ] && preload="$preload${preload:+:}$so"
done
export LD_PRELOAD="$preload"
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1:strict_string_checks=1:detect_stack_use_after_return=1:verify_asan_link_order=0"
export LSAN_OPTIONS="suppressions=$PWD/scripts/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1"
ctest --test-dir "$build" --output-on-failure -j"$jobs" --timeout 3600 -E '^python_tests$' \
  "${only[@]}" "$@"
