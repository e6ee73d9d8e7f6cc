// Synchronization validation is live wherever validation is on: a dispatch that writes a
// buffer the barrier tracking is told it only reads, then a copy out of that buffer with no
// barrier between (the tracking saw no write), is reported as a read-after-write hazard.
#include <gtest/gtest.h>

#include "runtime/context.hpp"
#include "runtime/sequence.hpp"
#include "support/test_support.hpp"
#include "support/vulkan_fixture.hpp"
#include "vkflow_spirv.hpp"

namespace vkflow::rt {
namespace {

TEST(SyncValidation, IsOnAndReportsAnUnsynchronisedWrite) {
  VKFLOW_REQUIRE_VALIDATION_LAYER();
  ContextOptions options;
  options.validation = true;  // whatever VKFLOW_VALIDATION says
  auto created = Context::create(options);
  ASSERT_TRUE(created.ok()) << created.error().message;
  const std::shared_ptr<Context> ctx = *created;
  auto status = capture([&] {
    Buffer buffer = ctx->allocator().create(64 * sizeof(float), MemoryKind::kDevice, "x");
    Buffer copy = ctx->allocator().create(64 * sizeof(float), MemoryKind::kDevice, "copy");
    const Pipeline& fill =
        ctx->pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {64, 1, 1}, {}});
    struct {
      uint32_t count;
      float value;
    } push{64, 1.f};
    Sequence seq(*ctx);
    seq.begin();
    seq.dispatch(fill, {in(buffer)}, Sequence::bytes_of(push), {1, 1, 1});
    seq.copy(buffer, copy, 64 * sizeof(float));
    seq.end();
    seq.submit_and_wait();
  });
  ASSERT_TRUE(status.ok()) << status.error().message;
  const auto messages = ctx->validation_messages();
  ASSERT_FALSE(messages.empty()) << "synchronization validation is off";
  EXPECT_NE(messages.front().find("SYNC-HAZARD-READ-AFTER-WRITE"), std::string::npos)
      << messages.front();
}

}  // namespace
}  // namespace vkflow::rt
