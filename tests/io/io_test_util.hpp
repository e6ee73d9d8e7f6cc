// Helpers for the io tests: scratch directories and small synthetic flow fields.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <string>

#include "vkflow/io/flow_io.hpp"

namespace vkflow::testing {

// A fresh directory per test under the system temp dir, removed on destruction.
class ScratchDir {
 public:
  ScratchDir() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ =
        std::filesystem::temp_directory_path() / ("vkflow_io_" + std::to_string(::getpid()) + "_" +
                                                  info->test_suite_name() + "_" + info->name());
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ignored;
    std::filesystem::remove_all(path_, ignored);
  }
  const std::filesystem::path& path() const { return path_; }
  std::filesystem::path operator/(const std::string& name) const { return path_ / name; }

 private:
  std::filesystem::path path_;
};

// A field whose value differs in every pixel and is asymmetric in x and y, so that
// flipped rows, swapped axes or swapped u/v all show. Values are multiples of 1/64 so
// every format (KITTI stores 1/64 px) represents them exactly. Every 7th pixel invalid.
inline io::FlowField asymmetric_flow(int width, int height) {
  io::FlowField flow = io::make_flow_field(width, height);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const size_t i = static_cast<size_t>(y) * width + x;
      flow.uv[2 * i] = static_cast<float>(x) + 10.f * static_cast<float>(y) + 0.25f;
      flow.uv[2 * i + 1] = -3.f * static_cast<float>(x) + 0.5f * static_cast<float>(y) - 1.015625f;
      flow.valid[i] = i % 7 == 3 ? 0 : 1;
    }
  }
  return flow;
}

}  // namespace vkflow::testing
