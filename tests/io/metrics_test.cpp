#include "vkflow/io/metrics.hpp"

#include <cmath>
#include <limits>

#include "io_test_util.hpp"
#include "support/test_support.hpp"

namespace vkflow::io {
namespace {

FlowField field(std::vector<float> uv, std::vector<uint8_t> valid) {
  FlowField flow = make_flow_field(static_cast<int>(valid.size()), 1);
  flow.uv = std::move(uv);
  flow.valid = std::move(valid);
  return flow;
}

TEST(Metrics, PerfectEstimate) {
  const FlowField gt = vkflow::testing::asymmetric_flow(8, 4);
  auto m = evaluate_flow(gt, gt);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->epe, 0.0);
  EXPECT_EQ(m->px1, 1.0);
  EXPECT_EQ(m->fl_all, 0.0);
  EXPECT_EQ(m->valid_pixels, 27u);  // 5 of 32 invalid (i % 7 == 3)
}

TEST(Metrics, HandMadeFieldFollowsTheKittiOutlierDefinition) {
  // Pixel errors: 0.5 (inlier), 4 against |gt| 10 (> 3 px and > 5 %: outlier),
  // 4 against |gt| 100 (> 3 px but only 4 %: not an outlier), and an invalid GT pixel
  // whose huge error must be ignored.
  const FlowField gt = field({0, 0, 10, 0, 100, 0, 0, 0}, {1, 1, 1, 0});
  const FlowField est = field({0.5f, 0, 10, 4, 104, 0, 500, 500}, {1, 1, 1, 1});
  auto m = evaluate_flow(est, gt);
  ASSERT_TRUE(m.ok()) << m.error().message;
  EXPECT_EQ(m->valid_pixels, 3u);
  EXPECT_NEAR(m->epe, (0.5 + 4.0 + 4.0) / 3.0, 1e-12);  // exact inputs; double rounding only
  EXPECT_DOUBLE_EQ(m->px1, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(m->px3, 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(m->px5, 1.0);
  EXPECT_DOUBLE_EQ(m->fl_all, 1.0 / 3.0);
}

TEST(Metrics, EstimateValidityIsIgnoredAndNonFiniteIsAnOutlier) {
  const FlowField gt = field({1, 1, 2, 2}, {1, 1});
  const float nan = std::numeric_limits<float>::quiet_NaN();
  // The estimate calls both pixels invalid; they are scored as computed anyway.
  auto m = evaluate_flow(field({1, 5, nan, 2}, {0, 0}), gt);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->valid_pixels, 2u);
  EXPECT_TRUE(std::isinf(m->epe));
  EXPECT_DOUBLE_EQ(m->fl_all, 1.0);  // 4 px error on |gt| √2, and the NaN pixel
  EXPECT_DOUBLE_EQ(m->px5, 0.5);
}

TEST(Metrics, BadInputsAreErrors) {
  EXPECT_EQ(evaluate_flow(make_flow_field(4, 4), make_flow_field(4, 5)).error().code,
            ErrorCode::kInvalidArgument);
  FlowField no_valid = make_flow_field(4, 4);
  no_valid.valid.assign(16, 0);
  EXPECT_EQ(evaluate_flow(make_flow_field(4, 4), no_valid).error().code,
            ErrorCode::kInvalidArgument);
  FlowField broken = make_flow_field(4, 4);
  broken.uv.resize(3);
  EXPECT_EQ(evaluate_flow(broken, make_flow_field(4, 4)).error().code, ErrorCode::kInvalidArgument);
}

TEST(MetricsShared, KittiDevkitDemo) {
  VKFLOW_REQUIRE_SHARED("data/kitti15_devkit/flow_gt.png");
  const auto dir = vkflow::testing::shared_dir() / "data/kitti15_devkit";
  auto gt = read_flow(dir / "flow_gt.png");
  auto est = read_flow(dir / "flow_est.png");
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  ASSERT_TRUE(est.ok()) << est.error().message;
  auto m = evaluate_flow(*est, *gt);
  ASSERT_TRUE(m.ok()) << m.error().message;
  // Reference numbers from an independent numpy evaluation of the same PNGs. Flow values
  // are exact multiples of 1/64, so only summation order differs: 1e-9 is ample.
  EXPECT_EQ(m->valid_pixels, 111326u);
  EXPECT_NEAR(m->epe, 12.200722590595454, 1e-9);
  EXPECT_NEAR(m->px1, 0.5077789555000629, 1e-12);
  EXPECT_NEAR(m->px3, 0.7139482241345239, 1e-12);
  EXPECT_NEAR(m->px5, 0.7863032894382265, 1e-12);
  EXPECT_NEAR(m->fl_all, 0.20687889621472072, 1e-12);  // Fl-all 20.69 %
}

}  // namespace
}  // namespace vkflow::io
