// Shared by the API tests: the golden fixtures (torchvision RAFT with seeded random weights,
// made by tests/golden/make_golden.py into <build>/golden) and a few comparisons.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include "raft/safetensors.hpp"
#include "support/golden_fixtures.hpp"
#include "support/test_support.hpp"
#include "vkflow/vkflow.hpp"

namespace vkflow::api_test {

namespace fs = std::filesystem;

using testing::golden_dir;
inline fs::path weights_path(const std::string& model) {
  return golden_dir() / (model + "_weights.safetensors");
}
inline bool ensure_fixtures(std::string& why) {
  return testing::ensure_golden_fixtures(why);
}

#define VKFLOW_REQUIRE_GOLDEN()                              \
  do {                                                       \
    std::string vkflow_why_;                                 \
    if (!::vkflow::api_test::ensure_fixtures(vkflow_why_)) { \
      if (::vkflow::testing::in_ci()) FAIL() << vkflow_why_; \
      GTEST_SKIP() << vkflow_why_;                           \
    }                                                        \
  } while (0)

// One golden case: the two RGB images and torchvision's flows, interleaved (u, v).
struct GoldenCase {
  int width = 0, height = 0;
  std::vector<uint8_t> image1, image2;
  std::vector<float> flow_low, flow_up;
  ImageView view1() const { return {image1.data(), width, height, 0, PixelFormat::kRgb8}; }
  ImageView view2() const { return {image2.data(), width, height, 0, PixelFormat::kRgb8}; }
};

inline std::vector<float> interleaved(const st::File& file, const std::string& name) {
  const st::Tensor* t = file.find(name);
  if (!t) return {};
  auto planar = st::to_float32(*t, name);
  if (!planar.ok()) return {};
  const size_t plane = planar->size() / 2;
  std::vector<float> out(planar->size());
  for (size_t p = 0; p < plane; ++p) {
    out[2 * p] = (*planar)[p];
    out[2 * p + 1] = (*planar)[plane + p];
  }
  return out;
}

inline GoldenCase load_case(const std::string& model, int height, int width) {
  GoldenCase c;
  auto file = st::read_safetensors(golden_dir() / (model + "_" + std::to_string(height) + "x" +
                                                   std::to_string(width) + ".safetensors"));
  EXPECT_TRUE(file.ok()) << (file.ok() ? "" : file.error().message);
  if (!file.ok()) return c;
  c.width = width;
  c.height = height;
  c.image1 = file->find("image1")->bytes;
  c.image2 = file->find("image2")->bytes;
  c.flow_low = interleaved(*file, "flow_low");
  c.flow_up = interleaved(*file, "flow_up");
  return c;
}

// Largest absolute difference (infinite for NaN or a size mismatch); printed for the record.
inline double max_abs_diff(const std::vector<float>& got, const std::vector<float>& want,
                           const std::string& what) {
  if (got.size() != want.size() || got.empty()) return INFINITY;
  double worst = 0;
  for (size_t i = 0; i < got.size(); ++i) {
    const double d = std::abs(double(got[i]) - want[i]);
    worst = std::isnan(d) ? INFINITY : std::max(worst, d);
  }
  std::cout << what << ": max |diff| " << worst << " px\n";
  return worst;
}

inline std::shared_ptr<Engine> make_engine(const std::string& model) {
  auto engine = Engine::create(weights_path(model));
  EXPECT_TRUE(engine.ok()) << (engine.ok() ? "" : engine.error().message);
  return engine.ok() ? *engine : nullptr;
}

// The flow of a case on a fresh engine of vkflow's own (the baseline other paths must equal).
inline std::vector<float> own_engine_flow(const std::string& model, const GoldenCase& c,
                                          const EstimateOptions& options) {
  auto engine = make_engine(model);
  if (!engine) return {};
  auto session = engine->create_session();
  EXPECT_TRUE(session.ok()) << (session.ok() ? "" : session.error().message);
  if (!session.ok()) return {};
  auto r = (*session)->estimate(c.view1(), c.view2(), options);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  return r.ok() ? r->uv : std::vector<float>{};
}

}  // namespace vkflow::api_test
