#!/usr/bin/env bash
# Builds the flow-reader fuzzers with clang++ (libFuzzer + ASan + UBSan) straight from the
# io library's sources and runs each for a bounded time. Crash inputs are kept in
# tests/fuzz/regressions/ (replayed by tests/io/fuzz_regressions_test.cpp).
#
# usage: tests/fuzz/run_fuzz.sh [seconds per reader, default 20] [work dir]
set -euo pipefail

repo="$(cd "$(dirname "$0")/../.." && pwd)"
seconds="${1:-20}"
work="${2:-${repo}/build/fuzz}"
regressions="${repo}/tests/fuzz/regressions"
mkdir -p "${work}" "${regressions}"

opencv_cflags="$(pkg-config --cflags opencv4)"
opencv_libs="-lopencv_imgcodecs -lopencv_imgproc -lopencv_core"
sources=("${repo}/io/flow_io.cpp" "${repo}/io/file_bytes.cpp" "${repo}/runtime/error.cpp")

/usr/bin/python3 "${repo}/tests/fuzz/make_seeds.py" "${work}/seeds"

status=0
formats=(flo pfm kitti)
for index in 0 1 2; do
  format="${formats[${index}]}"
  binary="${work}/fuzz_${format}"
  echo "== building ${binary}"
  # shellcheck disable=SC2086  # pkg-config output is a list of flags
  clang++ -std=c++20 -g -O1 -fno-omit-frame-pointer \
    -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined \
    -DVKFLOW_FUZZ_FORMAT="${index}" -I"${repo}" -I"${repo}/include" ${opencv_cflags} \
    "${repo}/tests/fuzz/fuzz_flow_readers.cpp" "${sources[@]}" ${opencv_libs} -o "${binary}"

  corpus="${work}/corpus_${format}"
  mkdir -p "${corpus}"
  echo "== fuzzing ${format} for ${seconds} s"
  # One worker thread (shared machine); 2 GiB RSS cap catches unbounded allocations.
  log="${work}/fuzz_${format}.log"
  if "${binary}" -max_total_time="${seconds}" -rss_limit_mb=2048 -max_len=65536 \
      -timeout=10 -print_final_stats=1 -artifact_prefix="${regressions}/${format}-" \
      "${corpus}" "${work}/seeds/${format}" >"${log}" 2>&1; then
    grep -E "^(#[0-9]+.*DONE|stat::number_of_executed_units|stat::peak_rss_mb)" "${log}" || true
  else
    status=1
    tail -n 40 "${log}"
  fi
done

if [[ ${status} -ne 0 ]]; then
  echo "fuzzing found a problem; inputs are in ${regressions}" >&2
fi
exit "${status}"
