// `vkflow flow --validation` fails when the validation layer says anything: the message is
// provoked for real, by also enabling the layer's best-practices checks (VK_LAYER_ENABLES, the
// layer's own setting), which warn about the command pool vkflow creates. Without them the same
// run, under synchronization validation, has no message and succeeds.
#include <gtest/gtest.h>

#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class ValidationCliTest : public testing::ToolTest {
 protected:
  void SetUp() override {
    ToolTest::SetUp();
    for (const char* name : {"a.png", "b.png"}) {
      ASSERT_TRUE(
          io::write_png(path(name), testing::noise_image(128, 128, uint32_t(name[0]))).ok());
    }
  }
  testing::ToolResult flow(const std::string& env) const {
    return run(
        {"flow", path("a.png").string(), path("b.png").string(), "-o", path("out.flo").string(),
         "--iters", "2", "--validation", "--weights", testing::small_golden_weights().string()},
        env);
  }
};

TEST_F(ValidationCliTest, AMessageFailsTheRunAndIsPrinted) {
  const auto r = flow("env VK_LAYER_ENABLES=VK_VALIDATION_FEATURE_ENABLE_BEST_PRACTICES_EXT");
  expect_failure(r, 1, {"the Vulkan validation layer reported", "BestPractices"});
  EXPECT_FALSE(fs::exists(path("out.flo"))) << "a run with a validation message wrote its flow";
}

TEST_F(ValidationCliTest, NoMessageUnderSynchronizationValidation) {
  const auto r = flow("env -u VK_LAYER_ENABLES");
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(path("out.flo")));
}

}  // namespace
}  // namespace vkflow
