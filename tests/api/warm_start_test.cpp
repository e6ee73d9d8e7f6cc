// Forward splatting (RAFT's forward_interpolate) against a brute-force nearest search, and the
// session's warm start against the estimator driven by hand.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "api_fixtures.hpp"
#include "raft/estimator.hpp"
#include "raft/warm_start.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"

namespace vkflow::api_test {
namespace {

// The obvious O(N^2) version: every pixel takes the flow of the nearest moved point strictly
// inside the grid, ties to the lowest source pixel; zero flow when no point is inside. Points
// move by direction · flow (-1: a backward flow carried to the next frame).
std::vector<float> splat_brute_force(const std::vector<float>& flow, int w, int h,
                                     double direction = 1) {
  std::vector<double> px, py;
  std::vector<size_t> src;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const size_t p = size_t(y) * w + x;
      const double mx = double(x) + direction * flow[2 * p];
      const double my = double(y) + direction * flow[2 * p + 1];
      if (mx > 0 && mx < w && my > 0 && my < h) {
        px.push_back(mx);
        py.push_back(my);
        src.push_back(p);
      }
    }
  std::vector<float> out(flow.size(), 0.f);
  if (src.empty()) return out;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double best = INFINITY;
      size_t arg = 0;
      for (size_t i = 0; i < src.size(); ++i) {
        const double dx = px[i] - x, dy = py[i] - y, d2 = dx * dx + dy * dy;
        if (d2 < best) {  // strict: the first (lowest index) of equals stays
          best = d2;
          arg = i;
        }
      }
      const size_t q = size_t(y) * w + x;
      out[2 * q] = flow[2 * src[arg]];
      out[2 * q + 1] = flow[2 * src[arg] + 1];
    }
  return out;
}

std::vector<float> random_flow(int w, int h, float scale, uint32_t seed, bool quantised) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> d(-scale, scale);
  std::vector<float> f(size_t(2) * w * h);
  for (auto& v : f) v = quantised ? std::round(d(rng) * 2.f) / 2.f : d(rng);
  return f;
}

TEST(ForwardSplat, MatchesBruteForce) {
  raft::ForwardSplat splat;
  struct Case {
    int w, h;
    float scale;
    bool quantised;  // half-pixel flows: many exact ties, which must break the same way
  };
  const Case cases[] = {{20, 16, 1.5f, false}, {25, 17, 6.f, false}, {20, 16, 3.f, true},
                        {7, 5, 30.f, false},   {1, 1, 0.3f, false},  {40, 24, 2.f, true}};
  uint32_t seed = 1;
  for (const Case& c : cases) {
    const auto flow = random_flow(c.w, c.h, c.scale, seed++, c.quantised);
    std::vector<float> out(flow.size());
    splat.run(flow, c.w, c.h, out);  // the same object across sizes: scratch is reused
    EXPECT_TRUE(out == splat_brute_force(flow, c.w, c.h)) << c.w << "x" << c.h << " " << c.scale;
    splat.run(flow, c.w, c.h, out, -1.f);
    EXPECT_TRUE(out == splat_brute_force(flow, c.w, c.h, -1))
        << "direction -1, " << c.w << "x" << c.h << " " << c.scale;
  }
}

TEST(ForwardSplat, SpecialFlows) {
  raft::ForwardSplat splat;
  const int w = 12, h = 9;
  std::vector<float> out(size_t(2) * w * h, 5.f);
  // Zero flow: pixel (0, y) and (x, 0) sit on the open boundary and are dropped, so the first
  // row and column take their nearest interior neighbour's (zero) flow; all zero.
  std::vector<float> zero(out.size(), 0.f);
  splat.run(zero, w, h, out);
  EXPECT_TRUE(out == zero);
  // Everything leaves the grid: no points, zero flow (scipy would fail; RAFT's caller never
  // sees this case on real video).
  std::vector<float> away(out.size(), 100.f);
  splat.run(away, w, h, out);
  EXPECT_TRUE(out == zero);
  // A uniform translation by (1.25, 0.5): every pixel that has a source takes that flow.
  std::vector<float> shift(out.size());
  for (size_t p = 0; p < shift.size() / 2; ++p) {
    shift[2 * p] = 1.25f;
    shift[2 * p + 1] = 0.5f;
  }
  splat.run(shift, w, h, out);
  EXPECT_TRUE(out == shift);
  EXPECT_TRUE(out == splat_brute_force(shift, w, h));
  // NaN flow never becomes a point.
  std::vector<float> nan = shift;
  nan[0] = NAN;
  splat.run(nan, w, h, out);
  EXPECT_TRUE(out == splat_brute_force(nan, w, h));
}

TEST(ForwardSplat, RejectsWrongSizes) {
  raft::ForwardSplat splat;
  std::vector<float> flow(10), out(12);
  EXPECT_THROW(splat.run(flow, 2, 3, out), Exception);
}

// Session warm start == the estimator given the brute-force splat of the previous low flow.
TEST(ApiWarmStart, SessionSplatsThePreviousFrame) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  EstimateOptions options;
  options.iterations = 3;
  options.warm_start = true;
  auto first = (*session)->estimate(c.view1(), c.view2(), options);  // cold: no previous
  ASSERT_TRUE(first.ok()) << first.error().message;
  auto second = (*session)->estimate(c.view1(), c.view2(), options);  // warm
  ASSERT_TRUE(second.ok()) << second.error().message;
  (*session)->reset_warm_start();
  auto third = (*session)->estimate(c.view1(), c.view2(), options);  // cold again
  ASSERT_TRUE(third.ok()) << third.error().message;
  EXPECT_TRUE(third->uv == first->uv);
  EXPECT_FALSE(second->uv == first->uv);

  // By hand on the internal estimator.
  auto ctx = rt::Context::create();
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  auto weights = raft::load_weights(weights_path("raft_small"));
  ASSERT_TRUE(weights.ok());
  auto model = raft::Model::create(*ctx, *weights);
  ASSERT_TRUE(model.ok());
  raft::Estimator estimator(*model);
  raft::EstimateOptions o;
  o.iterations = 3;
  const raft::HostImage a{c.image1.data(), c.width, c.height, 0, PixelFormat::kRgb8};
  const raft::HostImage b{c.image2.data(), c.width, c.height, 0, PixelFormat::kRgb8};
  auto cold = estimator.estimate(a, b, o);
  ASSERT_TRUE(cold.ok()) << cold.error().message;
  EXPECT_TRUE(cold->flow == first->uv);
  const std::vector<float> init =
      splat_brute_force(cold->flow_low, cold->low_width, cold->low_height);
  o.flow_init = init;
  auto warm = estimator.estimate(a, b, o);
  ASSERT_TRUE(warm.ok()) << warm.error().message;
  EXPECT_TRUE(warm->flow == second->uv);
}

}  // namespace
}  // namespace vkflow::api_test
