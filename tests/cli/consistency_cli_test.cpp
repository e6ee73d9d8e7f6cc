// `vkflow flow --backward OUT --consistency MASK.png`: the backward flow equals the flow of the
// swapped pair, and the mask agrees with exact occlusion masks (generated scenes,
// training/synthetic.py) and with Sintel's, using the official RAFT-small weights.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <utility>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

// Two threshold settings: the usual ones (the default, alpha 0.01, beta 0.5), which also flag
// RAFT-small's wrong flow, and the occlusion ones the README documents (alpha 0.5, beta 4),
// calibrated by scripts/consistency_thresholds.py on generated scenes of another seed than
// these. Measured on lavapipe with the default 12 iterations: mean agreement over the 8
// generated 320x256 scenes (seed 7), then Sintel clean alley_1 and cave_2 2->3. The bounds sit
// a little under, for another device's rounding.
struct Thresholds {
  const char* name;
  std::vector<std::string> options;
  double generated_bound;  // measured 85.86 % and 95.05 %
  double alley_bound;      // measured 95.90 % and 97.09 %
  double cave_bound;       // measured 92.36 % and 94.32 %
};
const Thresholds kThresholds[] = {
    {"usual", {}, 0.845, 0.95, 0.915},
    {"occlusion", {"--consistency-alpha", "0.5", "--consistency-beta", "4"}, 0.94, 0.965, 0.935},
};
constexpr int kScenes = 8;

fs::path official_weights() {
  return testing::binary_dir() / "official/raft-small.safetensors";
}

#define REQUIRE_OFFICIAL_WEIGHTS()                                                       \
  do {                                                                                   \
    if (!fs::exists(official_weights())) {                                               \
      if (testing::in_ci()) FAIL() << "missing " << official_weights();                  \
      GTEST_SKIP() << "no " << official_weights() << " (ctest's official_weights step)"; \
    }                                                                                    \
  } while (0)

// The share of pixels where the mask (white = consistent) says "not occluded" exactly where
// the occlusion mask (white = occluded) does.
double agreement(const fs::path& mask_png, const fs::path& occlusion_png) {
  const cv::Mat mask = cv::imread(mask_png.string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat occluded = cv::imread(occlusion_png.string(), cv::IMREAD_GRAYSCALE);
  EXPECT_FALSE(mask.empty()) << mask_png;
  EXPECT_EQ(mask.size(), occluded.size()) << occlusion_png;
  if (mask.empty() || mask.size() != occluded.size()) return 0;
  size_t agree = 0;
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      agree += (mask.at<uint8_t>(y, x) > 127) == (occluded.at<uint8_t>(y, x) <= 127);
  return double(agree) / double(mask.total());
}

// `--consistency MASK` and the setting's threshold options.
std::vector<std::string> mask_options(const Thresholds& t, const fs::path& mask) {
  std::vector<std::string> options{"--consistency", mask.string()};
  options.insert(options.end(), t.options.begin(), t.options.end());
  return options;
}

class ConsistencyCliTest : public testing::ToolTest {
 protected:
  // Generated scenes with exact occlusion masks, made once per build tree.
  static fs::path synthetic_scenes(int count) {
    const fs::path dir = testing::binary_dir() / "consistency_scenes";
    if (fs::exists(dir / (scene(count - 1) + "_occ.png"))) return dir;
    const std::string cmd = "cd " + testing::source_dir().string() +
                            " && " VKFLOW_PYTHON " -m training.synthetic --out " + dir.string() +
                            " --count " + std::to_string(count) +
                            " --seed 7 --size 256x320 >/dev/null";
    EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
    return dir;
  }
  static std::string scene(int i) {
    char name[8];
    std::snprintf(name, sizeof name, "%05d", i);
    return name;
  }
  testing::ToolResult flow(const fs::path& a, const fs::path& b,
                           const std::vector<std::string>& extra) const {
    std::vector<std::string> args{"flow", a.string(), b.string(), "--weights",
                                  official_weights().string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return run(args);
  }
};

TEST_F(ConsistencyCliTest, HelpNamesTheOptions) {
  const auto r = run({"help", "flow"});
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* option :
       {"--backward OUT", "--consistency M.png", "--consistency-alpha", "--consistency-beta"})
    EXPECT_NE(r.out.find(option), std::string::npos) << option;
}

TEST_F(ConsistencyCliTest, MaskMustBePng) {
  const auto r = run({"flow", "a.png", "b.png", "--consistency", path("mask.jpg").string()});
  EXPECT_EQ(r.status, 2) << r.err;
  EXPECT_NE(r.err.find("--consistency"), std::string::npos) << r.err;
}

TEST_F(ConsistencyCliTest, BackwardFileIsTheSwappedPairsFlow) {
  REQUIRE_OFFICIAL_WEIGHTS();
  const fs::path dir = synthetic_scenes(kScenes);
  const fs::path img1 = dir / (scene(0) + "_img1.ppm"), img2 = dir / (scene(0) + "_img2.ppm");
  const auto both = flow(img1, img2,
                         {"--iters", "4", "--backward", path("b.flo").string(), "--consistency",
                          path("m.png").string()});
  ASSERT_EQ(both.status, 0) << both.err;
  EXPECT_NE(both.out.find("forward-backward consistent: "), std::string::npos) << both.out;
  const auto swapped = flow(img2, img1, {"--iters", "4", "-o", path("swapped.flo").string()});
  ASSERT_EQ(swapped.status, 0) << swapped.err;
  EXPECT_EQ(testing::file_text(path("b.flo")), testing::file_text(path("swapped.flo")));
}

TEST_F(ConsistencyCliTest, AgreesWithExactOcclusionOfGeneratedScenes) {
  REQUIRE_OFFICIAL_WEIGHTS();
  const fs::path dir = synthetic_scenes(kScenes);
  for (const Thresholds& t : kThresholds) {
    double sum = 0;
    for (int i = 0; i < kScenes; ++i) {
      const std::string name = scene(i);
      const fs::path mask = path(name + "_" + t.name + ".png");
      const std::vector<std::string> options = mask_options(t, mask);
      const auto r = flow(dir / (name + "_img1.ppm"), dir / (name + "_img2.ppm"), options);
      ASSERT_EQ(r.status, 0) << r.err;
      const double a = agreement(mask, dir / (name + "_occ.png"));
      std::printf("%s thresholds, scene %s: %.2f %% agreement\n", t.name, name.c_str(), 100 * a);
      sum += a;
    }
    const double mean = sum / kScenes;
    std::printf("%s thresholds, generated scenes: mean agreement %.2f %%\n", t.name, 100 * mean);
    EXPECT_GE(mean, t.generated_bound) << t.name;
  }
}

TEST_F(ConsistencyCliTest, AgreesWithSintelOcclusions) {
  REQUIRE_OFFICIAL_WEIGHTS();
  for (const Thresholds& t : kThresholds) {
    for (const auto& [scene_name, bound] :
         {std::pair<std::string, double>{"alley_1", t.alley_bound}, {"cave_2", t.cave_bound}}) {
      VKFLOW_REQUIRE_SHARED("data/sintel/occlusions/" + scene_name + "/frame_0002.png");
      const fs::path frames = testing::shared_dir() / "data/sintel/clean" / scene_name;
      const fs::path mask = path(scene_name + "_" + t.name + ".png");
      const std::vector<std::string> options = mask_options(t, mask);
      const auto r = flow(frames / "frame_0002.png", frames / "frame_0003.png", options);
      ASSERT_EQ(r.status, 0) << r.err;
      const double a = agreement(
          mask, testing::shared_dir() / "data/sintel/occlusions" / scene_name / "frame_0002.png");
      std::printf("%s thresholds, sintel clean %s 2->3: %.2f %% agreement\n", t.name,
                  scene_name.c_str(), 100 * a);
      EXPECT_GE(a, bound) << t.name << " " << scene_name;
    }
  }
}

}  // namespace
}  // namespace vkflow
