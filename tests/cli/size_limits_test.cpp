// Sizes a user can ask for are checked before anything is allocated: an image whose header
// claims more than the pixel cap, and a fisheye output size above it, fail at once with a
// message naming the size and the limit.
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
  double seconds = 0;
  const auto result = timed_run(
      {"flow", path("bomb.png").string(), path("bomb.png").string(), "-o", path("x.flo").string()},
      seconds);
  expect_failure(result, 1, {"bomb.png", "20000x20000", std::to_string(io::kMaxImagePixels)});
  EXPECT_LT(seconds, kFastSeconds);
  EXPECT_FALSE(fs::exists(path("x.flo")));
}

TEST_F(SizeLimitsTest, FisheyeConvertRefusesAHugeSizeUpFront) {
  VKFLOW_REQUIRE_SHARED("data/fisheye/woodscape/front.json");
  for (const char* name : {"img1.png", "img2.png"})
    ASSERT_TRUE(io::write_png(path(name), io::make_image(16, 16)).ok());
  ASSERT_TRUE(io::write_flo(path("flow.flo"), io::make_flow_field(16, 16)).ok());
  const fs::path calibration = testing::shared_dir() / "data/fisheye/woodscape/front.json";
  double seconds = 0;
  const auto result =
      timed_run({"fisheye-convert", "--camera", calibration.string(), "--size", "32768x32768", "-o",
                 path("out").string(), path("img1.png").string(), path("img2.png").string(),
                 path("flow.flo").string()},
                seconds);
  expect_failure(result, 2, {"--size 32768x32768", std::to_string(io::kMaxImagePixels)});
  EXPECT_LT(seconds, kFastSeconds);
  EXPECT_FALSE(fs::exists(path("out")));
}

}  // namespace
}  // namespace vkflow
