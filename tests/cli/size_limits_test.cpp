// Sizes a user can ask for are checked before anything is allocated: an image whose header
// claims more than the pixel cap, and a fisheye output size above it, fail at once with a
// message naming the size and the limit. "At once" is shown by what the message says (the
// header's size, not a decoding failure) and by files that are absent and never reached.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

using SizeLimitsTest = testing::ToolTest;

// A PNG signature and an IHDR claiming 20000x20000 RGB (CRC unchecked by the size check).
std::vector<uint8_t> png_header_claiming_20000_squared() {
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n', 0, 0, 0, 13};
  png.insert(png.end(), {'I', 'H', 'D', 'R', 0, 0, 0x4e, 0x20, 0, 0, 0x4e, 0x20, 8, 2, 0, 0, 0});
  png.insert(png.end(), {0, 0, 0, 0});
  return png;
}

TEST_F(SizeLimitsTest, FlowRefusesAnImageBombBeforeDecoding) {
  const auto bomb = png_header_claiming_20000_squared();
  std::ofstream(path("bomb.png"), std::ios::binary)
      .write(reinterpret_cast<const char*>(bomb.data()), static_cast<std::streamsize>(bomb.size()));
  // The header has no pixel data: a decoder that ran would fail with another message.
  const auto result =
      run({"flow", path("bomb.png").string(), path("bomb.png").string(), "-o",
           path("x.flo").string(), "--weights", path("absent.safetensors").string()});
  expect_failure(result, 1, {"bomb.png", "20000x20000", std::to_string(io::kMaxImagePixels)});
  EXPECT_EQ(result.err.find("decodable"), std::string::npos) << result.err;
  EXPECT_EQ(result.err.find("absent"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(path("x.flo")));
}

TEST_F(SizeLimitsTest, FisheyeConvertRefusesAHugeSizeUpFront) {
  // The calibration and the triple do not exist: the size is refused before either is read.
  const auto result = run({"fisheye-convert", "--camera", path("absent.json").string(), "--size",
                           "32768x32768", "-o", path("out").string(), path("absent1.png").string(),
                           path("absent2.png").string(), path("absent.flo").string()});
  expect_failure(result, 2, {"--size 32768x32768", std::to_string(io::kMaxImagePixels)});
  EXPECT_EQ(result.err.find("absent"), std::string::npos) << result.err;
  EXPECT_FALSE(fs::exists(path("out")));
}

}  // namespace
}  // namespace vkflow
