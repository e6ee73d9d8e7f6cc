// The C API's options.validation: a real layer message (the best-practices checks, enabled
// through the layer's own VK_LAYER_ENABLES setting, warn about vkflow's command pool) fails
// the call with VKFLOW_ERROR_VALIDATION and the message; under synchronization validation
// alone the same frame succeeds. Each test runs in its own process (gtest_discover_tests), so
// the environment set here reaches only its own instance.
#include <gtest/gtest.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "api_fixtures.hpp"
#include "vkflow/vkflow.h"

namespace vkflow::api_test {
namespace {

// The first failing status of create, session, one frame; VKFLOW_OK when all succeed.
vkflow_status run_one_frame(const GoldenCase& c, std::string& message) {
  vkflow_engine_options options;
  vkflow_engine_options_init(&options);
  options.validation = 1;
  vkflow_engine engine = nullptr;
  vkflow_session session = nullptr;
  vkflow_status status =
      vkflow_engine_create_from_file(weights_path("raft_small").c_str(), &options, &engine);
  if (status == VKFLOW_OK) status = vkflow_session_create(engine, &session);
  if (status == VKFLOW_OK) {
    vkflow_estimate_options estimate;
    vkflow_estimate_options_init(&estimate);
    estimate.iterations = 2;
    const vkflow_image a{c.image1.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
    const vkflow_image b{c.image2.data(), c.width, c.height, 0, VKFLOW_PIXEL_RGB8};
    std::vector<float> flow(size_t(2) * c.width * c.height);
    const vkflow_flow_buffer out{flow.data(), c.width, c.height, 0};
    status = vkflow_session_estimate(session, &a, &b, &estimate, &out);
  }
  if (status != VKFLOW_OK) message = vkflow_last_error_message();
  vkflow_session_destroy(session);
  vkflow_engine_destroy(engine);
  return status;
}

TEST(CApiValidation, ALayerMessageFailsTheCall) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  ::setenv("VK_LAYER_ENABLES", "VK_VALIDATION_FEATURE_ENABLE_BEST_PRACTICES_EXT", 1);
  std::string message;
  EXPECT_EQ(run_one_frame(c, message), VKFLOW_ERROR_VALIDATION) << message;
  EXPECT_NE(message.find("BestPractices"), std::string::npos) << message;
}

TEST(CApiValidation, NoMessageNoFailure) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  ::unsetenv("VK_LAYER_ENABLES");
  std::string message;
  EXPECT_EQ(run_one_frame(c, message), VKFLOW_OK) << message;
}

}  // namespace
}  // namespace vkflow::api_test
