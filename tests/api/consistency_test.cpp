// Session::estimate_bidirectional: the backward flow is bitwise what a forward call on the
// swapped pair gives (both correlation modes, both models), the forward flow bitwise the plain
// forward call's, and the mask what the scalar reference computes from the two returned flows.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "api_fixtures.hpp"
#include "raft/estimator.hpp"
#include "raft/model.hpp"
#include "raft/reference/reference.hpp"
#include "raft/warm_start.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"
#include "vkflow/vkflow.h"

namespace vkflow::api_test {
namespace {

namespace ref = vkflow::reference;

// Interleaved (u, v) as a 1×2×H×W reference tensor.
ref::Tensor planar(const Flow& flow) {
  ref::Tensor t(1, 2, flow.height, flow.width);
  for (int y = 0; y < flow.height; ++y)
    for (int x = 0; x < flow.width; ++x) {
      const size_t p = size_t(y) * flow.width + x;
      t.at(0, 0, y, x) = flow.uv[2 * p];
      t.at(0, 1, y, x) = flow.uv[2 * p + 1];
    }
  return t;
}

size_t differing_values(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size()) return std::max(a.size(), b.size());
  size_t n = 0;
  for (size_t i = 0; i < a.size(); ++i) n += std::memcmp(&a[i], &b[i], sizeof(float)) != 0;
  return n;
}

struct Case {
  const char* model;
  CorrelationMode mode;
  int height, width;
  float beta;  // loose enough that the random-weight flows give both outcomes
};

class BidirectionalTest : public ::testing::TestWithParam<Case> {};

TEST_P(BidirectionalTest, BackwardIsTheSwappedForwardBitForBit) {
  VKFLOW_REQUIRE_GOLDEN();
  const Case c = GetParam();
  const GoldenCase pair = load_case(c.model, c.height, c.width);
  auto engine = Engine::create(weights_path(c.model));
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  auto both_session = (*engine)->create_session();
  auto plain_session = (*engine)->create_session();
  ASSERT_TRUE(both_session.ok() && plain_session.ok());
  EstimateOptions options;
  options.iterations = 4;
  options.correlation = c.mode;
  const ConsistencyOptions thresholds{0.05f, c.beta};
  auto both =
      (*both_session)->estimate_bidirectional(pair.view1(), pair.view2(), options, thresholds);
  ASSERT_TRUE(both.ok()) << both.error().message;
  auto forward = (*plain_session)->estimate(pair.view1(), pair.view2(), options);
  auto backward = (*plain_session)->estimate(pair.view2(), pair.view1(), options);
  ASSERT_TRUE(forward.ok()) << forward.error().message;
  ASSERT_TRUE(backward.ok()) << backward.error().message;
  EXPECT_EQ(differing_values(both->forward.uv, forward->uv), 0u) << "forward";
  EXPECT_EQ(differing_values(both->backward.uv, backward->uv), 0u) << "backward";
  EXPECT_EQ(both->forward.correlation_used, c.mode);

  // The mask against the scalar twin on the returned flows; a pixel may differ only where the
  // two sides of the threshold are within float rounding (the shader may fuse multiply-adds).
  std::vector<double> margin;
  const ref::Tensor want =
      ref::consistency_mask(planar(both->forward), planar(both->backward), 0, 0, pair.height,
                            pair.width, thresholds.alpha, thresholds.beta, &margin);
  ASSERT_EQ(both->consistent.size(), want.data.size());
  size_t consistent = 0, off_threshold = 0;
  for (size_t i = 0; i < want.data.size(); ++i) {
    consistent += both->consistent[i];
    if (float(both->consistent[i]) != want.data[i] && std::abs(margin[i]) > 1e-4) ++off_threshold;
  }
  EXPECT_EQ(off_threshold, 0u);
  EXPECT_GT(consistent, 0u);
  EXPECT_LT(consistent, want.data.size());
  std::printf("%zu of %zu pixels consistent\n", consistent, want.data.size());

  // The timings name the backward pass and the check.
  bool saw_backward = false, saw_check = false;
  for (const auto& t : both->timings) {
    saw_backward |= t.label.rfind("backward", 0) == 0;
    saw_check |= t.label == "consistency";
  }
  EXPECT_TRUE(saw_backward && saw_check);
}

INSTANTIATE_TEST_SUITE_P(
    Models, BidirectionalTest,
    ::testing::Values(Case{"raft_small", CorrelationMode::kVolume, 130, 197, 2.f},
                      Case{"raft_small", CorrelationMode::kOnTheFly, 130, 197, 2.f},
                      Case{"raft_large", CorrelationMode::kVolume, 136, 200, 400.f}),
    [](const auto& param_info) {
      return std::string(param_info.param.model) +
             (param_info.param.mode == CorrelationMode::kVolume ? "_volume" : "_onthefly");
    });

TEST(Bidirectional, LowResolutionHasNoMask) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase pair = load_case("raft_small", 128, 160);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  EstimateOptions options;
  options.iterations = 2;
  options.resolution = OutputResolution::kLow;
  auto low = (*session)->estimate_bidirectional(pair.view1(), pair.view2(), options);
  ASSERT_TRUE(low.ok()) << low.error().message;
  EXPECT_TRUE(low->consistent.empty());
  EXPECT_EQ(low->backward.width, 20);
  EXPECT_EQ(low->backward.height, 16);
  auto plain = (*session)->estimate(pair.view2(), pair.view1(), options);
  ASSERT_TRUE(plain.ok()) << plain.error().message;
  EXPECT_EQ(differing_values(low->backward.uv, plain->uv), 0u);
}

// Warm start: the forward pass starts from the session's last forward flow (as estimate does),
// the backward pass from the last bidirectional frame's backward flow splatted with direction
// -1 (raft::WarmStart), and cold after a forward-only frame.
TEST(Bidirectional, WarmStartCarriesEachDirection) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase pair = load_case("raft_small", 128, 160);
  auto engine = Engine::create(weights_path("raft_small"));
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  EstimateOptions cold;
  cold.iterations = 3;
  EstimateOptions warm = cold;
  warm.warm_start = true;
  auto both = (*engine)->create_session();
  auto plain = (*engine)->create_session();
  ASSERT_TRUE(both.ok() && plain.ok());
  auto first = (*both)->estimate_bidirectional(pair.view1(), pair.view2(), cold);
  auto second = (*both)->estimate_bidirectional(pair.view1(), pair.view2(), warm);
  ASSERT_TRUE(first.ok() && second.ok());
  ASSERT_TRUE((*plain)->estimate(pair.view1(), pair.view2(), cold).ok());
  auto plain_warm = (*plain)->estimate(pair.view1(), pair.view2(), warm);
  ASSERT_TRUE(plain_warm.ok()) << plain_warm.error().message;
  EXPECT_EQ(differing_values(second->forward.uv, plain_warm->uv), 0u) << "forward";
  EXPECT_NE(differing_values(second->backward.uv, first->backward.uv), 0u)
      << "the backward warm start changed nothing";

  // The backward pass's expected start, from the raft layer: the first frame's backward 1/8
  // flow, splatted with direction -1, starting RAFT on the swapped pair.
  auto weights = raft::load_weights(weights_path("raft_small"));
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  auto ctx = rt::Context::create();
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  auto model = raft::Model::create(*ctx, *weights);
  ASSERT_TRUE(model.ok()) << model.error().message;
  raft::Estimator estimator(*model);
  const raft::HostImage a{pair.image1.data(), pair.width, pair.height, 0, PixelFormat::kRgb8};
  const raft::HostImage b{pair.image2.data(), pair.width, pair.height, 0, PixelFormat::kRgb8};
  raft::EstimateOptions o;
  o.iterations = 3;
  std::vector<float> fwd(size_t(2) * pair.width * pair.height), bwd(fwd.size());
  std::vector<uint8_t> mask(size_t(pair.width) * pair.height);
  const raft::FlowTarget fwd_target{fwd.data(), pair.width, pair.height, 0};
  const raft::FlowTarget bwd_target{bwd.data(), pair.width, pair.height, 0};
  ASSERT_TRUE(estimator.estimate_bidirectional_into(a, b, o, fwd_target, bwd_target, mask).ok());
  const auto [w8, h8] = raft::Estimator::low_size(pair.width, pair.height);
  std::vector<float> previous(size_t(2) * w8 * h8), start(previous.size());
  ASSERT_TRUE(estimator.copy_flow_low(previous, raft::Pass::kBackward).ok());
  raft::ForwardSplat().run(previous, w8, h8, start, -1.f);
  o.flow_init = start;
  auto expected = estimator.estimate(b, a, o);
  ASSERT_TRUE(expected.ok()) << expected.error().message;
  EXPECT_EQ(differing_values(second->backward.uv, expected->flow), 0u) << "backward";

  // After a forward-only frame the backward flow is stale: that pass starts cold.
  ASSERT_TRUE((*both)->estimate(pair.view1(), pair.view2(), warm).ok());
  auto third = (*both)->estimate_bidirectional(pair.view1(), pair.view2(), warm);
  ASSERT_TRUE(third.ok()) << third.error().message;
  EXPECT_EQ(differing_values(third->backward.uv, first->backward.uv), 0u);
  // And a wrong-sized backward start is refused at the raft layer.
  o.flow_init = {};
  o.flow_init_backward = std::span<const float>(start.data(), start.size() - 2);
  EXPECT_EQ(
      estimator.estimate_bidirectional_into(a, b, o, fwd_target, bwd_target, mask).error().code,
      ErrorCode::kInvalidArgument);
}

// Every input format goes through the bidirectional call as through the forward one.
TEST(Bidirectional, GrayInputIsConvertedAsInEstimate) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase pair = load_case("raft_small", 128, 160);
  std::vector<uint8_t> gray1(size_t(pair.width) * pair.height), gray2(gray1.size());
  for (size_t i = 0; i < gray1.size(); ++i) {
    gray1[i] = pair.image1[3 * i + 1];
    gray2[i] = pair.image2[3 * i + 1];
  }
  const ImageView v1{gray1.data(), pair.width, pair.height, 0, PixelFormat::kGray8};
  const ImageView v2{gray2.data(), pair.width, pair.height, 0, PixelFormat::kGray8};
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  EstimateOptions options;
  options.iterations = 2;
  auto both = (*session)->estimate_bidirectional(v1, v2, options);
  auto forward = (*session)->estimate(v1, v2, options);
  auto backward = (*session)->estimate(v2, v1, options);
  ASSERT_TRUE(both.ok() && forward.ok() && backward.ok());
  EXPECT_EQ(differing_values(both->forward.uv, forward->uv), 0u);
  EXPECT_EQ(differing_values(both->backward.uv, backward->uv), 0u);
}

// The C API's bidirectional call gives the C++ call's results, into strided caller memory.
TEST(Bidirectional, CApiMatchesTheCppApi) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase pair = load_case("raft_small", 128, 160);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  EstimateOptions options;
  options.iterations = 2;
  const ConsistencyOptions thresholds{0.02f, 1.f};
  auto want = (*session)->estimate_bidirectional(pair.view1(), pair.view2(), options, thresholds);
  ASSERT_TRUE(want.ok()) << want.error().message;

  const std::string weights = weights_path("raft_small").string();
  vkflow_engine c_engine = nullptr;
  ASSERT_EQ(vkflow_engine_create_from_file(weights.c_str(), nullptr, &c_engine), VKFLOW_OK)
      << vkflow_last_error_message();
  vkflow_session c_session = nullptr;
  ASSERT_EQ(vkflow_session_create(c_engine, &c_session), VKFLOW_OK);
  vkflow_estimate_options c_options;
  vkflow_estimate_options_init(&c_options);
  c_options.iterations = 2;
  const vkflow_consistency_options c_thresholds{sizeof(vkflow_consistency_options), 0.02f, 1.f};
  const size_t stride = size_t(pair.width) * 2 + 6;  // padded rows
  std::vector<float> fwd(stride * pair.height), bwd(stride * pair.height);
  std::vector<uint8_t> mask(size_t(pair.width) * pair.height, 7);
  const vkflow_image im1{pair.image1.data(), pair.width, pair.height, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image im2{pair.image2.data(), pair.width, pair.height, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_flow_buffer out_f{fwd.data(), pair.width, pair.height, stride};
  const vkflow_flow_buffer out_b{bwd.data(), pair.width, pair.height, stride};
  ASSERT_EQ(vkflow_session_estimate_bidirectional(c_session, &im1, &im2, &c_options, &c_thresholds,
                                                  &out_f, &out_b, mask.data()),
            VKFLOW_OK)
      << vkflow_last_error_message();
  const size_t row = size_t(pair.width) * 2;
  for (int y = 0; y < pair.height; ++y) {
    ASSERT_EQ(std::memcmp(fwd.data() + y * stride, want->forward.uv.data() + y * row,
                          row * sizeof(float)),
              0)
        << "forward row " << y;
    ASSERT_EQ(std::memcmp(bwd.data() + y * stride, want->backward.uv.data() + y * row,
                          row * sizeof(float)),
              0)
        << "backward row " << y;
  }
  EXPECT_EQ(mask, want->consistent);
  vkflow_session_destroy(c_session);
  vkflow_engine_destroy(c_engine);
}

}  // namespace
}  // namespace vkflow::api_test
