// A GoogleTest fixture that owns one Vulkan context (validation on when VKFLOW_VALIDATION=1,
// as ctest sets it) and fails the test if the validation layer said anything.
#pragma once

#include <gtest/gtest.h>

#include <memory>

#include "runtime/context.hpp"
#include "support/test_support.hpp"

namespace vkflow::testing {

class VulkanTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    auto ctx = rt::Context::create();
    ASSERT_TRUE(ctx.ok()) << ctx.error().message;
    context_ = *ctx;
  }
  static void TearDownTestSuite() { context_.reset(); }
  void SetUp() override { messages_before_ = context_->validation_message_count(); }
  void TearDown() override {
    const auto messages = context_->validation_messages();
    EXPECT_EQ(context_->validation_message_count(), messages_before_)
        << "validation layer messages:\n"
        << (messages.empty() ? std::string() : messages.back());
  }
  rt::Context& ctx() { return *context_; }

  static inline std::shared_ptr<rt::Context> context_;
  uint64_t messages_before_ = 0;
};

}  // namespace vkflow::testing

// Tests that need the Khronos validation layer: fail under CI=true when it is missing (CI
// installs it), skip otherwise.
#define VKFLOW_REQUIRE_VALIDATION_LAYER()                                                   \
  do {                                                                                      \
    ::vkflow::rt::ContextOptions probe_;                                                    \
    probe_.validation = true;                                                               \
    auto probe_ctx_ = ::vkflow::rt::Context::create(probe_);                                \
    if (!probe_ctx_.ok() && probe_ctx_.error().code == ::vkflow::ErrorCode::kUnsupported) { \
      if (::vkflow::testing::in_ci()) FAIL() << probe_ctx_.error().message;                 \
      GTEST_SKIP() << probe_ctx_.error().message;                                           \
    }                                                                                       \
  } while (0)
