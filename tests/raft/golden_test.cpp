// RAFT end to end on Vulkan against torchvision 0.14 (the independent reference): seeded random
// weights, exported by weights/convert.py, run through both by tests/golden/make_golden.py.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "raft/estimator.hpp"
#include "raft/safetensors.hpp"
#include "raft/weights.hpp"
#include "support/golden_fixtures.hpp"
#include "support/test_support.hpp"
#include "support/vulkan_fixture.hpp"

namespace vkflow::raft {
namespace {

namespace fs = std::filesystem;

using testing::golden_dir;

std::vector<float> tensor_f32(const st::File& f, const std::string& name) {
  const st::Tensor* t = f.find(name);
  if (!t) return {};
  auto v = st::to_float32(*t, name);
  return v.ok() ? *v : std::vector<float>{};
}

struct Case {
  std::string model;  // raft_large / raft_small
  int height, width;
  CorrelationMode corr;
};

std::string case_name(const ::testing::TestParamInfo<Case>& info) {
  return info.param.model + "_" + std::to_string(info.param.height) + "x" +
         std::to_string(info.param.width) + "_" + to_string(info.param.corr);
}

class GoldenTest : public testing::VulkanTest, public ::testing::WithParamInterface<Case> {};

// Planar 1×2×h×w (torch) to interleaved u, v.
std::vector<float> interleave(const std::vector<float>& planar) {
  const size_t plane = planar.size() / 2;
  std::vector<float> out(planar.size());
  for (size_t p = 0; p < plane; ++p) {
    out[2 * p] = planar[p];
    out[2 * p + 1] = planar[plane + p];
  }
  return out;
}

void compare(const std::vector<float>& got, const std::vector<float>& want, double max_tol,
             const std::string& what) {
  ASSERT_EQ(got.size(), want.size()) << what;
  double worst = 0, sum = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    const double d = std::abs(double(got[i]) - want[i]);
    worst = std::isnan(d) ? INFINITY : std::max(worst, d);
    sum += d;
  }
  std::cout << what << ": max |diff| " << worst << " px, mean " << sum / double(got.size())
            << " px\n";
  EXPECT_LE(worst, max_tol) << what;
}

TEST_P(GoldenTest, MatchesTorchvision) {
  const Case& c = GetParam();
  std::string why;
  if (!testing::ensure_golden_fixtures(why)) {
    if (testing::in_ci()) FAIL() << why;
    GTEST_SKIP() << why;
  }
  auto weights = load_weights(golden_dir() / (c.model + "_weights.safetensors"));
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  auto model = Model::create(context_, *weights);
  ASSERT_TRUE(model.ok()) << model.error().message;
  auto fixture =
      st::read_safetensors(golden_dir() / (c.model + "_" + std::to_string(c.height) + "x" +
                                           std::to_string(c.width) + ".safetensors"));
  ASSERT_TRUE(fixture.ok()) << fixture.error().message;
  const st::Tensor* im1 = fixture->find("image1");
  const st::Tensor* im2 = fixture->find("image2");
  ASSERT_TRUE(im1 && im2);

  Estimator estimator(*model);
  EstimateOptions opts;
  opts.iterations = 12;
  opts.corr = c.corr;
  HostImage a{im1->bytes.data(), c.width, c.height, 0, PixelFormat::kRgb8};
  HostImage b{im2->bytes.data(), c.width, c.height, 0, PixelFormat::kRgb8};
  auto result = estimator.estimate(a, b, opts);
  ASSERT_TRUE(result.ok()) << result.error().message;
  EXPECT_EQ(result->corr_used, c.corr);

  // Measured on lavapipe: max |diff| <= 1e-5 px (low) and 7e-5 px (full) for every case. fp32
  // in another summation order drifts by ~1e-6 per op and 12 recurrent updates amplify it
  // little; 1e-4 px (1/10 of the 1e-3 bound) leaves room for other devices' rounding.
  // The full-resolution flow is 8x the low one, plus the softmax, so its bound is 8x.
  compare(result->flow_low, interleave(tensor_f32(*fixture, "flow_low")), 1e-4, "flow_low");
  compare(result->flow, interleave(tensor_f32(*fixture, "flow_up")), 8e-4, "flow_up");

  // The same estimator again (recorded sequence and buffers reused) gives identical output.
  auto again = estimator.estimate(a, b, opts);
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_EQ(again->flow_low, result->flow_low);
}

std::vector<Case> cases() {
  std::vector<Case> out;
  for (const char* m : {"raft_small", "raft_large"})
    for (auto [h, w] : {std::pair{128, 160}, std::pair{136, 200}, std::pair{130, 197}})
      for (CorrelationMode mode : {CorrelationMode::kVolume, CorrelationMode::kOnTheFly})
        out.push_back({m, h, w, mode});
  return out;
}

INSTANTIATE_TEST_SUITE_P(Torchvision, GoldenTest, ::testing::ValuesIn(cases()), case_name);

}  // namespace
}  // namespace vkflow::raft
