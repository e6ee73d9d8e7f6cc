// The vkflow tool without surprises: messages that say what is wrong, outputs that are what
// their names say, one stated default for the iterations, `epe` and `viz` on existing flow
// files, and `video` outputs named after their frames. Expected numbers and colours are worked
// out here from the definitions (end-point error, Middlebury colour wheel), not by the tool.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

using testing::file_text;

fs::path small_weights() {
  return testing::small_golden_weights();
}

bool contains(const std::string& text, const std::string& piece) {
  return text.find(piece) != std::string::npos;
}

// A 4x2 ground truth and an estimate with known differences per pixel (row-major):
//   0: gt (0, 0)     est (3, 4)      error 5    an outlier (> 3 px and > 5 % of |gt|)
//   1: gt (100, 0)   est (104, 0)    error 4    not an outlier: 4 < 5 % of 100
//   2: gt (1, 1)     est (1, 1)      error 0
//   3: gt (0, 0)     est (0.5, 0)    error 0.5
//   4: gt (-2, 0)    est (-2, 1)     error 1
//   5: gt (0, 0)     est (0, 0)      error 0
//   6: gt (10, 10)   est (10, 12)    error 2
//   7: gt unknown    est (50, 50)    not scored
// Every value is a multiple of 1/64, so the KITTI PNG format holds them exactly.
struct FlowPair {
  io::FlowField estimate, truth;
};

FlowPair known_pair() {
  FlowPair pair{io::make_flow_field(4, 2), io::make_flow_field(4, 2)};
  pair.truth.uv = {0, 0, 100, 0, 1, 1, 0, 0, -2, 0, 0, 0, 10, 10, 0, 0};
  pair.truth.valid[7] = 0;
  pair.estimate.uv = {3, 4, 104, 0, 1, 1, 0.5f, 0, -2, 1, 0, 0, 10, 12, 50, 50};
  return pair;
}

// Per pixel: 5, 4, 0, 0.5, 1, 0, 2 over 7 valid pixels.
constexpr double kExpectedEpe = 12.5 / 7;

struct EpeLine {
  double epe = -1, fl_all = -1, px1 = -1, px3 = -1, px5 = -1;
  int valid = -1, pixels = -1;
};

EpeLine parse_epe(const std::string& out) {
  EpeLine line;
  const int read = std::sscanf(
      out.c_str(), "EPE %lf px, Fl-all %lf %%, <1px %lf %%, <3px %lf %%, <5px %lf %%, %d of %d",
      &line.epe, &line.fl_all, &line.px1, &line.px3, &line.px5, &line.valid, &line.pixels);
  EXPECT_EQ(read, 7) << out;
  return line;
}

class CliUxTest : public testing::ToolTest {
 protected:
  fs::path noise_png(const std::string& name, int size, uint32_t seed) const {
    EXPECT_TRUE(io::write_png(path(name), testing::noise_image(size, size, seed)).ok());
    return path(name);
  }
};

TEST_F(CliUxTest, NumbersOutOfRangeSayWhatIsWrong) {
  const auto negative =
      run({"flow", "a.png", "b.png", "-o", path("x.flo").string(), "--iters", "-3"});
  expect_failure(negative, 2, {"--iters must be between 1 and 1000 (a whole number), got -3"});
  EXPECT_FALSE(contains(negative.err, "needs a value")) << negative.err;
  expect_failure(run({"flow", "a.png", "b.png", "-o", "x.flo", "--iters", "2.5"}), 2,
                 {"--iters expects an integer (a whole number between 1 and 1000), got '2.5'"});
  expect_failure(run({"viz", "f.flo", "-o", path("v.png").string(), "--max-flow", "-.5"}), 2,
                 {"--max-flow must be between 0.001 and 1e+06, got -.5"});
  expect_failure(run({"video", "in", "-o", "out", "--step", "-1"}), 2,
                 {"--step must be between 1 and 100000 (a whole number), got -1"});
  // Options are still options: a missing value after an option is named as such.
  expect_failure(run({"flow", "a.png", "b.png", "-o", "x.flo", "--iters", "--timing"}), 2,
                 {"option --iters needs a value"});
}

TEST_F(CliUxTest, UnknownCommandIsNamedWithTheCommandList) {
  const auto r = run({"nosuch"});
  expect_failure(r, 2,
                 {"unknown command 'nosuch'", "flow, epe, viz, video", "see 'vkflow help'\n"});
  EXPECT_FALSE(contains(r.err, "help '")) << "no empty command name in the pointer: " << r.err;
}

TEST_F(CliUxTest, PicturesAreRefusedUnderOtherFormatsNames) {
  const auto viz = run({"flow", "a.png", "b.png", "--viz", path("out.jpg").string()});
  expect_failure(viz, 2, {"--viz", "'.jpg'", "pictures are written as PNG only"});
  expect_failure(run({"flow", "a.png", "b.png", "--figure", path("fig.jpeg").string()}), 2,
                 {"pictures are written as PNG only"});
  ASSERT_TRUE(io::write_flo(path("f.flo"), known_pair().truth).ok());
  expect_failure(run({"viz", path("f.flo").string(), "-o", path("out.jpg").string()}), 2,
                 {"pictures are written as PNG only"});
  EXPECT_FALSE(fs::exists(path("out.jpg")));
  EXPECT_FALSE(fs::exists(path("fig.jpeg")));
}

TEST_F(CliUxTest, HelpStatesFormatsAndOneDefaultIterationCount) {
  const std::string flow = run({"help", "flow"}).out;
  EXPECT_TRUE(contains(flow, "KITTI 16-bit flow format")) << flow;
  EXPECT_TRUE(contains(flow, "use --viz for one")) << flow;
  EXPECT_TRUE(contains(flow, "default 12")) << flow;
  EXPECT_TRUE(contains(run({"help", "video"}).out, "default 12")) << "flow and video agree";
  const std::string eval = run({"help", "eval"}).out;
  EXPECT_TRUE(contains(eval, "32 Sintel")) << eval;
  EXPECT_TRUE(contains(eval, "24 KITTI, Chairs")) << eval;
  const std::string overview = run({"help"}).out;
  for (const char* command : {"  epe ", "  viz ", "refine 12 times"})
    EXPECT_TRUE(contains(overview, command)) << command << " not in " << overview;
  EXPECT_TRUE(contains(run({"epe", "--help"}).out, "usage: vkflow epe FLOW GT"));
  EXPECT_TRUE(contains(run({"viz", "--help"}).out, "usage: vkflow viz FLOW -o OUT.png"));
  // The example script relies on the tool's default rather than an iteration count of its own.
  const std::string script = file_text(testing::source_dir() / "scripts" / "run_example.sh");
  ASSERT_FALSE(script.empty());
  EXPECT_FALSE(contains(script, "--iters")) << "run_example.sh should use the flow default";
}

TEST_F(CliUxTest, EpeOfAKnownPairInEveryFlowFormat) {
  const FlowPair pair = known_pair();
  // The expectation from the arrays themselves, next to the value worked out by hand above.
  double sum = 0;
  int valid = 0;
  for (size_t i = 0; i < pair.truth.valid.size(); ++i) {
    if (!pair.truth.valid[i]) continue;
    sum += std::hypot(pair.estimate.uv[2 * i] - pair.truth.uv[2 * i],
                      pair.estimate.uv[2 * i + 1] - pair.truth.uv[2 * i + 1]);
    ++valid;
  }
  ASSERT_EQ(valid, 7);
  ASSERT_NEAR(sum / valid, kExpectedEpe, 1e-12);

  ASSERT_TRUE(io::write_flo(path("est.flo"), pair.estimate).ok());
  ASSERT_TRUE(io::write_flo(path("gt.flo"), pair.truth).ok());
  ASSERT_TRUE(io::write_pfm(path("est.pfm"), pair.estimate).ok());
  ASSERT_TRUE(io::write_kitti_png(path("gt.png"), pair.truth).ok());

  for (const auto& [estimate, truth] : std::vector<std::pair<std::string, std::string>>{
           {"est.flo", "gt.flo"}, {"est.pfm", "gt.png"}}) {
    SCOPED_TRACE(estimate + " against " + truth);
    const auto r = run({"epe", path(estimate).string(), path(truth).string()});
    ASSERT_EQ(r.status, 0) << r.err;
    const EpeLine line = parse_epe(r.out);
    EXPECT_NEAR(line.epe, kExpectedEpe, 1e-4);
    EXPECT_NEAR(line.fl_all, 100.0 / 7, 0.01) << "pixel 0 only: pixel 1 is within 5 % of |gt|";
    EXPECT_NEAR(line.px1, 300.0 / 7, 0.01) << "errors 0, 0.5, 0";
    EXPECT_NEAR(line.px3, 500.0 / 7, 0.01) << "errors 0, 0.5, 1, 0, 2";
    EXPECT_NEAR(line.px5, 600.0 / 7, 0.01) << "all but the error of exactly 5";
    EXPECT_EQ(line.valid, 7);
    EXPECT_EQ(line.pixels, 8);
  }

  // A mask that leaves out pixel 0 too: errors 4, 0, 0.5, 1, 0, 2 over 6 pixels, no outlier.
  io::Image mask = io::make_image(4, 2, 255, 255, 255);
  mask.rgb[0] = mask.rgb[1] = mask.rgb[2] = 0;
  ASSERT_TRUE(io::write_png(path("mask.png"), mask).ok());
  const auto masked = run({"epe", path("est.flo").string(), path("gt.flo").string(), "--valid",
                           path("mask.png").string()});
  ASSERT_EQ(masked.status, 0) << masked.err;
  const EpeLine line = parse_epe(masked.out);
  EXPECT_NEAR(line.epe, 7.5 / 6, 1e-4);
  EXPECT_NEAR(line.fl_all, 0, 1e-9);
  EXPECT_EQ(line.valid, 6);

  // Mistakes: sizes that differ, a mask of another size, a missing file, a missing argument.
  ASSERT_TRUE(io::write_flo(path("big.flo"), io::make_flow_field(5, 2)).ok());
  expect_failure(run({"epe", path("est.flo").string(), path("big.flo").string()}), 1,
                 {"the flows differ in size", "4x2", "5x2"});
  ASSERT_TRUE(io::write_png(path("big_mask.png"), io::make_image(5, 2)).ok());
  expect_failure(run({"epe", path("est.flo").string(), path("gt.flo").string(), "--valid",
                      path("big_mask.png").string()}),
                 1, {"--valid", "5x2", "4x2"});
  expect_failure(run({"epe", path("none.flo").string(), path("gt.flo").string()}), 1, {"none.flo"});
  expect_failure(run({"epe", path("est.flo").string()}), 2, {"missing argument GT"});
}

// The Middlebury wheel, worked out from its definition: 55 hues, red to yellow in 15 steps
// (green = floor(255 i / 15)), so straight down (atan2(-v, -u) / pi = -1/2) lands at 13.5,
// halfway between green 221 and 238; straight right at 0, pure red. A colour is
// 1 - r (1 - wheel) for a radius r <= 1 of the saturation radius, and 0.75 wheel beyond it.
TEST_F(CliUxTest, VizRendersAFlowFileWithTheColourCoding) {
  io::FlowField flow = io::make_flow_field(4, 1);
  flow.uv = {0, 0, 0, 5, 10, 0, 0, 0};  // zero, 5 px down, 10 px right, unknown
  flow.valid[3] = 0;
  ASSERT_TRUE(io::write_flo(path("f.flo"), flow).ok());

  const auto pixel = [](const io::Image& image, int x) {
    return std::vector<int>{image.rgb[3 * x], image.rgb[3 * x + 1], image.rgb[3 * x + 2]};
  };
  const auto expect_colour = [](const std::vector<int>& got, std::vector<int> want) {
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(got[c], want[c], 1) << "channel " << c;
  };

  // Saturation at 5 px: down is (255, 229.5, 0) truncated; right at 10 px is dimmed red.
  const auto fixed =
      run({"viz", path("f.flo").string(), "-o", path("fixed.png").string(), "--max-flow", "5"});
  ASSERT_EQ(fixed.status, 0) << fixed.err;
  EXPECT_TRUE(contains(fixed.out, "4x1, max |flow| 10.00 px, full colour at 5.00 px")) << fixed.out;
  const auto fixed_image = io::read_image(path("fixed.png"));
  ASSERT_TRUE(fixed_image.ok());
  ASSERT_EQ(fixed_image->width, 4);
  expect_colour(pixel(*fixed_image, 0), {255, 255, 255});
  expect_colour(pixel(*fixed_image, 1), {255, 229, 0});
  expect_colour(pixel(*fixed_image, 2), {191, 0, 0});
  expect_colour(pixel(*fixed_image, 3), {0, 0, 0});

  // By default the longest vector (10 px) saturates: right is pure red, down at half radius
  // is 255 - 0.5 (255 - 229.5) = 242.25 green and 127.5 blue.
  const auto automatic = run({"viz", path("f.flo").string(), "-o", path("auto.png").string()});
  ASSERT_EQ(automatic.status, 0) << automatic.err;
  const auto auto_image = io::read_image(path("auto.png"));
  ASSERT_TRUE(auto_image.ok());
  expect_colour(pixel(*auto_image, 1), {255, 242, 127});
  expect_colour(pixel(*auto_image, 2), {255, 0, 0});

  expect_failure(run({"viz", path("f.flo").string()}), 2, {"-o OUT.png"});
  expect_failure(run({"viz", path("none.flo").string(), "-o", path("x.png").string()}), 1,
                 {"none.flo"});
}

TEST_F(CliUxTest, VideoNamesOutputsAfterFramesAndCountsPairsPerSecond) {
  fs::create_directories(path("frames"));
  for (int i = 0; i < 3; ++i)
    noise_png("frames/cam_" + std::string(1, char('a' + i)) + ".png", 128,
              static_cast<uint32_t>(i + 1));
  const auto r =
      run({"video", path("frames").string(), "-o", path("out").string(), "--png", "--flo", "--mp4",
           path("out/figure.mp4").string(), "--iters", "1", "--weights", small_weights().string()});
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* name : {"flow_cam_a.flo", "flow_cam_b.flo", "flow_cam_a.png", "flow_cam_b.png"})
    EXPECT_TRUE(fs::exists(path("out") / name)) << name;
  EXPECT_FALSE(fs::exists(path("out/flow_cam_c.flo"))) << "3 frames make 2 pairs";
  EXPECT_FALSE(fs::exists(path("out/flow_000000.flo")));
  EXPECT_TRUE(contains(r.out, "2 pairs, 128x128")) << r.out;
  EXPECT_TRUE(contains(r.out, " pairs/s")) << r.out;
  EXPECT_FALSE(contains(r.out, "frames/s")) << r.out;

  // A video file keeps numbered outputs: its frames have no names.
  const auto video = run({"video", path("out/figure.mp4").string(), "-o", path("numbered").string(),
                          "--iters", "1", "--weights", small_weights().string()});
  ASSERT_EQ(video.status, 0) << video.err;
  EXPECT_TRUE(fs::exists(path("numbered/flow_000000.flo")));
  EXPECT_FALSE(fs::exists(path("numbered/flow_000001.flo"))) << "2 frames make 1 pair";
}

}  // namespace
}  // namespace vkflow
