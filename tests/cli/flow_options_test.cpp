// Options no other test reaches: `vkflow flow` -o in each flow format (read back with the io
// library), --kitti (against a padding done by hand), --warmup (the measured run's result is
// the cold one), --corr and --device by their effect; `golden record --kitti`; `eval --limit`.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <sstream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include "raft/safetensors.hpp"
#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"
#include "vkflow/io/metrics.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class FlowOptionsTest : public testing::ToolTest {
 protected:
  // The golden 130x197 pair as image1.png, image2.png (130x197 needs padding: 6 rows, 3 cols).
  void SetUp() override {
    ToolTest::SetUp();
    const fs::path fixture = testing::binary_dir() / "golden" / "raft_small_130x197.safetensors";
    const auto file = st::read_safetensors(fixture);
    ASSERT_TRUE(file.ok()) << "golden fixture (fixture golden_fixtures): " << file.error().message;
    for (const char* name : {"image1", "image2"}) {
      const st::Tensor* t = file->find(name);
      ASSERT_TRUE(t && t->bytes.size() == size_t{kHeight} * kWidth * 3) << name;
      images_.push_back(io::make_image(kWidth, kHeight));
      images_.back().rgb = t->bytes;
      ASSERT_TRUE(io::write_png(path(std::string(name) + ".png"), images_.back()).ok());
    }
  }

  static std::string weights() { return testing::small_golden_weights().string(); }

  // `vkflow flow IMAGE1 IMAGE2 --iters 3 --weights W <extra>`, expected to succeed.
  void flow(const std::string& image1, const std::string& image2,
            const std::vector<std::string>& extra) const {
    std::vector<std::string> args = {
        "flow",   path(image1).string(), path(image2).string(), "--iters", "3", "--weights",
        weights()};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = run(args);
    EXPECT_EQ(r.status, 0) << r.err;
  }

  io::FlowField read(const std::string& name) const {
    auto f = io::read_flow(path(name));
    EXPECT_TRUE(f.ok()) << name << ": " << (f.ok() ? "" : f.error().message);
    return f.ok() ? *f : io::FlowField{};
  }

  static constexpr int kWidth = 197, kHeight = 130;
  std::vector<io::Image> images_;
};

double max_abs_diff(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size() || a.empty()) return INFINITY;
  double worst = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = std::abs(double(a[i]) - b[i]);
    worst = std::isnan(d) ? INFINITY : std::max(worst, d);
  }
  return worst;
}

// The engine is deterministic on one device, so three runs give one flow; each format's file,
// read back, holds it: .pfm exactly (float32), .png in KITTI's 1/64 px steps, every pixel valid.
TEST_F(FlowOptionsTest, OutputInEveryFlowFormat) {
  flow("image1.png", "image2.png", {"-o", path("out.flo").string()});
  flow("image1.png", "image2.png", {"-o", path("out.pfm").string()});
  flow("image1.png", "image2.png", {"-o", path("out.png").string()});
  const io::FlowField flo = read("out.flo"), pfm = read("out.pfm"), png = read("out.png");
  ASSERT_EQ(flo.width, kWidth);
  ASSERT_EQ(flo.height, kHeight);
  for (const io::FlowField* f : {&pfm, &png}) {
    ASSERT_EQ(f->width, kWidth);
    ASSERT_EQ(f->height, kHeight);
  }
  EXPECT_TRUE(pfm.uv == flo.uv) << "max |diff| " << max_abs_diff(pfm.uv, flo.uv);
  EXPECT_LE(max_abs_diff(png.uv, flo.uv), 1.0 / 128 + 1e-6);
  EXPECT_GT(max_abs_diff(png.uv, std::vector<float>(flo.uv.size(), 0.f)), 0.1) << "zero flow";
  EXPECT_TRUE(std::all_of(png.valid.begin(), png.valid.end(), [](auto v) { return v != 0; }));
}

// --kitti pads every row at the bottom (columns centred: 1 left, 2 right). The same pair padded
// that way by hand (edge replication to 200x136) needs no padding; its flow cropped back must
// equal the --kitti flow (measured: identical; 1e-5 px allows for rounding).
TEST_F(FlowOptionsTest, KittiPadsAtTheBottomAsPaddingByHand) {
  const int pw = 200, ph = 136, left = 1;
  for (int i = 0; i < 2; ++i) {
    io::Image padded = io::make_image(pw, ph);
    for (int y = 0; y < ph; ++y)
      for (int x = 0; x < pw; ++x) {
        const int sy = std::min(y, kHeight - 1), sx = std::clamp(x - left, 0, kWidth - 1);
        for (int k = 0; k < 3; ++k)
          padded.rgb[(size_t(y) * pw + x) * 3 + k] =
              images_[i].rgb[(size_t(sy) * kWidth + sx) * 3 + k];
      }
    ASSERT_TRUE(io::write_png(path("padded" + std::to_string(i + 1) + ".png"), padded).ok());
  }
  flow("image1.png", "image2.png", {"--kitti", "-o", path("kitti.flo").string()});
  flow("image1.png", "image2.png", {"-o", path("centred.flo").string()});
  flow("padded1.png", "padded2.png", {"-o", path("padded.flo").string()});
  const io::FlowField kitti = read("kitti.flo"), centred = read("centred.flo");
  const io::FlowField padded = read("padded.flo");
  ASSERT_EQ(padded.width, pw);
  ASSERT_EQ(padded.height, ph);
  std::vector<float> want(size_t(2) * kWidth * kHeight);
  for (int y = 0; y < kHeight; ++y)
    for (int x = 0; x < kWidth; ++x)
      for (int k = 0; k < 2; ++k)
        want[(size_t(y) * kWidth + x) * 2 + k] = padded.uv[(size_t(y) * pw + x + left) * 2 + k];
  EXPECT_LE(max_abs_diff(kitti.uv, want), 1e-5);
  // Without --kitti the rows are centred (3 on top): another flow, so the check above can fail.
  EXPECT_GT(max_abs_diff(centred.uv, want), 1e-3);
}

// --warmup runs the pair once before the measured run; what is written is the measured run's
// flow, which must be the cold flow (no state carried from the warm-up, e.g. no warm start).
TEST_F(FlowOptionsTest, WarmupDoesNotChangeTheResult) {
  flow("image1.png", "image2.png", {"-o", path("cold.flo").string()});
  flow("image1.png", "image2.png", {"--warmup", "--timing", "-o", path("warm.flo").string()});
  const io::FlowField cold = read("cold.flo"), warm = read("warm.flo");
  ASSERT_EQ(cold.width, kWidth);
  EXPECT_TRUE(warm.uv == cold.uv) << "max |diff| " << max_abs_diff(warm.uv, cold.uv);
  // The timings printed are those of one run (3 iterations), not of both summed or listed.
  const std::string out = testing::file_text(path("stdout.txt"));
  EXPECT_NE(out.find("iteration 3"), std::string::npos) << out;
  EXPECT_EQ(out.find("iteration 4"), std::string::npos) << out;
  EXPECT_EQ(out.find("total"), out.rfind("total")) << out;
}

// --corr picks the correlation the run reports, and both give the same flow to float rounding
// (the golden tests bound each against torchvision by 8e-4 px; measured here 1.5e-5 px).
// --device by index and by the UUID `vkflow devices` prints: the same device and flow.
TEST_F(FlowOptionsTest, CorrAndDeviceChooseWhatTheRunReports) {
  flow("image1.png", "image2.png", {"--corr", "volume", "-o", path("volume.flo").string()});
  const std::string volume_out = testing::file_text(path("stdout.txt"));
  flow("image1.png", "image2.png", {"--corr", "onthefly", "-o", path("onthefly.flo").string()});
  const std::string onthefly_out = testing::file_text(path("stdout.txt"));
  EXPECT_NE(volume_out.find(" volume correlation"), std::string::npos) << volume_out;
  EXPECT_NE(onthefly_out.find(" onthefly correlation"), std::string::npos) << onthefly_out;
  const io::FlowField volume = read("volume.flo"), onthefly = read("onthefly.flo");
  EXPECT_LE(max_abs_diff(volume.uv, onthefly.uv), 8e-4);

  const auto devices = run({"devices"});
  ASSERT_EQ(devices.status, 0) << devices.err;
  const size_t at = devices.out.find("uuid ");
  ASSERT_NE(at, std::string::npos) << devices.out;
  const std::string uuid = devices.out.substr(at + 5, 32);
  const size_t name_end = devices.out.find(" (");
  const std::string name = devices.out.substr(3, name_end - 3);  // "0: NAME (..."
  for (const std::string& choice : {std::string("0"), uuid}) {
    flow("image1.png", "image2.png",
         {"--device", choice, "--corr", "volume", "-o", path("chosen.flo").string()});
    const std::string out = testing::file_text(path("stdout.txt"));
    EXPECT_NE(out.find("on " + name), std::string::npos) << choice << ": " << out;
    EXPECT_TRUE(read("chosen.flo").uv == volume.uv) << choice;
  }
}

// golden record --kitti records the KITTI-padded flow: its full-resolution output equals
// `vkflow flow --kitti` on the same pair (checked above against padding by hand), and the
// recording checks clean on the device that made it.
TEST_F(FlowOptionsTest, GoldenRecordKittiRecordsTheKittiPaddedFlow) {
  const std::string dir = path("recording").string();
  const auto record =
      run({"golden", "record", dir, "--weights", weights(), "--inputs", path("image1.png").string(),
           path("image2.png").string(), "--iters", "3", "--kitti"});
  ASSERT_EQ(record.status, 0) << record.err;
  flow("image1.png", "image2.png", {"--kitti", "-o", path("kitti.flo").string()});
  flow("image1.png", "image2.png", {"-o", path("centred.flo").string()});
  const io::FlowField recorded = read("recording/case0_flow_full.flo");
  EXPECT_TRUE(recorded.uv == read("kitti.flo").uv);
  EXPECT_FALSE(recorded.uv == read("centred.flo").uv);
  const auto check = run({"golden", "check", dir});
  EXPECT_EQ(check.status, 0) << check.out << check.err;
}

// eval --limit N scores only the first N samples (Middlebury: scenes in name order). Two
// scenes, A (the pair) and B (the pair reversed), against zero ground truth: with --limit 1
// the table has one sample whose EPE is that of `vkflow flow` on A, scored here.
TEST_F(FlowOptionsTest, EvalLimitScoresOnlyTheFirstSamples) {
  io::FlowField zero = io::make_flow_field(kWidth, kHeight);
  for (const auto& [scene, first, second] : {std::tuple{"A", 0, 1}, std::tuple{"B", 1, 0}}) {
    const fs::path dir = path(std::string("mb/") + scene);
    fs::create_directories(dir);
    ASSERT_TRUE(io::write_png(dir / "frame10.png", images_[first]).ok());
    ASSERT_TRUE(io::write_png(dir / "frame11.png", images_[second]).ok());
    ASSERT_TRUE(io::write_flo(dir / "flow10.flo", zero).ok());
  }
  const auto samples_and_epe = [&](const std::vector<std::string>& extra) {
    std::vector<std::string> args = {
        "eval",    "--dataset", "middlebury", "--root", path("mb").string(),   "--weights",
        weights(), "--iters",   "3",          "--csv",  path("t.csv").string()};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = run(args);
    EXPECT_EQ(r.status, 0) << r.err;
    std::istringstream csv(testing::file_text(path("t.csv")));
    std::string header, line, cell;
    std::getline(csv, header);
    std::getline(csv, line);
    std::vector<std::string> cells;
    std::stringstream cells_in(line);
    while (std::getline(cells_in, cell, ',')) cells.push_back(cell);
    EXPECT_EQ(cells.size(), 8u) << line;
    return cells.size() == 8 ? std::pair{std::stoi(cells[2]), std::stod(cells[3])}
                             : std::pair{-1, 0.0};
  };
  const auto [all_samples, all_epe] = samples_and_epe({});
  const auto [limited_samples, limited_epe] = samples_and_epe({"--limit", "1"});
  EXPECT_EQ(all_samples, 2);
  EXPECT_EQ(limited_samples, 1);
  flow("mb/A/frame10.png", "mb/A/frame11.png", {"-o", path("a.flo").string()});
  const auto metrics = io::evaluate_flow(read("a.flo"), zero);
  ASSERT_TRUE(metrics.ok()) << metrics.error().message;
  EXPECT_NEAR(limited_epe, metrics->epe, 1e-5);  // the CSV has 6 decimals
  EXPECT_GT(std::abs(all_epe - limited_epe), 1e-3) << "B scores as A: the check cannot fail";
}

}  // namespace
}  // namespace vkflow
