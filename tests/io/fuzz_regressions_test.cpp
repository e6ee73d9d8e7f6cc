// Replays every file in tests/fuzz/regressions/ (crash inputs found by the fuzzers and
// hand-made corner cases) through all three flow decoders.
#include <algorithm>
#include <vector>

#include "support/test_support.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/flow_io.hpp"

namespace vkflow::io {
namespace {

void expect_clean(const Result<FlowField>& result, const std::string& what) {
  if (result.ok()) {
    EXPECT_TRUE(is_consistent(*result)) << what << ": inconsistent field accepted";
  } else {
    EXPECT_EQ(result.error().code, ErrorCode::kFormat) << what << ": " << result.error().message;
  }
}

TEST(FuzzRegressions, EveryInputIsReadOrRejectedCleanly) {
  const auto dir = vkflow::testing::source_dir() / "tests/fuzz/regressions";
  ASSERT_TRUE(std::filesystem::is_directory(dir)) << dir;
  std::vector<std::filesystem::path> inputs;
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.is_regular_file()) inputs.push_back(entry.path());
  }
  std::sort(inputs.begin(), inputs.end());
  ASSERT_FALSE(inputs.empty()) << "no regression inputs in " << dir;
  for (const auto& path : inputs) {
    auto bytes = read_file_bytes(path);
    ASSERT_TRUE(bytes.ok()) << bytes.error().message;
    const std::string name = path.filename().string();
    expect_clean(decode_flo(*bytes, name), name + " as .flo");
    expect_clean(decode_pfm(*bytes, name), name + " as PFM");
    expect_clean(decode_kitti_png(*bytes, name), name + " as KITTI PNG");
  }
}

}  // namespace
}  // namespace vkflow::io
