// `vkflow flow` --gt, --scale and --max-side: the score equals `vkflow epe` on the written
// file; a scaled run is the flow of the pair resized by hand, brought back by hand; a pair
// too large for the device is refused with the way out, which then works.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/vkflow.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class FlowScaleTest : public testing::ToolTest {
 protected:
  static fs::path example(const std::string& name) {
    return testing::source_dir() / "assets" / "example_pair" / name;
  }
  static std::string weights() { return testing::small_golden_weights().string(); }
  // The example pair (448x320) with random-weight RAFT-small, 2 iterations: the plumbing,
  // not the accuracy, is under test.
  testing::ToolResult flow(const std::string& image1, const std::string& image2,
                           const std::string& out, std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"flow",      image1,    image2,    "-o", path(out).string(),
                                     "--weights", weights(), "--iters", "2"};
    args.insert(args.end(), extra.begin(), extra.end());
    return run(args);
  }
  io::FlowField read(const std::string& name) const {
    auto flow = io::read_flow(path(name));
    EXPECT_TRUE(flow.ok()) << name << ": " << flow.error().message;
    return flow.ok() ? std::move(flow).value() : io::FlowField{};
  }
  // Writes IMG resized to width x height with OpenCV's area averaging.
  std::string resized_copy(const std::string& name, int width, int height) const {
    cv::Mat image = cv::imread(example(name).string(), cv::IMREAD_COLOR);
    EXPECT_FALSE(image.empty()) << name;
    cv::Mat out;
    cv::resize(image, out, cv::Size(width, height), 0, 0, cv::INTER_AREA);
    const fs::path file = path(std::to_string(width) + "_" + name);
    EXPECT_TRUE(cv::imwrite(file.string(), out));
    return file.string();
  }
};

std::string last_line(const std::string& text) {
  const size_t end = text.find_last_not_of('\n');
  if (end == std::string::npos) return "";
  const size_t start = text.rfind('\n', end);
  return text.substr(start == std::string::npos ? 0 : start + 1, end + 1 - (start + 1));
}

TEST_F(FlowScaleTest, GroundTruthScoreIsTheEpeOfTheWrittenFlow) {
  const std::string gt = example("flow.flo").string();
  const auto r = flow(example("frame_1.png"), example("frame_2.png"), "a.flo", {"--gt", gt});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto epe = run({"epe", path("a.flo").string(), gt});
  ASSERT_EQ(epe.status, 0) << epe.err;
  EXPECT_EQ(last_line(r.out), last_line(epe.out));
  EXPECT_NE(r.out.find("EPE "), std::string::npos) << r.out;
}

TEST_F(FlowScaleTest, ScaleOneIsTheUnscaledFlow) {
  ASSERT_EQ(flow(example("frame_1.png"), example("frame_2.png"), "plain.flo").status, 0);
  ASSERT_EQ(
      flow(example("frame_1.png"), example("frame_2.png"), "one.flo", {"--scale", "1"}).status, 0);
  EXPECT_EQ(testing::file_text(path("plain.flo")), testing::file_text(path("one.flo")));
}

TEST_F(FlowScaleTest, HalfScaleIsTheHalfPairsFlowBroughtBack) {
  const auto r =
      flow(example("frame_1.png"), example("frame_2.png"), "half.flo", {"--scale", "0.5"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("448x320 (computed at 224x160)"), std::string::npos) << r.out;
  // The oracle: the pair resized here, its flow enlarged here, vectors doubled.
  ASSERT_EQ(flow(resized_copy("frame_1.png", 224, 160), resized_copy("frame_2.png", 224, 160),
                 "small.flo")
                .status,
            0);
  const io::FlowField half = read("half.flo"), small = read("small.flo");
  ASSERT_EQ(half.width, 448);
  ASSERT_EQ(half.height, 320);
  cv::Mat enlarged;
  cv::resize(cv::Mat(small.height, small.width, CV_32FC2, const_cast<float*>(small.uv.data())),
             enlarged, cv::Size(448, 320), 0, 0, cv::INTER_LINEAR);
  float max_difference = 0;
  for (int y = 0; y < 320; ++y)
    for (int x = 0; x < 448; ++x) {
      const cv::Vec2f expected = enlarged.at<cv::Vec2f>(y, x) * 2.f;
      const size_t i = (size_t(y) * 448 + x) * 2;
      max_difference = std::max({max_difference, std::abs(half.uv[i] - expected[0]),
                                 std::abs(half.uv[i + 1] - expected[1])});
    }
  EXPECT_LE(max_difference, 1e-6f);  // the same float operations in the same order
}

TEST_F(FlowScaleTest, TooLargePairSuggestsMaxSideWhichWorks) {
  // 4000x3000: the 8-bit image alone exceeds lavapipe's 128 MiB storage binding.
  for (const char* name : {"frame_1.png", "frame_2.png"}) {
    cv::Mat image = cv::imread(example(name).string(), cv::IMREAD_COLOR), big;
    cv::resize(image, big, cv::Size(4000, 3000), 0, 0, cv::INTER_LINEAR);
    ASSERT_TRUE(cv::imwrite(path(std::string("big_") + name).string(), big));
  }
  const std::string big1 = path("big_frame_1.png").string(), big2 = path("big_frame_2.png");
  // Decided by the device's limit, not by the outcome under test: the float copy of one image.
  const auto devices = list_devices();
  ASSERT_TRUE(devices.ok() && !devices->empty());
  if (devices->front().max_storage_buffer_bytes >= uint64_t{4000} * 3000 * 3 * 4)
    GTEST_SKIP() << "device limit: this device binds a 4000x3000 image";
  const auto refused = flow(big1, big2, "big.flo");
  expect_failure(refused, 1, {"try --max-side N or --scale S"});
  const auto r = flow(big1, big2, "small.flo", {"--max-side", "256"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("4000x3000 (computed at 256x192)"), std::string::npos) << r.out;
  const io::FlowField out = read("small.flo");
  EXPECT_EQ(out.width, 4000);
  EXPECT_EQ(out.height, 3000);
}

TEST_F(FlowScaleTest, RefusesContradictionsBeforeTheDevice) {
  const std::string a = example("frame_1.png"), b = example("frame_2.png");
  const std::vector<std::string> no_weights = {"--weights", path("absent.safetensors").string()};
  const auto with = [&](std::vector<std::string> extra) {
    extra.insert(extra.end(), no_weights.begin(), no_weights.end());
    return run([&] {
      std::vector<std::string> args = {"flow", a, b, "-o", path("x.flo").string()};
      args.insert(args.end(), extra.begin(), extra.end());
      return args;
    }());
  };
  expect_failure(with({"--scale", "0.5", "--max-side", "300"}), 2, {"not both"});
  expect_failure(with({"--scale", "0"}), 2, {"--scale"});
  expect_failure(with({"--max-side", "64"}), 2, {"--max-side"});
  // Too small once scaled, and a ground truth of another size: named, before the weights.
  const auto tiny = with({"--scale", "0.1"});
  expect_failure(tiny, 1, {"the pair scaled to 45x32"});
  EXPECT_EQ(tiny.err.find("absent"), std::string::npos) << tiny.err;
  ASSERT_TRUE(io::write_flow(path("gt.flo"), io::make_flow_field(20, 10)).ok());
  const auto gt = with({"--gt", path("gt.flo").string()});
  expect_failure(gt, 1, {"is 20x10, the images are 448x320"});
  EXPECT_EQ(gt.err.find("absent"), std::string::npos) << gt.err;
}

}  // namespace
}  // namespace vkflow
