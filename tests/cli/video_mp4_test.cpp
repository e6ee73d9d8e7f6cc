// `vkflow video --mp4` frame rate and codec: --fps as asked, else the input video's rate
// divided by --step, else 10; --codec's FourCC in the file; bad values refused at once.
#include <gtest/gtest.h>

#include <filesystem>
#include <opencv2/videoio.hpp>
#include <random>
#include <string>
#include <vector>

#include "tool_runner.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class VideoMp4Test : public testing::ToolTest {
 protected:
  // Five 128x128 frames of one random texture moving right by 2 px per frame.
  void SetUp() override {
    ToolTest::SetUp();
    fs::create_directories(path("frames"));
    std::mt19937 rng(5);
    std::vector<uint8_t> texture(size_t(140) * 128 * 3);
    for (auto& v : texture) v = static_cast<uint8_t>(rng() & 0xff);
    for (int f = 0; f < 5; ++f) {
      io::Image image = io::make_image(128, 128);
      for (int y = 0; y < 128; ++y)
        for (int x = 0; x < 128; ++x)
          for (int c = 0; c < 3; ++c)
            image.rgb[(size_t(y) * 128 + x) * 3 + c] =
                texture[(size_t(y) * 140 + x + 10 - 2 * f) * 3 + c];
      ASSERT_TRUE(io::write_png(path("frames/f" + std::to_string(f) + ".png"), image).ok());
    }
  }
  testing::ToolResult video(const std::string& input, const std::string& mp4,
                            std::vector<std::string> extra = {}) {
    std::vector<std::string> args = {"video",     input,
                                     "-o",        path("out").string(),
                                     "--mp4",     path(mp4).string(),
                                     "--iters",   "1",
                                     "--weights", testing::small_golden_weights().string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return run(args);
  }
  struct Stream {
    double fps = 0;
    int fourcc = 0, frames = 0;
  };
  Stream stream_of(const std::string& mp4) const {
    cv::VideoCapture capture(path(mp4).string());
    EXPECT_TRUE(capture.isOpened()) << mp4;
    return {capture.get(cv::CAP_PROP_FPS), static_cast<int>(capture.get(cv::CAP_PROP_FOURCC)),
            static_cast<int>(capture.get(cv::CAP_PROP_FRAME_COUNT))};
  }
};

TEST_F(VideoMp4Test, RateAndCodecAsAskedThenInheritedFromTheInputVideo) {
  const auto asked = video(path("frames").string(), "asked.mp4", {"--fps", "5"});
  ASSERT_EQ(asked.status, 0) << asked.err;
  const Stream first = stream_of("asked.mp4");
  EXPECT_NEAR(first.fps, 5.0, 1e-3);
  EXPECT_EQ(first.fourcc, cv::VideoWriter::fourcc('m', 'p', '4', 'v'));
  EXPECT_EQ(first.frames, 4) << "5 frames make 4 pairs";

  // The 5 fps figure video as input: its own rate, and half of it with --step 2.
  const auto inherited = video(path("asked.mp4").string(), "inherited.mp4");
  ASSERT_EQ(inherited.status, 0) << inherited.err;
  EXPECT_NEAR(stream_of("inherited.mp4").fps, 5.0, 1e-3);
  const auto stepped = video(path("asked.mp4").string(), "stepped.mp4", {"--step", "2"});
  ASSERT_EQ(stepped.status, 0) << stepped.err;
  EXPECT_NEAR(stream_of("stepped.mp4").fps, 2.5, 1e-3);

  // Images have no rate of their own: 10 fps. H.264 is what Debian's OpenCV (FFmpeg with
  // libx264) writes for avc1.
  const auto images = video(path("frames").string(), "images.mp4", {"--codec", "avc1"});
  ASSERT_EQ(images.status, 0) << images.err;
  const Stream h264 = stream_of("images.mp4");
  EXPECT_NEAR(h264.fps, 10.0, 1e-3);
  EXPECT_EQ(h264.fourcc, cv::VideoWriter::fourcc('a', 'v', 'c', '1'));
  EXPECT_EQ(images.err.find("was written with codec"), std::string::npos) << images.err;

  // MJPG does not go into MP4: OpenCV falls back to mp4v, and the tool says so.
  const auto fallback = video(path("frames").string(), "mjpg.mp4", {"--codec", "MJPG"});
  ASSERT_EQ(fallback.status, 0) << fallback.err;
  EXPECT_EQ(stream_of("mjpg.mp4").fourcc, cv::VideoWriter::fourcc('m', 'p', '4', 'v'));
  EXPECT_NE(fallback.err.find("was written with codec mp4v, not MJPG"), std::string::npos)
      << fallback.err;
}

TEST_F(VideoMp4Test, BadRatesAndCodecsAreUsageErrors) {
  expect_failure(video(path("frames").string(), "x.mp4", {"--codec", "h264x"}), 2,
                 {"--codec expects a four-character code"});
  expect_failure(video(path("frames").string(), "x.mp4", {"--fps", "0"}), 2, {"--fps"});
  expect_failure(run({"video", path("frames").string(), "-o", path("out").string(), "--fps", "5"}),
                 2, {"--fps and --codec need --mp4"});
  EXPECT_FALSE(fs::exists(path("x.mp4")));
}

}  // namespace
}  // namespace vkflow
