// libFuzzer target for the flow-file readers. Build and run with tests/fuzz/run_fuzz.sh.
// VKFLOW_FUZZ_FORMAT picks the reader: 0 = .flo, 1 = PFM, 2 = KITTI PNG.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <span>

#include "vkflow/io/flow_io.hpp"

#ifndef VKFLOW_FUZZ_FORMAT
#error "define VKFLOW_FUZZ_FORMAT (0 = flo, 1 = pfm, 2 = kitti png)"
#endif

namespace {

vkflow::Result<vkflow::io::FlowField> decode(std::span<const uint8_t> bytes) {
  using namespace vkflow::io;
  if constexpr (VKFLOW_FUZZ_FORMAT == 0) return decode_flo(bytes, "fuzz");
  if constexpr (VKFLOW_FUZZ_FORMAT == 1) return decode_pfm(bytes, "fuzz");
  return decode_kitti_png(bytes, "fuzz");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto result = decode(std::span<const uint8_t>(data, size));
  if (result.ok()) {
    // A successful read must be self-consistent, or downstream code would overrun.
    if (!vkflow::io::is_consistent(*result)) std::abort();
  } else if (result.error().code != vkflow::ErrorCode::kFormat) {
    std::abort();  // malformed bytes must be reported as a format error, nothing else
  }
  return 0;
}
