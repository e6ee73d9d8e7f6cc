// Weights that are not vkflow safetensors: the official PyTorch checkpoint is converted on the
// fly and scores what the reference table gives; without a Python that can convert it, the
// message gives the command; a folder or a pickle is named for what it is.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "support/test_support.hpp"
#include "tool_runner.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

constexpr const char* kCheckpoint = "weights/raft-small.pth";
constexpr const char* kPair = "data/middlebury/Dimetrodon";
// The shared reference table: official RAFT-small through torchvision, 32 iterations.
constexpr double kReferenceEpe = 0.250;
constexpr double kEpeTolerance = 0.01;  // the bound the accuracy tests enforce

class CheckpointWeightsTest : public testing::ToolTest {
 protected:
  testing::ToolResult flow_with(const fs::path& weights, const std::string& env) {
    const fs::path pair = testing::shared_dir() / kPair;
    return run({"flow", (pair / "frame10.png").string(), (pair / "frame11.png").string(), "-o",
                path("out.flo").string(), "--weights", weights.string(), "--iters", "32", "--gt",
                (pair / "flow10.flo").string()},
               env);
  }
  // A cache of this test's own, so the conversion really runs.
  std::string cache_env() const { return "env XDG_CACHE_HOME=" + path("cache").string(); }
};

double epe_of(const std::string& out) {
  const size_t at = out.find("EPE ");
  return at == std::string::npos ? -1 : std::stod(out.substr(at + 4));
}

TEST_F(CheckpointWeightsTest, OfficialCheckpointIsConvertedAndScoresTheReference) {
  VKFLOW_REQUIRE_SHARED(kCheckpoint);
  VKFLOW_REQUIRE_SHARED(kPair);
  const fs::path checkpoint = testing::shared_dir() / kCheckpoint;
  const std::string env = cache_env() + " VKFLOW_PYTHON=" VKFLOW_PYTHON;
  const auto first = flow_with(checkpoint, env);
  ASSERT_EQ(first.status, 0) << first.err;
  EXPECT_NE(first.err.find("converted the PyTorch checkpoint"), std::string::npos) << first.err;
  EXPECT_NEAR(epe_of(first.out), kReferenceEpe, kEpeTolerance) << first.out;
  // The second run reuses the converted file and says nothing about converting.
  const auto second = flow_with(checkpoint, env);
  ASSERT_EQ(second.status, 0) << second.err;
  EXPECT_EQ(second.err.find("converted"), std::string::npos) << second.err;
  EXPECT_EQ(epe_of(second.out), epe_of(first.out));
}

TEST_F(CheckpointWeightsTest, WithoutAPythonThatConvertsTheMessageGivesTheCommand) {
  // A pickle's first bytes: protocol 2.
  std::ofstream(path("old.pth"), std::ios::binary) << std::string("\x80\x02}q\x00.", 6);
  const auto r = flow_with(path("old.pth"), cache_env() + " VKFLOW_PYTHON=/bin/false");
  expect_failure(r, 1,
                 {"old.pth is a PyTorch checkpoint", "no Python could convert it",
                  "python3 -m weights.convert", "/bin/false"});
  // Nothing half-written is kept for a later run to pick up.
  for (const auto& entry : fs::recursive_directory_iterator(path("cache")))
    EXPECT_EQ(entry.path().string().find(".partial"), std::string::npos) << entry.path();
}

TEST_F(CheckpointWeightsTest, AFolderIsNamedAsOne) {
  fs::create_directory(path("weights_dir"));
  expect_failure(flow_with(path("weights_dir"), ""), 1, {"is a folder, not a weights file"});
}

}  // namespace
}  // namespace vkflow
