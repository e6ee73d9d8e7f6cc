#include "vkflow/io/image_io.hpp"

#include <fstream>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "io_test_util.hpp"
#include "support/test_support.hpp"

namespace vkflow::io {
namespace {

using vkflow::testing::ScratchDir;

TEST(ImageIo, PngRoundTripIsExact) {
  ScratchDir dir;
  Image image = make_image(17, 9);
  for (size_t i = 0; i < image.rgb.size(); ++i) image.rgb[i] = static_cast<uint8_t>(i * 37 + 5);
  ASSERT_TRUE(write_png(dir / "a.png", image).ok());
  auto read = read_image(dir / "a.png");
  ASSERT_TRUE(read.ok()) << read.error().message;
  EXPECT_EQ(read->width, 17);
  EXPECT_EQ(read->height, 9);
  EXPECT_EQ(read->rgb, image.rgb);  // PNG is lossless
}

TEST(ImageIo, ChannelOrderIsRgb) {
  ScratchDir dir;
  // OpenCV stores B, G, R; the decoded image must be R, G, B.
  ASSERT_TRUE(
      cv::imwrite((dir / "bgr.png").string(), cv::Mat(2, 3, CV_8UC3, cv::Scalar(10, 20, 30))));
  auto read = read_image(dir / "bgr.png");
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(read->rgb[0], 30);
  EXPECT_EQ(read->rgb[1], 20);
  EXPECT_EQ(read->rgb[2], 10);
}

TEST(ImageIo, GrayAndAlphaBecomeRgb) {
  ScratchDir dir;
  ASSERT_TRUE(cv::imwrite((dir / "gray.png").string(), cv::Mat(3, 4, CV_8UC1, cv::Scalar(77))));
  auto gray = read_image(dir / "gray.png");
  ASSERT_TRUE(gray.ok()) << gray.error().message;
  EXPECT_EQ(gray->rgb, std::vector<uint8_t>(3 * 4 * 3, 77));

  ASSERT_TRUE(
      cv::imwrite((dir / "bgra.png").string(), cv::Mat(2, 2, CV_8UC4, cv::Scalar(1, 2, 3, 128))));
  auto rgba = read_image(dir / "bgra.png");
  ASSERT_TRUE(rgba.ok()) << rgba.error().message;
  EXPECT_EQ(rgba->rgb.size(), 2u * 2u * 3u);
  EXPECT_EQ(rgba->rgb[0], 3);
  EXPECT_EQ(rgba->rgb[2], 1);
}

TEST(ImageIo, SixteenBitScalesTo8Bit) {
  ScratchDir dir;
  cv::Mat deep(1, 4, CV_16UC3);
  const uint16_t samples[4] = {65535, 25700, 128, 129};  // → 255, 100, 0 (0.498), 1 (0.502)
  for (int x = 0; x < 4; ++x)
    deep.at<cv::Vec3w>(0, x) = cv::Vec3w(samples[x], samples[x], samples[x]);
  ASSERT_TRUE(cv::imwrite((dir / "deep.png").string(), deep));
  auto read = read_image(dir / "deep.png");
  ASSERT_TRUE(read.ok()) << read.error().message;
  EXPECT_EQ(read->rgb[0], 255);
  EXPECT_EQ(read->rgb[3], 100);
  EXPECT_EQ(read->rgb[6], 0);
  EXPECT_EQ(read->rgb[9], 1);
}

TEST(ImageIo, ErrorsAreValues) {
  ScratchDir dir;
  auto missing = read_image(dir / "missing.png");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::kIo);

  { std::ofstream(dir / "text.png") << "this is not an image"; }
  auto text = read_image(dir / "text.png");
  ASSERT_FALSE(text.ok());
  EXPECT_EQ(text.error().code, ErrorCode::kFormat);
  EXPECT_NE(text.error().message.find("text.png"), std::string::npos);

  { std::ofstream(dir / "empty.jpg"); }
  auto empty = read_image(dir / "empty.jpg");
  ASSERT_FALSE(empty.ok());
  EXPECT_EQ(empty.error().code, ErrorCode::kFormat);

  Image broken = make_image(4, 4);
  broken.rgb.pop_back();
  EXPECT_EQ(write_png(dir / "broken.png", broken).error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(write_png(dir / "no_such_dir" / "a.png", make_image(2, 2)).error().code,
            ErrorCode::kIo);
}

TEST(ImageIo, FloatImagesAreUnsupported) {
  ScratchDir dir;
  const auto path = dir / "float.tiff";
  bool written = false;
  try {
    written = cv::imwrite(path.string(), cv::Mat(2, 2, CV_32FC3, cv::Scalar(0.5, 0.5, 0.5)));
  } catch (const cv::Exception&) {
  }
  // The input is made by the test's own OpenCV; CI's OpenCV writes float TIFF, so there a
  // failure to write it is a failure, not a skip.
  if (!written) {
    if (vkflow::testing::in_ci()) FAIL() << "this OpenCV cannot write float TIFF";
    GTEST_SKIP() << "this OpenCV cannot write float TIFF";
  }
  auto read = read_image(path);
  ASSERT_FALSE(read.ok());
  EXPECT_EQ(read.error().code, ErrorCode::kUnsupported);
}

TEST(ImageIoShared, ChairsPpm) {
  VKFLOW_REQUIRE_SHARED("data/chairs/0000000-img0.ppm");
  auto image = read_image(vkflow::testing::shared_dir() / "data/chairs/0000000-img0.ppm");
  ASSERT_TRUE(image.ok()) << image.error().message;
  EXPECT_EQ(image->width, 512);
  EXPECT_EQ(image->height, 384);
  // The bottom-right pixel, read independently with Python's OpenCV: RGB (11, 31, 32).
  const size_t last = (512u * 384u - 1) * 3;
  EXPECT_EQ(image->rgb[last], 11);
  EXPECT_EQ(image->rgb[last + 1], 31);
  EXPECT_EQ(image->rgb[last + 2], 32);
}

}  // namespace
}  // namespace vkflow::io
