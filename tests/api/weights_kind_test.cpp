// Files that are not vkflow weights, through the public API: a PyTorch checkpoint (zip or
// pickle) fails with ErrorHint::kConvertCheckpoint, a folder as kIo naming it; plain garbage
// keeps the ordinary format error and no hint.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "vkflow/vkflow.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

std::vector<uint8_t> bytes_of(std::string_view text) {
  return {text.begin(), text.end()};
}

TEST(WeightsKind, PyTorchCheckpointsAskToBeConverted) {
  // torch.save's zip archive (PyTorch >= 1.6) and the older pickle, protocols 2 and 4.
  for (const std::string_view start : {std::string_view("PK\x03\x04\x14\x00\x00\x00", 8),
                                       std::string_view("\x80\x02\x8a\x0a\x6c\xfc\x9c\x46", 8),
                                       std::string_view("\x80\x04\x95\x10\x00\x00\x00\x00", 8)}) {
    const auto engine = Engine::create(std::span<const uint8_t>(bytes_of(start)));
    ASSERT_FALSE(engine.ok());
    EXPECT_EQ(engine.error().code, ErrorCode::kFormat);
    EXPECT_EQ(engine.error().hint, ErrorHint::kConvertCheckpoint) << engine.error().message;
    EXPECT_NE(engine.error().message.find("PyTorch checkpoint"), std::string::npos)
        << engine.error().message;
  }
}

TEST(WeightsKind, OtherBytesKeepTheFormatErrorWithoutAHint) {
  const auto engine = Engine::create(std::span<const uint8_t>(bytes_of("\x80\x09garbage..")));
  ASSERT_FALSE(engine.ok());
  EXPECT_EQ(engine.error().code, ErrorCode::kFormat);
  EXPECT_EQ(engine.error().hint, ErrorHint::kNone) << engine.error().message;
}

TEST(WeightsKind, AFolderIsNamed) {
  const fs::path folder = fs::temp_directory_path() / "vkflow_weights_kind_folder";
  fs::create_directories(folder);
  const auto engine = Engine::create(folder);
  fs::remove(folder);
  ASSERT_FALSE(engine.ok());
  EXPECT_EQ(engine.error().code, ErrorCode::kIo);
  EXPECT_NE(engine.error().message.find("is a folder, not a weights file"), std::string::npos)
      << engine.error().message;
}

}  // namespace
}  // namespace vkflow
