// `vkflow flow` options no other test reaches: -o in each flow format (read back with the io
// library), --kitti (against a padding done by hand), and --warmup (the result of the measured
// run is the cold one).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "raft/safetensors.hpp"
#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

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

  // `vkflow flow IMAGE1 IMAGE2 --iters 3 --weights W <extra>`, expected to succeed.
  void flow(const std::string& image1, const std::string& image2,
            const std::vector<std::string>& extra) const {
    std::vector<std::string> args = {
        "flow",
        path(image1).string(),
        path(image2).string(),
        "--iters",
        "3",
        "--weights",
        (testing::binary_dir() / "golden" / "raft_small_weights.safetensors").string()};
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

}  // namespace
}  // namespace vkflow
