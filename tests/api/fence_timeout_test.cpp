// A fence wait that times out: the call fails with kTimeout, nothing the device may still use
// is freed, and the engine (or a new one) computes the right flow afterwards.
#include <gtest/gtest.h>

#include "api_fixtures.hpp"
#include "raft/estimator.hpp"
#include "raft/model.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"

namespace vkflow::api_test {
namespace {

struct Frame {
  GoldenCase c;
  raft::HostImage a, b;
  raft::EstimateOptions options;
  explicit Frame(GoldenCase g) : c(std::move(g)) {
    a = {c.image1.data(), c.width, c.height, 0, PixelFormat::kRgb8};
    b = {c.image2.data(), c.width, c.height, 0, PixelFormat::kRgb8};
    options.iterations = 2;
  }
};

std::shared_ptr<const raft::Model> model_on(const std::shared_ptr<rt::Context>& ctx) {
  auto weights = raft::load_weights(weights_path("raft_small"));
  EXPECT_TRUE(weights.ok());
  if (!weights.ok()) return nullptr;
  auto model = raft::Model::create(ctx, *weights);
  EXPECT_TRUE(model.ok()) << (model.ok() ? "" : model.error().message);
  return model.ok() ? *model : nullptr;
}

// The injected timeout returns while the device still runs the work, as a real one does.
TEST(FenceTimeout, InjectedTimeoutOfEachWaitIsReportedAndRecovered) {
  VKFLOW_REQUIRE_GOLDEN();
  const Frame frame(load_case("raft_small", 128, 160));

  // A clean run: the reference flow and how many fence waits the first frame makes.
  std::vector<float> reference;
  uint64_t waits_per_frame = 0;
  {
    auto ctx = rt::Context::create();
    ASSERT_TRUE(ctx.ok()) << ctx.error().message;
    auto model = model_on(*ctx);
    ASSERT_TRUE(model);
    raft::Estimator estimator(model);
    auto r = estimator.estimate(frame.a, frame.b, frame.options);
    ASSERT_TRUE(r.ok()) << r.error().message;
    reference = r->flow;
  }
  // A timeout at the 1st, 2nd, ... fence wait until a frame makes no more waits.
  for (uint64_t n = 1; n <= 8; ++n) {
    rt::ContextOptions options;
    options.fault_injection.time_out_fence_wait = n;
    auto ctx = rt::Context::create(options);
    ASSERT_TRUE(ctx.ok()) << ctx.error().message;
    auto model = model_on(*ctx);
    ASSERT_TRUE(model);
    auto estimator = std::make_unique<raft::Estimator>(model);
    auto first = estimator->estimate(frame.a, frame.b, frame.options);
    if (first.ok()) {
      waits_per_frame = n - 1;
      break;
    }
    EXPECT_EQ(first.error().code, ErrorCode::kTimeout) << first.error().message;
    EXPECT_NE(first.error().message.find(" ms"), std::string::npos) << first.error().message;
    if (n % 2 == 1) {
      // Destroyed at once, the work possibly still running: the destructors wait for it.
      estimator = std::make_unique<raft::Estimator>(model);
    } else {
      (*ctx)->settle();
      EXPECT_FALSE((*ctx)->has_unfinished_work());
    }
    auto again = estimator->estimate(frame.a, frame.b, frame.options);
    ASSERT_TRUE(again.ok()) << again.error().message;
    EXPECT_TRUE(again->flow == reference) << "after a timeout at fence wait " << n;
  }
  EXPECT_GE(waits_per_frame, 1u) << "no fence wait was ever made";
}

// A real timeout through the public API: a 1 ms limit on a CPU device.
TEST(FenceTimeout, EngineTimeoutIsAnErrorAndANewEngineWorks) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  EstimateOptions options;
  options.iterations = 2;
  const std::vector<float> reference = own_engine_flow("raft_small", c, options);
  ASSERT_FALSE(reference.empty());

  EngineOptions hasty;
  hasty.fence_timeout_ms = 1;
  auto engine = Engine::create(weights_path("raft_small"), hasty);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  {
    auto session = (*engine)->create_session();
    ASSERT_TRUE(session.ok());
    auto r = (*session)->estimate(c.view1(), c.view2(), options);
    // A fast GPU may finish a frame within the 1 ms limit, and then cannot time out here (the
    // injected-timeout test covers the path on every device). A CPU device (lavapipe, as in
    // CI) takes hundreds of ms per frame: there a success means the limit was not applied.
    if (r.ok()) {
      if ((*engine)->device().is_cpu) FAIL() << "a CPU device finished a frame within 1 ms";
      GTEST_SKIP() << "the device finished a frame within 1 ms";
    }
    EXPECT_EQ(r.error().code, ErrorCode::kTimeout) << r.error().message;
    // Destroyed right away, with the work possibly still running: the session waits for it.
  }
  engine->reset();

  auto fresh = make_engine("raft_small");
  ASSERT_TRUE(fresh);
  auto session = fresh->create_session();
  ASSERT_TRUE(session.ok());
  auto r = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(r->uv == reference);
}

}  // namespace
}  // namespace vkflow::api_test
