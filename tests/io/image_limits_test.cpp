// Decompression bombs: read_image takes the size from the file's header and refuses one above
// the pixel cap before decoding, so a small file claiming 20000x20000 pixels fails at once
// without allocating the image. The cap can be raised per call.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

#include "io_test_util.hpp"
#include "vkflow/io/camera.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {
namespace {

using vkflow::testing::ScratchDir;

void put_be32(std::vector<uint8_t>& out, uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<uint8_t>(v >> shift));
}

uint32_t crc32(const uint8_t* data, size_t size) {
  uint32_t crc = 0xFFFFFFFFu;
  for (size_t i = 0; i < size; ++i) {
    crc ^= data[i];
    for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

void put_chunk(std::vector<uint8_t>& png, const char* type, const std::vector<uint8_t>& data) {
  put_be32(png, static_cast<uint32_t>(data.size()));
  const size_t start = png.size();
  png.insert(png.end(), type, type + 4);
  png.insert(png.end(), data.begin(), data.end());
  put_be32(png, crc32(png.data() + start, png.size() - start));
}

// A well-formed PNG (valid CRCs) whose IHDR claims width x height 8-bit RGB, with an IDAT that
// is an empty zlib stream: tiny, but a decoder trusting the header allocates the full image.
std::vector<uint8_t> png_claiming(uint32_t width, uint32_t height) {
  std::vector<uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<uint8_t> ihdr;
  put_be32(ihdr, width);
  put_be32(ihdr, height);
  ihdr.insert(ihdr.end(), {8, 2, 0, 0, 0});  // 8-bit, RGB, deflate, no filter, no interlace
  put_chunk(png, "IHDR", ihdr);
  put_chunk(png, "IDAT", {0x78, 0x01, 0x01, 0x00, 0x00, 0xFF, 0xFF, 0x00, 0x00, 0x00, 0x01});
  put_chunk(png, "IEND", {});
  return png;
}

// SOI, an APP0 segment, then a baseline frame header claiming width x height.
std::vector<uint8_t> jpeg_claiming(uint16_t width, uint16_t height) {
  std::vector<uint8_t> jpeg = {0xFF, 0xD8, 0xFF, 0xE0, 0x00, 0x04, 'J', 'F'};
  jpeg.insert(jpeg.end(), {0xFF, 0xC0, 0x00, 0x11, 0x08});
  jpeg.insert(jpeg.end(), {static_cast<uint8_t>(height >> 8), static_cast<uint8_t>(height),
                           static_cast<uint8_t>(width >> 8), static_cast<uint8_t>(width)});
  jpeg.insert(jpeg.end(), {0x03, 1, 0x22, 0, 2, 0x11, 1, 3, 0x11, 1, 0xFF, 0xD9});
  return jpeg;
}

std::vector<uint8_t> text_bytes(const std::string& text) {
  return {text.begin(), text.end()};
}

void expect_too_large(const Result<Image>& result, const std::string& size) {
  ASSERT_FALSE(result.ok()) << "a " << size << " image was decoded";
  EXPECT_EQ(result.error().code, ErrorCode::kTooLarge) << result.error().message;
  for (const std::string& part : {size, std::to_string(kMaxImagePixels)})
    EXPECT_NE(result.error().message.find(part), std::string::npos)
        << "\"" << result.error().message << "\" lacks \"" << part << "\"";
}

TEST(ImageLimits, DefaultCapIsTheKittiReadersCap) {
  EXPECT_EQ(kMaxImagePixels, int64_t{1} << 26);
}

TEST(ImageLimits, PngBombIsRefusedFromItsHeader) {
  ScratchDir dir;
  const auto bomb = png_claiming(20000, 20000);
  ASSERT_LT(bomb.size(), 100u);
  {
    std::ofstream out(dir / "bomb.png", std::ios::binary);
    out.write(reinterpret_cast<const char*>(bomb.data()),
              static_cast<std::streamsize>(bomb.size()));
  }
  // The file holds no pixel data: a decoder that ran would fail with kFormat, not kTooLarge.
  const auto result = read_image(dir / "bomb.png");
  expect_too_large(result, "20000x20000");
  EXPECT_NE(result.error().message.find("bomb.png"), std::string::npos);
}

TEST(ImageLimits, OtherFormatsAreRefusedFromTheirHeaders) {
  expect_too_large(decode_image(jpeg_claiming(30000, 30000)), "30000x30000");
  expect_too_large(decode_image(text_bytes("P6\n# a comment\n40000 40000\n255\n")), "40000x40000");
  expect_too_large(decode_image(text_bytes("P5 9000 9000 255 ")), "9000x9000");
  std::vector<uint8_t> bmp(54, 0);
  bmp[0] = 'B';
  bmp[1] = 'M';
  bmp[14] = 40;  // BITMAPINFOHEADER
  for (int i = 0; i < 4; ++i) bmp[18 + i] = (uint32_t{50000} >> (8 * i)) & 0xFF;   // width
  for (int i = 0; i < 4; ++i) bmp[22 + i] = (uint32_t(-50000) >> (8 * i)) & 0xFF;  // top-down
  expect_too_large(decode_image(bmp), "50000x50000");
  // Little-endian TIFF, first directory at 8: ImageWidth and ImageLength as LONG.
  std::vector<uint8_t> tiff = {'I', 'I', 42, 0, 8, 0, 0, 0, 2, 0};
  for (const uint8_t tag : {uint8_t{0}, uint8_t{1}})
    tiff.insert(tiff.end(), {tag, 1, 4, 0, 1, 0, 0, 0, 0x50, 0xC3, 0, 0});  // 50000
  expect_too_large(decode_image(tiff), "50000x50000");
}

TEST(ImageLimits, CapIsAParameter) {
  cv::Mat small(10, 10, CV_8UC3, cv::Scalar(1, 2, 3));
  std::vector<uint8_t> png;
  ASSERT_TRUE(cv::imencode(".png", small, png));
  const auto refused = decode_image(png, "small.png", 99);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.error().code, ErrorCode::kTooLarge);
  EXPECT_NE(refused.error().message.find("10x10"), std::string::npos);
  EXPECT_NE(refused.error().message.find("99 pixels"), std::string::npos);
  const auto accepted = decode_image(png, "small.png", 100);
  ASSERT_TRUE(accepted.ok()) << accepted.error().message;
  EXPECT_EQ(accepted->width, 10);
  std::vector<uint8_t> jpeg;
  ASSERT_TRUE(cv::imencode(".jpg", small, jpeg));
  EXPECT_EQ(decode_image(jpeg, "small.jpg", 99).error().code, ErrorCode::kTooLarge);
  EXPECT_TRUE(decode_image(jpeg, "small.jpg", 100).ok());
  std::vector<uint8_t> tiff;
  ASSERT_TRUE(cv::imencode(".tiff", small, tiff));
  EXPECT_EQ(decode_image(tiff, "small.tiff", 99).error().code, ErrorCode::kTooLarge);
  const auto tiff_image = decode_image(tiff, "small.tiff", 100);
  ASSERT_TRUE(tiff_image.ok()) << tiff_image.error().message;
  EXPECT_EQ(tiff_image->rgb[0], 3);  // BGR (1, 2, 3) read as RGB
  EXPECT_EQ(decode_image(png, "small.png", 0).error().code, ErrorCode::kInvalidArgument);
}

TEST(ImageLimits, HeadersWithoutASizeAreFormatErrors) {
  auto truncated = png_claiming(4, 4);
  truncated.resize(20);
  EXPECT_EQ(decode_image(truncated).error().code, ErrorCode::kFormat);
  EXPECT_EQ(decode_image(png_claiming(0, 4)).error().code, ErrorCode::kFormat);
  EXPECT_EQ(decode_image(text_bytes("P6\n# only a comment")).error().code, ErrorCode::kFormat);
  EXPECT_EQ(decode_image(std::vector<uint8_t>{0xFF, 0xD8, 0xFF, 0xD9}).error().code,
            ErrorCode::kFormat);
}

TEST(ImageLimits, FisheyeOutputSizeIsCappedBeforeAllocating) {
  const Image image = make_image(8, 8);
  const FlowField flow = make_flow_field(8, 8);
  const PinholeCamera pinhole = PinholeCamera::from_fov(8, 8, 90).value();
  MeiIntrinsics intrinsics;
  intrinsics.fx = intrinsics.fy = 8000;
  intrinsics.cx = intrinsics.cy = 16384;
  intrinsics.width = intrinsics.height = 32768;
  const FisheyeCamera camera(MeiCamera::create(intrinsics).value());
  // kTooLarge, not kOutOfHostMemory or a crash: refused from the size, before any allocation.
  const auto conversion = convert_to_fisheye(image, image, flow, pinhole, camera);
  ASSERT_FALSE(conversion.ok());
  EXPECT_EQ(conversion.error().code, ErrorCode::kTooLarge);
  EXPECT_NE(conversion.error().message.find("32768x32768"), std::string::npos);
}

}  // namespace
}  // namespace vkflow::io
