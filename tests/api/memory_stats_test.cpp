// Engine::memory_stats: the allocator's figures through the public API. Oracles that do not
// come from the allocator: the bytes a session's buffers must at least hold (worked out here
// from the input size), the buffers' return on a session's destruction, and the budget an
// engine was given.
#include <gtest/gtest.h>

#include "api_fixtures.hpp"

namespace vkflow::api_test {
namespace {

void expect_consistent(const DeviceMemoryStats& m) {
  EXPECT_LE(m.live_bytes, m.peak_live_bytes);
  EXPECT_LE(m.peak_live_bytes, m.reserved_bytes) << "live buffers lie in reserved blocks";
  EXPECT_GE(m.allocations, 1u);
}

TEST(ApiMemoryStats, FollowsTheSessionsBuffers) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  const DeviceMemoryStats at_start = engine->memory_stats();
  expect_consistent(at_start);
  EXPECT_GT(at_start.live_bytes, 0u) << "the weights are on the device";

  EstimateOptions options;
  options.iterations = 2;
  options.correlation = CorrelationMode::kVolume;
  DeviceMemoryStats with_session;
  {
    auto session = engine->create_session();
    ASSERT_TRUE(session.ok());
    EXPECT_EQ(engine->memory_stats().live_bytes, at_start.live_bytes) << "buffers come at frame 1";
    auto flow = (*session)->estimate(c.view1(), c.view2(), options);
    ASSERT_TRUE(flow.ok()) << flow.error().message;
    with_session = engine->memory_stats();
    expect_consistent(with_session);
    // At least: level 0 of the correlation volume ((H/8 · W/8)² floats), the two images as
    // float RGB and the full-resolution flow (8 floats a pixel).
    const uint64_t pixels = uint64_t(c.width) * c.height, cells = pixels / 64;
    const uint64_t at_least = (cells * cells + 8 * pixels) * sizeof(float);
    EXPECT_GE(with_session.live_bytes - at_start.live_bytes, at_least);
    EXPECT_GE(with_session.peak_live_bytes, with_session.live_bytes);

    // Steady state: a second frame of the same size reserves and allocates nothing more.
    ASSERT_TRUE((*session)->estimate(c.view1(), c.view2(), options).ok());
    const DeviceMemoryStats again = engine->memory_stats();
    EXPECT_EQ(again.reserved_bytes, with_session.reserved_bytes);
    EXPECT_EQ(again.allocations, with_session.allocations);
    EXPECT_EQ(again.live_bytes, with_session.live_bytes);
  }
  // The session's buffers went back to the blocks, which stay reserved.
  const DeviceMemoryStats after = engine->memory_stats();
  EXPECT_EQ(after.live_bytes, at_start.live_bytes);
  EXPECT_EQ(after.reserved_bytes, with_session.reserved_bytes);
  EXPECT_EQ(after.peak_live_bytes, with_session.peak_live_bytes);
}

TEST(ApiMemoryStats, StaysWithinTheBudget) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  EngineOptions options;
  options.device_memory_budget = uint64_t(48) << 20;
  auto engine = Engine::create(weights_path("raft_small"), options);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  auto session = (*engine)->create_session();
  ASSERT_TRUE(session.ok());
  EstimateOptions estimate;
  estimate.iterations = 1;
  ASSERT_TRUE((*session)->estimate(c.view1(), c.view2(), estimate).ok());
  const DeviceMemoryStats m = (*engine)->memory_stats();
  expect_consistent(m);
  EXPECT_LE(m.reserved_bytes, options.device_memory_budget);
}

}  // namespace
}  // namespace vkflow::api_test
