// `vkflow video` and `vkflow eval` end to end: outputs, steady-state allocations, warm start
// against cold start on a real sequence, each pair's flow and eval's numbers against `vkflow flow`.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <string>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/datasets.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/metrics.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

using ToolRun = testing::ToolResult;
using testing::file_text;

std::string quoted(const std::string& s) {
  return testing::shell_quoted(s);
}

class VideoEvalTest : public testing::ToolTest {};

fs::path golden_weights() {
  return testing::small_golden_weights();
}
fs::path official_weights() {
  return testing::binary_dir() / "official/raft-small.safetensors";
}

// The first `count` frames of sintel_demo, downscaled to 256x128 (lavapipe needs ~1.5 s per
// iteration at the full 1024x436).
fs::path small_sintel_clip(const fs::path& dir, int count) {
  fs::create_directories(dir);
  std::vector<fs::path> frames;
  for (const auto& e : fs::directory_iterator(testing::shared_dir() / "data/sintel_demo"))
    frames.push_back(e.path());
  std::sort(frames.begin(), frames.end());
  for (int i = 0; i < count && i < static_cast<int>(frames.size()); ++i) {
    cv::Mat small;
    cv::resize(cv::imread(frames[i].string()), small, cv::Size(256, 128), 0, 0, cv::INTER_AREA);
    cv::imwrite((dir / frames[i].filename()).string(), small);
  }
  return dir;
}

// Mean |a - b| over the pixels of two flow files.
double mean_difference(const fs::path& a, const fs::path& b) {
  const auto fa = io::read_flo(a);
  const auto fb = io::read_flo(b);
  EXPECT_TRUE(fa.ok() && fb.ok()) << a << " " << b;
  if (!fa.ok() || !fb.ok() || fa->uv.size() != fb->uv.size()) return 1e9;
  double sum = 0;
  for (size_t i = 0; i < fa->uv.size(); i += 2)
    sum += std::hypot(fa->uv[i] - fb->uv[i], fa->uv[i + 1] - fb->uv[i + 1]);
  return sum / static_cast<double>(fa->uv.size() / 2);
}

TEST_F(VideoEvalTest, VideoWritesEveryOutputAndReusesItsBuffers) {
  VKFLOW_REQUIRE_SHARED("data/sintel_demo/frame_0016.png");
  const fs::path clip = small_sintel_clip(path("clip"), 4);
  const ToolRun r = run({"video", clip.string(), "-o", path("out").string(), "--flo", "--png",
                         "--mp4", path("out/figure.mp4").string(), "--iters", "2", "--weights",
                         golden_weights().string(), "--warm-start", "--max-flow", "5"});
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* name :
       {"flow_frame_0016.flo", "flow_frame_0018.flo", "flow_frame_0018.png", "figure.mp4"})
    EXPECT_GT(fs::file_size(path("out") / name), 1000u) << name;
  EXPECT_FALSE(fs::exists(path("out/flow_frame_0019.flo"))) << "4 frames make 3 pairs";
  EXPECT_NE(r.out.find("3 pairs, 256x128"), std::string::npos) << r.out;
  // The steady-state claim: nothing allocated and no buffer created after the first pair.
  EXPECT_NE(r.out.find("after the first pair: 0 allocations, 0 new buffers"), std::string::npos)
      << r.out;
  EXPECT_NE(r.err.find("pair 3/3 frame_0018.png -> frame_0019.png"), std::string::npos) << r.err;

  // --step 2 over a glob: frames 16 -> 18 only.
  const ToolRun stepped =
      run({"video", (clip / "frame_001*.png").string(), "-o", path("step").string(), "--step", "2",
           "--iters", "1", "--weights", golden_weights().string()});
  ASSERT_EQ(stepped.status, 0) << stepped.err;
  EXPECT_NE(stepped.err.find("frame_0016.png -> frame_0018.png"), std::string::npos) << stepped.err;
  EXPECT_TRUE(fs::exists(path("step/flow_frame_0016.flo"))) << ".flo is the default output";
  EXPECT_FALSE(fs::exists(path("step/flow_frame_0018.flo")));

  // A video file as input: the MP4 written above (512x256, 3 frames).
  const ToolRun from_video =
      run({"video", path("out/figure.mp4").string(), "-o", path("from_video").string(), "--iters",
           "1", "--weights", golden_weights().string()});
  ASSERT_EQ(from_video.status, 0) << from_video.err;
  EXPECT_NE(from_video.out.find("2 pairs, 512x256"), std::string::npos) << from_video.out;

  // On a terminal (script(1) provides one) the log lines become a bar with pairs/s and ETA.
  if (fs::exists("/usr/bin/script")) {
    const std::string inner = quoted(VKFLOW_CLI) + " video " + quoted(clip.string()) + " -o " +
                              quoted(path("tty").string()) + " --iters 1 --weights " +
                              quoted(golden_weights().string());
    const std::string cmd = "/usr/bin/script -qc " + quoted(inner) + " /dev/null >" +
                            quoted(path("tty.txt").string()) + " 2>&1";
    ASSERT_EQ(std::system(cmd.c_str()), 0);
    const std::string shown = file_text(path("tty.txt"));
    EXPECT_NE(shown.find("3/3 pairs"), std::string::npos) << shown;
    EXPECT_NE(shown.find("pairs/s  ETA"), std::string::npos) << shown;
    EXPECT_EQ(shown.find("pair 1/3 "), std::string::npos) << "no log lines on a terminal";
  }

  EXPECT_NE(run({"help", "video"}).out.find("--warm-start"), std::string::npos);
  EXPECT_NE(run({"eval", "--help"}).out.find("--dataset NAME"), std::string::npos);
  EXPECT_EQ(run({"video", clip.string()}).status, 2) << "no -o";
  const ToolRun missing = run({"video", path("nothing").string(), "-o", path("x").string()});
  EXPECT_EQ(missing.status, 1);
  EXPECT_NE(missing.err.find("no such file, folder or glob match"), std::string::npos);
}

// Largest |a - b| over the components of two flow files, or infinity when they cannot be
// compared (unreadable, different sizes).
double max_difference(const fs::path& a, const fs::path& b) {
  const auto fa = io::read_flo(a);
  const auto fb = io::read_flo(b);
  EXPECT_TRUE(fa.ok() && fb.ok()) << a << " " << b;
  if (!fa.ok() || !fb.ok() || fa->uv.size() != fb->uv.size())
    return std::numeric_limits<double>::infinity();
  double largest = 0;
  for (size_t i = 0; i < fa->uv.size(); ++i)
    largest = std::max(largest, static_cast<double>(std::fabs(fa->uv[i] - fb->uv[i])));
  return largest;
}

// The values of `vkflow video`, not just its files: every pair's flow must be the one
// `vkflow flow` computes on the same two frames (same engine, weights, iterations and inputs,
// no warm start), so a frame-order, pairing or naming bug shows. The reversed pair gives a
// clearly different flow, so the comparison can tell the order apart.
TEST_F(VideoEvalTest, VideoFlowEqualsFlowOfEachConsecutivePair) {
  VKFLOW_REQUIRE_SHARED("data/sintel_demo/frame_0019.png");
  const fs::path clip = small_sintel_clip(path("clip"), 4);
  const std::string w = golden_weights().string();
  const ToolRun video = run({"video", clip.string(), "-o", path("video").string(), "--flo",
                             "--iters", "2", "--weights", w});
  ASSERT_EQ(video.status, 0) << video.err;

  const auto frame = [&](int index) {
    char name[32];
    std::snprintf(name, sizeof name, "frame_%04d.png", 16 + index);
    return clip / name;
  };
  const auto pair_flow = [&](int first, int second, const std::string& out) {
    const fs::path file = path(out);
    const ToolRun r = run({"flow", frame(first).string(), frame(second).string(), "-o",
                           file.string(), "--iters", "2", "--weights", w});
    EXPECT_EQ(r.status, 0) << r.err;
    return file;
  };
  for (int pair = 0; pair < 3; ++pair) {
    char name[32];
    // Folder outputs are named after the pair's first frame.
    std::snprintf(name, sizeof name, "flow_frame_%04d.flo", 16 + pair);
    const fs::path from_video = path("video") / name;
    const fs::path from_flow = pair_flow(pair, pair + 1, "flow_" + std::to_string(pair) + ".flo");
    EXPECT_EQ(max_difference(from_video, from_flow), 0.0) << "pair " << pair << " (" << name << ")";
  }
  // The same pair the other way round is far from the forward flow (measured with these
  // weights on lavapipe: mean 0.347 px, max 1.303 px apart), so the exact match above pins
  // the order.
  const fs::path reversed = pair_flow(1, 0, "reversed.flo");
  const fs::path forward = path("video/flow_frame_0016.flo");
  const double reversed_mean = mean_difference(forward, reversed);
  std::printf("flow(16, 17) vs flow(17, 16): mean %.4f px, max %.4f px\n", reversed_mean,
              max_difference(forward, reversed));
  EXPECT_GT(reversed_mean, 0.1) << "a swapped pair would go unnoticed";
}

// Warm start on 5 frames of sintel_demo at 256x128 with the official RAFT-small, every flow
// compared with cold start at 24 iterations (the reference). Measured (lavapipe): mean
// difference from the reference over pairs 2-4: cold 12 iterations 0.062 px, cold 4
// 0.156 px, warm 4 0.153 px. So on this clip warm start improves 4 iterations only slightly
// and does NOT reach 12 cold iterations: the motion is small (< 4 px, under half a
// 1/8-resolution pixel), so zero is already a good start. At full 1024x436 (6 frames, against
// cold 32) it is the same: cold 12 0.087, cold 8 0.120, warm 8 0.124, cold 6 0.152, warm 6
// 0.148 px; with --step 2 (mean motion 6.2 px) cold 8 0.232, warm 8 0.247. The test pins what
// holds: the first pair is a cold start (identical to cold 4), later pairs change and are no worse
// than cold 4 (better is fine).
TEST_F(VideoEvalTest, WarmStartOnSintelDemoAgainstColdStart) {
  VKFLOW_REQUIRE_SHARED("data/sintel_demo/frame_0020.png");
  VKFLOW_REQUIRE_SHARED("weights/raft-small.pth");
  ASSERT_TRUE(fs::exists(official_weights())) << "made by the official_weights ctest fixture";
  const fs::path clip = small_sintel_clip(path("clip"), 5);
  const auto video = [&](const std::string& out, const std::string& iters, bool warm) {
    std::vector<std::string> args = {
        "video",   clip.string(), "-o",        path(out).string(),
        "--iters", iters,         "--weights", official_weights().string()};
    if (warm) args.push_back("--warm-start");
    const ToolRun r = run(args);
    EXPECT_EQ(r.status, 0) << r.err;
  };
  video("ref", "24", false);
  video("cold12", "12", false);
  video("cold4", "4", false);
  video("warm4", "4", true);

  const auto flo = [&](const std::string& run_name, int pair) {
    char name[32];
    // Outputs are named after the pair's first frame; the clip starts at frame_0016.
    std::snprintf(name, sizeof name, "flow_frame_%04d.flo", 16 + pair);
    return path(run_name) / name;
  };
  // Same shaders, same inputs, no warm-start state yet: equal up to float noise.
  EXPECT_LT(mean_difference(flo("cold4", 0), flo("warm4", 0)), 1e-5);
  double cold12 = 0, cold4 = 0, warm4 = 0;
  for (int pair = 1; pair < 4; ++pair) {
    cold12 += mean_difference(flo("cold12", pair), flo("ref", pair)) / 3;
    cold4 += mean_difference(flo("cold4", pair), flo("ref", pair)) / 3;
    warm4 += mean_difference(flo("warm4", pair), flo("ref", pair)) / 3;
    EXPECT_GT(mean_difference(flo("cold4", pair), flo("warm4", pair)), 1e-3)
        << "pair " << pair << ": warm start changed nothing";
  }
  std::printf("mean |flow - cold 24| over pairs 2-4: cold 12 %.3f, cold 4 %.3f, warm 4 %.3f px\n",
              cold12, cold4, warm4);
  // One-sided: warm start may be at most 2 % worse than a cold start (measured 2 % better; the
  // margin allows driver noise). Any improvement, up to beating cold 12, passes.
  EXPECT_LT(warm4, cold4 * 1.02) << "warm start should start at least as close as zero flow";
}

// The top-left 192x160 of two images and their ground truth, written as `names` in `dir` (a
// crop keeps the eval test fast on lavapipe; the flow of image 1's pixels stays valid).
void write_crop(const fs::path& from, const std::array<const char*, 3>& sources,
                const fs::path& dir, const std::array<const char*, 3>& names) {
  constexpr int kWidth = 192, kHeight = 160;
  fs::create_directories(dir);
  for (int i = 0; i < 2; ++i) {
    const cv::Mat image = cv::imread((from / sources[i]).string());
    ASSERT_FALSE(image.empty()) << sources[i];
    ASSERT_TRUE(cv::imwrite((dir / names[i]).string(), image(cv::Rect(0, 0, kWidth, kHeight))));
  }
  const auto gt = io::read_flo(from / sources[2]);
  ASSERT_TRUE(gt.ok()) << gt.error().message;
  io::FlowField crop = io::make_flow_field(kWidth, kHeight);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x) {
      const size_t src = static_cast<size_t>(y) * gt->width + x,
                   dst = static_cast<size_t>(y) * kWidth + x;
      crop.uv[2 * dst] = gt->uv[2 * src];
      crop.uv[2 * dst + 1] = gt->uv[2 * src + 1];
      crop.valid[dst] = gt->valid[src];
    }
  ASSERT_TRUE(io::write_flo(dir / names[2], crop).ok());
}

// A tiny tree (one FlyingChairs pair, one Middlebury scene, cropped from ../shared), evaluated
// with the golden-fixture weights: the CSV and JSON parse, and the EPE equals that of
// `vkflow flow`'s output for the same pair scored by io::evaluate_flow.
TEST_F(VideoEvalTest, EvalMatchesFlowPlusMetrics) {
  VKFLOW_REQUIRE_SHARED("data/chairs/0000001-gt.flo");
  VKFLOW_REQUIRE_SHARED("data/middlebury/Venus/flow10.flo");
  const fs::path shared = testing::shared_dir() / "data";
  write_crop(shared / "chairs", {"0000001-img0.ppm", "0000001-img1.ppm", "0000001-gt.flo"},
             path("chairs"), {"0000001-img0.ppm", "0000001-img1.ppm", "0000001-gt.flo"});
  write_crop(shared / "middlebury/Venus", {"frame10.png", "frame11.png", "flow10.flo"},
             path("middlebury/Venus"), {"frame10.png", "frame11.png", "flow10.flo"});

  const std::string w = golden_weights().string();
  const ToolRun r =
      run({"eval", "--dataset", "chairs", "middlebury", "--root", path("chairs").string(),
           path("middlebury").string(), "--weights", w, "--iters", "2", "--csv",
           path("t.csv").string(), "--json", path("t.json").string()});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("weights"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("raft_small_weights"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("[2/2]"), std::string::npos) << "progress over pairs: " << r.err;

  // CSV: header, then one line per (weights, dataset).
  std::istringstream csv(file_text(path("t.csv")));
  std::string line;
  std::getline(csv, line);
  EXPECT_EQ(line, "weights,dataset,samples,epe,px1,px3,px5,fl_all");
  std::map<std::string, double> epe_by_dataset;
  while (std::getline(csv, line)) {
    std::vector<std::string> cells;
    std::stringstream cells_in(line);
    for (std::string cell; std::getline(cells_in, cell, ',');) cells.push_back(cell);
    ASSERT_EQ(cells.size(), 8u) << line;
    EXPECT_EQ(cells[0], "raft_small_weights");
    EXPECT_EQ(cells[2], "1");
    epe_by_dataset[cells[1]] = std::stod(cells[3]);
  }
  ASSERT_EQ(epe_by_dataset.size(), 2u);
  const auto json = nlohmann::json::parse(file_text(path("t.json")));
  ASSERT_EQ(json["results"].size(), 2u);
  EXPECT_EQ(json["results"][1]["per_sample"][0]["name"], "Venus");

  // The same pairs through `vkflow flow`, scored here. The CSV has 6 decimals: 1e-5 covers
  // its rounding; both paths run the same shaders on the same inputs.
  const std::vector<std::tuple<std::string, fs::path, fs::path, fs::path>> pairs = {
      {"chairs", path("chairs/0000001-img0.ppm"), path("chairs/0000001-img1.ppm"),
       path("chairs/0000001-gt.flo")},
      {"middlebury", path("middlebury/Venus/frame10.png"), path("middlebury/Venus/frame11.png"),
       path("middlebury/Venus/flow10.flo")}};
  for (const auto& [dataset, image1, image2, gt] : pairs) {
    const fs::path out = path(dataset + ".flo");
    ASSERT_EQ(run({"flow", image1.string(), image2.string(), "-o", out.string(), "--weights", w,
                   "--iters", "2"})
                  .status,
              0);
    const auto metrics = io::evaluate_flow(*io::read_flo(out), *io::read_flo(gt));
    ASSERT_TRUE(metrics.ok()) << metrics.error().message;
    EXPECT_NEAR(epe_by_dataset[dataset], metrics->epe, 1e-5) << dataset;
    EXPECT_NEAR(json["results"][dataset == "chairs" ? 0 : 1]["epe"].get<double>(), metrics->epe,
                1e-9)
        << dataset;
  }
}

TEST_F(VideoEvalTest, EvalCommandLineAndLayoutErrors) {
  const std::string w = golden_weights().string();
  EXPECT_EQ(run({"eval", "--root", "x"}).status, 2);
  const ToolRun unknown = run({"eval", "--dataset", "imagenet", "--root", "x", "--weights", w});
  EXPECT_EQ(unknown.status, 2);
  EXPECT_NE(unknown.err.find("known: sintel-clean"), std::string::npos) << unknown.err;
  EXPECT_EQ(run({"eval", "--dataset", "chairs", "hd1k", "--root", "a", "b", "c"}).status, 2);
  const ToolRun missing =
      run({"eval", "--dataset", "kitti15", "--root", path("none").string(), "--weights", w});
  EXPECT_EQ(missing.status, 1);
  EXPECT_NE(missing.err.find("no folder"), std::string::npos) << missing.err;
  // Images but no ground truth: nothing to evaluate.
  fs::create_directories(path("mb/Scene"));
  std::ofstream(path("mb/Scene/frame10.png")) << "x";
  std::ofstream(path("mb/Scene/frame11.png")) << "x";
  const ToolRun no_gt = run({"eval", "--dataset", "middlebury", "--root", path("mb").string()});
  EXPECT_EQ(no_gt.status, 1);
  EXPECT_NE(no_gt.err.find("no sample with ground truth"), std::string::npos) << no_gt.err;
}

}  // namespace
}  // namespace vkflow
