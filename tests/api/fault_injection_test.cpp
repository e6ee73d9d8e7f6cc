// The driver's failure paths, each made to happen on purpose (rt::ContextOptions /
// EngineOptions::fault_injection): a lost device, a failed device allocation, a validation
// message. Each is reported as its error code, nothing crashes, and a new engine (or, for an
// allocation, the same session) computes the right flow afterwards. Also: RAFT runs under
// synchronization validation have no message (tests/runtime/sync_validation_test.cpp shows
// that those checks are live).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <iostream>

#include "api_fixtures.hpp"
#include "raft/estimator.hpp"
#include "raft/model.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"
#include "support/vulkan_fixture.hpp"

namespace vkflow::api_test {
namespace {

// Past this many submissions or allocations, engine creation plus one 128x160 frame has
// certainly ended (a frame makes a handful of each).
constexpr uint64_t kMaxPoints = 40;

EstimateOptions two_iterations() {
  EstimateOptions o;
  o.iterations = 2;
  return o;
}

std::vector<float> clean_flow(const GoldenCase& c) {
  auto engine = Engine::create(weights_path("raft_small"));
  EXPECT_TRUE(engine.ok()) << engine.error().message;
  if (!engine.ok()) return {};
  auto session = (*engine)->create_session();
  EXPECT_TRUE(session.ok());
  auto flow = (*session)->estimate(c.view1(), c.view2(), two_iterations());
  EXPECT_TRUE(flow.ok()) << flow.error().message;
  return flow.ok() ? flow->uv : std::vector<float>{};
}

TEST(FaultInjection, LostDeviceIsReportedRefusedAfterwardsAndANewEngineWorks) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  const std::vector<float> reference = clean_flow(c);
  ASSERT_FALSE(reference.empty());

  uint64_t lost_in_creation = 0, lost_in_estimate = 0;
  for (uint64_t n = 1; n <= kMaxPoints; ++n) {
    EngineOptions options;
    options.fault_injection.lose_device_at_submit = n;
    auto engine = Engine::create(weights_path("raft_small"), options);
    if (!engine.ok()) {
      EXPECT_EQ(engine.error().code, ErrorCode::kDeviceLost) << engine.error().message;
      ++lost_in_creation;
      continue;
    }
    auto session = (*engine)->create_session();
    ASSERT_TRUE(session.ok()) << session.error().message;
    auto first = (*session)->estimate(c.view1(), c.view2(), two_iterations());
    if (first.ok()) break;  // the whole frame submitted fewer than n times
    ++lost_in_estimate;
    EXPECT_EQ(first.error().code, ErrorCode::kDeviceLost) << first.error().message;
    EXPECT_NE(first.error().message.find("VK_ERROR_DEVICE_LOST"), std::string::npos)
        << first.error().message;
    // A lost engine does no more work, and says so.
    auto again = (*session)->estimate(c.view1(), c.view2(), two_iterations());
    ASSERT_FALSE(again.ok());
    EXPECT_EQ(again.error().code, ErrorCode::kDeviceLost);
    EXPECT_NE(again.error().message.find("create a new engine"), std::string::npos)
        << again.error().message;
    auto another = (*engine)->create_session();
    ASSERT_FALSE(another.ok());
    EXPECT_EQ(another.error().code, ErrorCode::kDeviceLost);
    // The session and engine go here, after the loss: their destructors must not crash.
  }
  // Creation submits only where the weights go through staging (not on unified memory; the
  // staging path has its own test below).
  std::cout << "device lost during creation at " << lost_in_creation << ", during a frame at "
            << lost_in_estimate << " submission(s)\n";
  EXPECT_GE(lost_in_estimate, 1u) << "no estimate ever submitted";
  // A new engine afterwards computes the same flow, bit for bit.
  EXPECT_TRUE(clean_flow(c) == reference);
}

// On a discrete GPU the weights reach the device through staging copies, so engine creation
// submits and waits: a loss or a timeout there fails the creation with its code, the staging
// memory outlives the copy that reads it, and a new engine afterwards is unaffected.
TEST(FaultInjection, CreationThroughStagingReportsLossAndTimeout) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  const std::vector<float> reference = clean_flow(c);
  ASSERT_FALSE(reference.empty());
  for (uint64_t n : {1, 2, 7}) {
    EngineOptions lose;
    lose.fault_injection.force_staging = true;
    lose.fault_injection.lose_device_at_submit = n;
    auto lost = Engine::create(weights_path("raft_small"), lose);
    ASSERT_FALSE(lost.ok()) << "submission " << n << " is not in creation";
    EXPECT_EQ(lost.error().code, ErrorCode::kDeviceLost) << lost.error().message;
    EXPECT_NE(lost.error().message.find("VK_ERROR_DEVICE_LOST"), std::string::npos)
        << lost.error().message;

    EngineOptions stall;
    stall.fault_injection.force_staging = true;
    stall.fault_injection.time_out_fence_wait = n;
    auto timed_out = Engine::create(weights_path("raft_small"), stall);
    ASSERT_FALSE(timed_out.ok()) << "fence wait " << n << " is not in creation";
    EXPECT_EQ(timed_out.error().code, ErrorCode::kTimeout) << timed_out.error().message;
  }
  // Through staging without a fault: the same flow, bit for bit, and then a plain engine too.
  EngineOptions staging;
  staging.fault_injection.force_staging = true;
  auto engine = Engine::create(weights_path("raft_small"), staging);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  auto session = (*engine)->create_session();
  ASSERT_TRUE(session.ok()) << session.error().message;
  auto flow = (*session)->estimate(c.view1(), c.view2(), two_iterations());
  ASSERT_TRUE(flow.ok()) << flow.error().message;
  EXPECT_TRUE(flow->uv == reference);
  EXPECT_TRUE(clean_flow(c) == reference);
}

// A frame large enough that its workspace needs device memory of its own (past the first
// block, which the weights share), on-the-fly correlation to keep it small otherwise.
struct LargeFrame {
  static constexpr int kWidth = 512, kHeight = 384;
  std::vector<uint8_t> image1, image2;
  LargeFrame() : image1(size_t(3) * kWidth * kHeight), image2(image1.size()) {
    // Smooth texture, the second shifted by (3, 2) px: a definite flow to compute.
    for (int y = 0; y < kHeight; ++y)
      for (int x = 0; x < kWidth; ++x)
        for (int ch = 0; ch < 3; ++ch) {
          auto value = [&](int u, int v) {
            return static_cast<uint8_t>(128 + 60 * std::sin(0.07 * u + 0.9 * ch) +
                                        60 * std::cos(0.05 * v - 0.4 * ch));
          };
          const size_t i = (size_t(y) * kWidth + x) * 3 + ch;
          image1[i] = value(x, y);
          image2[i] = value(x - 3, y - 2);
        }
  }
  ImageView view1() const { return {image1.data(), kWidth, kHeight, 0, PixelFormat::kRgb8}; }
  ImageView view2() const { return {image2.data(), kWidth, kHeight, 0, PixelFormat::kRgb8}; }
  static EstimateOptions options() {
    EstimateOptions o = two_iterations();
    o.correlation = CorrelationMode::kOnTheFly;
    return o;
  }
};

TEST(FaultInjection, FailedAllocationIsReportedAndTheSameSessionRecovers) {
  VKFLOW_REQUIRE_GOLDEN();
  const LargeFrame frame;
  std::vector<float> reference;
  {
    auto engine = Engine::create(weights_path("raft_small"));
    ASSERT_TRUE(engine.ok()) << engine.error().message;
    auto session = (*engine)->create_session();
    ASSERT_TRUE(session.ok());
    auto flow = (*session)->estimate(frame.view1(), frame.view2(), LargeFrame::options());
    ASSERT_TRUE(flow.ok()) << flow.error().message;
    reference = flow->uv;
    ASSERT_GE((*session)->stats().device_allocations, 1u)
        << "the frame allocates no device memory of its own: nothing to test";
  }

  uint64_t failed_in_creation = 0, failed_in_estimate = 0;
  for (uint64_t n = 1; n <= kMaxPoints; ++n) {
    EngineOptions options;
    options.fault_injection.fail_allocation_at = n;
    auto engine = Engine::create(weights_path("raft_small"), options);
    if (!engine.ok()) {
      EXPECT_EQ(engine.error().code, ErrorCode::kOutOfDeviceMemory) << engine.error().message;
      EXPECT_NE(engine.error().message.find("VK_ERROR_OUT_OF_DEVICE_MEMORY"), std::string::npos)
          << engine.error().message;
      ++failed_in_creation;
      continue;
    }
    auto session = (*engine)->create_session();
    ASSERT_TRUE(session.ok()) << session.error().message;
    auto first = (*session)->estimate(frame.view1(), frame.view2(), LargeFrame::options());
    if (first.ok()) {
      EXPECT_TRUE(first->uv == reference) << "allocation " << n << " was never made";
      break;
    }
    ++failed_in_estimate;
    EXPECT_EQ(first.error().code, ErrorCode::kOutOfDeviceMemory) << first.error().message;
    // Only the n-th allocation fails: the next call allocates again and gets it right.
    auto again = (*session)->estimate(frame.view1(), frame.view2(), LargeFrame::options());
    ASSERT_TRUE(again.ok()) << "after a failed allocation " << n << ": " << again.error().message;
    EXPECT_TRUE(again->uv == reference) << "after a failed allocation " << n;
  }
  EXPECT_GE(failed_in_creation, 1u) << "engine creation never allocated device memory";
  EXPECT_GE(failed_in_estimate, 1u) << "no estimate ever allocated device memory";
}

// A flow with NaN or infinite values never comes back as if it were a flow: the call fails
// with kNonFinite, or, with allow_non_finite, returns it with the device's count equal to the
// host's. Weights holding a NaN are refused at load, so the test poisons the flow head's bias
// in memory after that check (as a corrupted upload or a faulty device would).
TEST(NonFinite, FlowWithNaNFailsOrIsCounted) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);  // no padding: the grids coincide
  auto weights = raft::load_weights(weights_path("raft_small"));
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  auto head = weights->convs.find("update_block.flow_head.conv2");
  ASSERT_NE(head, weights->convs.end());
  head->second.bias[1] = NAN;  // the v component of every update
  auto ctx = rt::Context::create();
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  auto model = raft::Model::create(*ctx, *weights);
  ASSERT_TRUE(model.ok()) << model.error().message;
  raft::Estimator estimator(*model);
  const raft::HostImage a{c.image1.data(), c.width, c.height, 0, PixelFormat::kRgb8};
  const raft::HostImage b{c.image2.data(), c.width, c.height, 0, PixelFormat::kRgb8};
  auto host_count = [](const std::vector<float>& v) {
    return uint64_t(std::count_if(v.begin(), v.end(), [](float x) { return !std::isfinite(x); }));
  };
  for (const bool full : {true, false}) {
    raft::EstimateOptions o;
    o.iterations = 2;
    o.full_resolution = full;
    auto refused = estimator.estimate(a, b, o);
    ASSERT_FALSE(refused.ok());
    EXPECT_EQ(refused.error().code, ErrorCode::kNonFinite) << refused.error().message;
    EXPECT_NE(refused.error().message.find("NaN or infinite"), std::string::npos);
    o.allow_non_finite = true;
    auto allowed = estimator.estimate(a, b, o);
    ASSERT_TRUE(allowed.ok()) << allowed.error().message;
    const uint64_t on_host = host_count(full ? allowed->flow : allowed->flow_low);
    EXPECT_GT(on_host, 0u);
    EXPECT_EQ(estimator.non_finite(), on_host) << (full ? "full" : "low") << " resolution";
  }
  // Both directions are counted.
  raft::EstimateOptions o;
  o.iterations = 2;
  std::vector<float> fwd(size_t(2) * c.width * c.height), bwd(fwd.size());
  std::vector<uint8_t> mask(size_t(c.width) * c.height);
  const raft::FlowTarget f{fwd.data(), c.width, c.height, 0}, g{bwd.data(), c.width, c.height, 0};
  const Status both = estimator.estimate_bidirectional_into(a, b, o, f, g, mask);
  ASSERT_FALSE(both.ok());
  EXPECT_NE(both.error().message.find("in the backward flow"), std::string::npos)
      << both.error().message;
  o.allow_non_finite = true;
  ASSERT_TRUE(estimator.estimate_bidirectional_into(a, b, o, f, g, mask).ok());
  EXPECT_EQ(estimator.non_finite(raft::Pass::kForward), host_count(fwd));
  EXPECT_EQ(estimator.non_finite(raft::Pass::kBackward), host_count(bwd));

  // The clean weights through the public API: nothing counted, nothing refused.
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  auto clean = (*session)->estimate(c.view1(), c.view2(), two_iterations());
  ASSERT_TRUE(clean.ok()) << clean.error().message;
  EXPECT_EQ(clean->non_finite, 0u);
  EXPECT_EQ((*session)->last_non_finite(), 0u);
}

// A context with the validation layer forced on (whatever VKFLOW_VALIDATION says).
std::shared_ptr<rt::Context> validating_context(rt::ContextOptions options = {}) {
  options.validation = true;
  auto ctx = rt::Context::create(options);
  EXPECT_TRUE(ctx.ok()) << ctx.error().message;
  return ctx.ok() ? *ctx : nullptr;
}

// Every RAFT path (small and large, volume and on-the-fly, both resolutions) under
// synchronization validation: not one message.
TEST(SyncValidation, RaftRunsHaveNoMessage) {
  VKFLOW_REQUIRE_GOLDEN();
  VKFLOW_REQUIRE_VALIDATION_LAYER();
  auto ctx = validating_context();
  ASSERT_TRUE(ctx);
  for (const char* model_name : {"raft_small", "raft_large"}) {
    const GoldenCase c = load_case(model_name, 128, 160);
    auto weights = raft::load_weights(weights_path(model_name));
    ASSERT_TRUE(weights.ok()) << weights.error().message;
    auto model = raft::Model::create(ctx, *weights);
    ASSERT_TRUE(model.ok()) << model.error().message;
    raft::Estimator estimator(*model);
    const raft::HostImage a{c.image1.data(), c.width, c.height, 0, PixelFormat::kRgb8};
    const raft::HostImage b{c.image2.data(), c.width, c.height, 0, PixelFormat::kRgb8};
    for (const CorrelationMode corr : {CorrelationMode::kVolume, CorrelationMode::kOnTheFly}) {
      for (const bool full : {false, true}) {
        raft::EstimateOptions o;
        o.iterations = 3;
        o.corr = corr;
        o.full_resolution = full;
        auto r = estimator.estimate(a, b, o);
        ASSERT_TRUE(r.ok()) << r.error().message;
      }
    }
  }
  const auto messages = ctx->validation_messages();
  EXPECT_EQ(ctx->validation_message_count(), 0u)
      << "first message:\n"
      << (messages.empty() ? std::string() : messages.front());
}

// A made-up message through the layer's callback path fails the check with kValidation and
// its text; a check from after it passes.
TEST(SyncValidation, InjectedMessageFailsTheCheckWithItsText) {
  VKFLOW_REQUIRE_GOLDEN();
  VKFLOW_REQUIRE_VALIDATION_LAYER();
  rt::ContextOptions options;
  options.fault_injection.validation_message_after_submit = 1;
  auto ctx = validating_context(options);
  ASSERT_TRUE(ctx);
  const uint64_t before = ctx->validation_message_count();
  auto weights = raft::load_weights(weights_path("raft_small"));
  ASSERT_TRUE(weights.ok());
  auto model = raft::Model::create(ctx, *weights);
  ASSERT_TRUE(model.ok()) << model.error().message;
  const GoldenCase c = load_case("raft_small", 128, 160);
  raft::Estimator estimator(*model);
  raft::EstimateOptions o;
  o.iterations = 1;
  auto r = estimator.estimate({c.image1.data(), c.width, c.height, 0, PixelFormat::kRgb8},
                              {c.image2.data(), c.width, c.height, 0, PixelFormat::kRgb8}, o);
  ASSERT_TRUE(r.ok()) << r.error().message;  // the runtime records; the API checks
  const Status failed = capture([&] { ctx->check_validation(before, "the test"); });
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(failed.error().code, ErrorCode::kValidation);
  EXPECT_NE(failed.error().message.find("1 message(s) during the test"), std::string::npos)
      << failed.error().message;
  EXPECT_NE(failed.error().message.find("made-up validation message"), std::string::npos)
      << failed.error().message;
  const Status later = capture([&] { ctx->check_validation(ctx->validation_message_count(), ""); });
  EXPECT_TRUE(later.ok());
}

// The same through the public API: a message during an estimate fails that call with
// kValidation naming it; the session's next call, with no message, succeeds.
TEST(SyncValidation, InjectedMessageFailsThePublicCall) {
  VKFLOW_REQUIRE_GOLDEN();
  VKFLOW_REQUIRE_VALIDATION_LAYER();
  const GoldenCase c = load_case("raft_small", 128, 160);
  EngineOptions options;
  options.validation = true;
  auto engine = Engine::create(weights_path("raft_small"), options);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  auto session = (*engine)->create_session();
  ASSERT_TRUE(session.ok());
  auto clean = (*session)->estimate(c.view1(), c.view2(), two_iterations());
  ASSERT_TRUE(clean.ok()) << clean.error().message;

  EngineOptions injected = options;
  injected.fault_injection.validation_message_after_submit = 1;
  auto faulty = Engine::create(weights_path("raft_small"), injected);
  // Engine creation may itself submit (uploads on a device without host-visible memory): the
  // message then fails creation, which is as much the path under test.
  if (!faulty.ok()) {
    EXPECT_EQ(faulty.error().code, ErrorCode::kValidation) << faulty.error().message;
    return;
  }
  auto faulty_session = (*faulty)->create_session();
  ASSERT_TRUE(faulty_session.ok());
  auto failed = (*faulty_session)->estimate(c.view1(), c.view2(), two_iterations());
  ASSERT_FALSE(failed.ok());
  EXPECT_EQ(failed.error().code, ErrorCode::kValidation);
  EXPECT_NE(failed.error().message.find("made-up validation message"), std::string::npos)
      << failed.error().message;
  auto again = (*faulty_session)->estimate(c.view1(), c.view2(), two_iterations());
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_EQ(again->uv, clean->uv);
}

}  // namespace
}  // namespace vkflow::api_test
