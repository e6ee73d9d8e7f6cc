#include "vkflow/io/metrics.hpp"

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <string>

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

// "name value" lines printed by tests/io/metrics_reference.py (numpy, its own PNG decoding).
std::map<std::string, double> numpy_metrics(const std::filesystem::path& gt,
                                            const std::filesystem::path& est) {
  const auto script = vkflow::testing::source_dir() / "tests/io/metrics_reference.py";
  const std::string command = std::string("'") + VKFLOW_PYTHON + "' '" + script.string() + "' '" +
                              gt.string() + "' '" + est.string() + "'";
  std::map<std::string, double> values;
  FILE* pipe = ::popen(command.c_str(), "r");
  if (!pipe) return values;
  char name[64];
  double value = 0;
  while (std::fscanf(pipe, "%63s %lf", name, &value) == 2) values[name] = value;
  EXPECT_EQ(::pclose(pipe), 0) << command;
  return values;
}

TEST(MetricsShared, KittiDevkitDemoEqualsNumpy) {
  VKFLOW_REQUIRE_SHARED("data/kitti15_devkit/flow_gt.png");
  const auto dir = vkflow::testing::shared_dir() / "data/kitti15_devkit";
  auto gt = read_flow(dir / "flow_gt.png");
  auto est = read_flow(dir / "flow_est.png");
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  ASSERT_TRUE(est.ok()) << est.error().message;
  auto m = evaluate_flow(*est, *gt);
  ASSERT_TRUE(m.ok()) << m.error().message;
  const auto want = numpy_metrics(dir / "flow_gt.png", dir / "flow_est.png");
  ASSERT_EQ(want.size(), 6u) << "metrics_reference.py printed " << want.size() << " values";
  // Flow values are exact multiples of 1/64, so only the summation order differs: 1e-9 px is
  // ample for the mean, and the fractions are ratios of the same integer counts.
  EXPECT_EQ(double(m->valid_pixels), want.at("valid_pixels"));
  EXPECT_NEAR(m->epe, want.at("epe"), 1e-9);
  EXPECT_NEAR(m->px1, want.at("px1"), 1e-12);
  EXPECT_NEAR(m->px3, want.at("px3"), 1e-12);
  EXPECT_NEAR(m->px5, want.at("px5"), 1e-12);
  EXPECT_NEAR(m->fl_all, want.at("fl_all"), 1e-12);
  std::printf("devkit demo: EPE %.6f px, Fl-all %.2f %% (numpy: %.6f px, %.2f %%)\n", m->epe,
              100 * m->fl_all, want.at("epe"), 100 * want.at("fl_all"));
}

}  // namespace
}  // namespace vkflow::io
