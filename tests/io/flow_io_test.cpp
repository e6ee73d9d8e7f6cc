#include "vkflow/io/flow_io.hpp"

#include <bit>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "io_test_util.hpp"
#include "support/test_support.hpp"
#include "vkflow/io/file_bytes.hpp"

namespace vkflow::io {
namespace {

using vkflow::testing::asymmetric_flow;
using vkflow::testing::ScratchDir;

// Round trips compare exactly: every value in asymmetric_flow is a multiple of 1/64 that
// each format stores without rounding. Invalid pixels only need to stay invalid.
void expect_same_flow(const FlowField& expected, const FlowField& actual) {
  ASSERT_EQ(actual.width, expected.width);
  ASSERT_EQ(actual.height, expected.height);
  ASSERT_TRUE(is_consistent(actual));
  for (size_t i = 0; i < expected.valid.size(); ++i) {
    ASSERT_EQ(actual.valid[i], expected.valid[i]) << "pixel " << i;
    if (!expected.valid[i]) continue;
    ASSERT_EQ(actual.uv[2 * i], expected.uv[2 * i]) << "u at pixel " << i;
    ASSERT_EQ(actual.uv[2 * i + 1], expected.uv[2 * i + 1]) << "v at pixel " << i;
  }
}

void append_f32(std::vector<uint8_t>& bytes, float value, bool little_endian) {
  const auto bits = std::bit_cast<uint32_t>(value);
  for (int k = 0; k < 4; ++k) {
    const int shift = little_endian ? 8 * k : 8 * (3 - k);
    bytes.push_back(static_cast<uint8_t>(bits >> shift));
  }
}
void append_i32(std::vector<uint8_t>& bytes, int32_t value) {
  append_f32(bytes, std::bit_cast<float>(value), true);
}
void append_text(std::vector<uint8_t>& bytes, const std::string& text) {
  bytes.insert(bytes.end(), text.begin(), text.end());
}

std::vector<uint8_t> flo_bytes(float magic, int32_t width, int32_t height, size_t data_floats) {
  std::vector<uint8_t> bytes;
  append_f32(bytes, magic, true);
  append_i32(bytes, width);
  append_i32(bytes, height);
  for (size_t i = 0; i < data_floats; ++i) append_f32(bytes, 0.5f, true);
  return bytes;
}

// A PFM file written by hand: `file_rows` are listed bottom row first, as PFM stores them.
std::vector<uint8_t> pfm_bytes(const std::string& header, const std::vector<float>& data,
                               bool little_endian) {
  std::vector<uint8_t> bytes;
  append_text(bytes, header);
  for (float value : data) append_f32(bytes, value, little_endian);
  return bytes;
}

void expect_format_error(const Result<FlowField>& result, const std::string& what) {
  ASSERT_FALSE(result.ok()) << what << " was accepted";
  EXPECT_EQ(result.error().code, ErrorCode::kFormat) << what << ": " << result.error().message;
  EXPECT_NE(result.error().message.find("test-file"), std::string::npos)
      << what << ": message does not name the file: " << result.error().message;
}

// --- round trips ----------------------------------------------------------------------

TEST(FlowIo, FloRoundTrip) {
  ScratchDir dir;
  const FlowField flow = asymmetric_flow(13, 7);
  ASSERT_TRUE(write_flow(dir / "a.flo", flow).ok());
  auto read = read_flow(dir / "a.flo");
  ASSERT_TRUE(read.ok()) << read.error().message;
  expect_same_flow(flow, *read);
  // Invalid pixels are written as the unknown marker 1e10 and read back as zero flow.
  EXPECT_EQ(read->uv[2 * 3], 0.f);
  EXPECT_EQ(std::filesystem::file_size(dir / "a.flo"), 12u + 13u * 7u * 8u);
}

TEST(FlowIo, FloUnknownValuesAndNanAreInvalid) {
  std::vector<uint8_t> bytes = flo_bytes(202021.25f, 3, 1, 0);
  for (float value : {1.5f, -2.f, 2e9f, 0.f, std::numeric_limits<float>::quiet_NaN(), 1.f}) {
    append_f32(bytes, value, true);
  }
  auto flow = decode_flo(bytes, "test-file");
  ASSERT_TRUE(flow.ok()) << flow.error().message;
  EXPECT_EQ(flow->valid, (std::vector<uint8_t>{1, 0, 0}));
  EXPECT_EQ(flow->uv[0], 1.5f);
  EXPECT_EQ(flow->uv[1], -2.f);
}

TEST(FlowIo, KittiPngRoundTrip) {
  ScratchDir dir;
  const FlowField flow = asymmetric_flow(11, 6);
  ASSERT_TRUE(write_flow(dir / "a.png", flow).ok());
  auto read = read_flow(dir / "a.png");
  ASSERT_TRUE(read.ok()) << read.error().message;
  expect_same_flow(flow, *read);
}

TEST(FlowIo, KittiPngEncodingMatchesTheDevkit) {
  // Checks the raw channels, not just a round trip: R = u·64 + 2^15, G = v·64 + 2^15,
  // B = valid, in OpenCV's BGR order on disk.
  ScratchDir dir;
  FlowField flow = make_flow_field(2, 1);
  flow.uv = {1.5f, -0.25f, 1000.f, -1000.f};
  flow.valid = {1, 0};
  ASSERT_TRUE(write_kitti_png(dir / "k.png", flow).ok());
  const cv::Mat raw = cv::imread((dir / "k.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(raw.type(), CV_16UC3);
  const auto* px = raw.ptr<uint16_t>(0);
  EXPECT_EQ(px[0], 1);           // B: valid
  EXPECT_EQ(px[1], 32768 - 16);  // G: v = -0.25
  EXPECT_EQ(px[2], 32768 + 96);  // R: u = 1.5
  EXPECT_EQ(px[3], 0);           // invalid
  EXPECT_EQ(px[4], 0);           // v = -1000 clamps to code 0 (-512 px)
  EXPECT_EQ(px[5], 65535);       // u = 1000 clamps to the largest code
  auto read = read_kitti_png(dir / "k.png");
  ASSERT_TRUE(read.ok());
  EXPECT_EQ(read->uv[2], 511.984375f);  // (65535 - 32768) / 64
  EXPECT_EQ(read->uv[3], -512.f);
}

TEST(FlowIo, PfmRoundTrip) {
  ScratchDir dir;
  const FlowField flow = asymmetric_flow(9, 5);
  // Upper-case extension: picking the format by extension is case-insensitive.
  ASSERT_TRUE(write_flow(dir / "a.PFM", flow).ok());
  auto read = read_flow(dir / "a.PFM");
  ASSERT_TRUE(read.ok()) << read.error().message;
  expect_same_flow(flow, *read);
}

TEST(FlowIo, PfmWriterStoresBottomRowFirstLittleEndian) {
  const FlowField flow = asymmetric_flow(4, 3);
  auto bytes = encode_pfm(flow);
  ASSERT_TRUE(bytes.ok());
  const std::string header = "PF\n4 3\n-1\n";
  ASSERT_EQ(bytes->size(), header.size() + 4 * 3 * 12);
  EXPECT_EQ(std::string(bytes->begin(), bytes->begin() + header.size()), header);
  // The first texel in the file is pixel (0, height − 1), little endian.
  float first_u, first_third;
  std::memcpy(&first_u, bytes->data() + header.size(), 4);
  std::memcpy(&first_third, bytes->data() + header.size() + 8, 4);
  EXPECT_EQ(first_u, flow.uv[2 * (2 * 4 + 0)]);
  EXPECT_EQ(first_third, 0.f);
}

TEST(FlowIo, PfmReadsBothByteOrdersBottomRowFirst) {
  // 2 × 2 field, rows in file order: bottom row (y = 1) first.
  const std::vector<float> data = {
      10, 11, 0, 12, 13, 0,  // y = 1: (0,1) then (1,1)
      1,  2,  0, 3,  4,  0,  // y = 0
  };
  for (const bool little_endian : {true, false}) {
    const std::string header = little_endian ? "PF\n2 2\n-1.0\n" : "PF\n2 2\n1.0\n";
    auto flow = decode_pfm(pfm_bytes(header, data, little_endian), "test-file");
    ASSERT_TRUE(flow.ok()) << flow.error().message;
    EXPECT_EQ(flow->uv, (std::vector<float>{1, 2, 3, 4, 10, 11, 12, 13}))
        << (little_endian ? "little" : "big") << " endian";
    EXPECT_EQ(flow->valid, (std::vector<uint8_t>{1, 1, 1, 1}));
  }
}

TEST(FlowIo, PfmWithTwoChannelsAndHeaderOnOneLine) {
  const std::vector<float> data = {5, 6, 7, 8};  // 2 × 1, two channels per pixel
  auto flow = decode_pfm(pfm_bytes("PF 2 1 -1\n", data, true), "test-file");
  ASSERT_TRUE(flow.ok()) << flow.error().message;
  EXPECT_EQ(flow->uv, (std::vector<float>{5, 6, 7, 8}));
}

TEST(FlowIo, PfmNonFiniteValuesAreInvalid) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::vector<float> data = {nan, 1, 0, 2, 3, 0};
  auto flow = decode_pfm(pfm_bytes("PF\n2 1\n-1\n", data, true), "test-file");
  ASSERT_TRUE(flow.ok());
  EXPECT_EQ(flow->valid, (std::vector<uint8_t>{0, 1}));
}

// --- malformed files --------------------------------------------------------------------

TEST(FlowIo, MalformedFloFilesAreFormatErrors) {
  expect_format_error(decode_flo(std::vector<uint8_t>{1, 2, 3}, "test-file"), "short header");
  expect_format_error(decode_flo(flo_bytes(202021.f, 1, 1, 2), "test-file"), "bad magic");
  expect_format_error(decode_flo(flo_bytes(202021.25f, -4, 2, 16), "test-file"), "negative w");
  expect_format_error(decode_flo(flo_bytes(202021.25f, 4, 0, 0), "test-file"), "zero h");
  expect_format_error(decode_flo(flo_bytes(202021.25f, 1 << 20, 1 << 20, 0), "test-file"),
                      "huge dims");
  expect_format_error(decode_flo(flo_bytes(202021.25f, 1 << 15, 1 << 15, 4), "test-file"),
                      "large dims, little data");
  auto truncated = flo_bytes(202021.25f, 3, 2, 12);
  truncated.pop_back();
  expect_format_error(decode_flo(truncated, "test-file"), "truncated data");
  expect_format_error(decode_flo(flo_bytes(202021.25f, 3, 2, 13), "test-file"), "trailing data");
}

TEST(FlowIo, MalformedPfmFilesAreFormatErrors) {
  const std::vector<float> one_pixel = {1, 2, 0};
  auto pfm = [&](const std::string& header) {
    return decode_pfm(pfm_bytes(header, one_pixel, true), "test-file");
  };
  expect_format_error(pfm("P6\n1 1\n255\n"), "PPM magic");
  expect_format_error(pfm("Pf\n1 1\n-1\n"), "single channel");
  expect_format_error(pfm("PF\n-1 1\n-1\n"), "negative width");
  expect_format_error(pfm("PF\n1 0\n-1\n"), "zero height");
  expect_format_error(pfm("PF\n99999999 99999999\n-1\n"), "huge dims");
  expect_format_error(pfm("PF\n1x 1\n-1\n"), "garbage in width");
  expect_format_error(pfm("PF\n1 1\n0\n"), "zero scale");
  expect_format_error(pfm("PF\n1 1\nnan\n"), "NaN scale");
  expect_format_error(pfm("PF\n2 2\n-1\n"), "truncated data");
  expect_format_error(pfm("PF\n1 1\n-1"), "no separator after scale");
  expect_format_error(decode_pfm(pfm_bytes("PF\n1 1", {}, true), "test-file"), "header only");
  expect_format_error(decode_pfm(std::vector<uint8_t>{}, "test-file"), "empty");
  std::vector<uint8_t> long_token(5000, '7');
  long_token[0] = 'P';
  long_token[1] = 'F';
  long_token[2] = '\n';
  expect_format_error(decode_pfm(long_token, "test-file"), "endless token");
}

TEST(FlowIo, MalformedKittiPngsAreFormatErrors) {
  // An 8-bit RGB PNG is an image, not KITTI flow.
  std::vector<uint8_t> eight_bit;
  ASSERT_TRUE(cv::imencode(".png", cv::Mat(4, 4, CV_8UC3, cv::Scalar(1, 2, 3)), eight_bit));
  expect_format_error(decode_kitti_png(eight_bit, "test-file"), "8-bit PNG");

  std::vector<uint8_t> good;
  ASSERT_TRUE(cv::imencode(".png", cv::Mat(32, 32, CV_16UC3, cv::Scalar(1, 40000, 30000)), good));
  ASSERT_TRUE(decode_kitti_png(good, "test-file").ok());

  std::vector<uint8_t> truncated(good.begin(), good.begin() + good.size() / 2);
  expect_format_error(decode_kitti_png(truncated, "test-file"), "truncated PNG");
  std::vector<uint8_t> header_only(good.begin(), good.begin() + 20);
  expect_format_error(decode_kitti_png(header_only, "test-file"), "PNG header cut short");

  std::vector<uint8_t> huge = good;  // IHDR width 2^30 (big endian at offset 16)
  huge[16] = 0x40;
  expect_format_error(decode_kitti_png(huge, "test-file"), "huge width");
  std::vector<uint8_t> zero = good;
  zero[20] = zero[21] = zero[22] = zero[23] = 0;
  expect_format_error(decode_kitti_png(zero, "test-file"), "zero height");

  const std::vector<uint8_t> text = {'h', 'e', 'l', 'l', 'o'};
  expect_format_error(decode_kitti_png(text, "test-file"), "not a PNG");
}

TEST(FlowIo, MissingFilesAreIoErrorsAndUnknownExtensionsUnsupported) {
  ScratchDir dir;
  for (const char* name : {"none.flo", "none.png", "none.pfm"}) {
    auto flow = read_flow(dir / name);
    ASSERT_FALSE(flow.ok());
    EXPECT_EQ(flow.error().code, ErrorCode::kIo) << name;
    EXPECT_NE(flow.error().message.find(name), std::string::npos) << flow.error().message;
  }
  auto unknown = read_flow(dir / "flow.exr");
  ASSERT_FALSE(unknown.ok());
  EXPECT_EQ(unknown.error().code, ErrorCode::kUnsupported);
  EXPECT_EQ(write_flow(dir / "flow.txt", asymmetric_flow(2, 2)).error().code,
            ErrorCode::kUnsupported);
}

TEST(FlowIo, WritersRejectInconsistentFields) {
  ScratchDir dir;
  FlowField broken = make_flow_field(4, 4);
  broken.uv.pop_back();
  for (const char* name : {"a.flo", "a.png", "a.pfm"}) {
    const Status status = write_flow(dir / name, broken);
    ASSERT_FALSE(status.ok()) << name;
    EXPECT_EQ(status.error().code, ErrorCode::kInvalidArgument) << name;
  }
}

// --- real files -------------------------------------------------------------------------

TEST(FlowIoShared, ChairsGroundTruth) {
  VKFLOW_REQUIRE_SHARED("data/chairs/0000000-gt.flo");
  for (int sample = 0; sample < 5; ++sample) {
    const auto path =
        vkflow::testing::shared_dir() / ("data/chairs/000000" + std::to_string(sample) + "-gt.flo");
    auto flow = read_flow(path);
    ASSERT_TRUE(flow.ok()) << flow.error().message;
    EXPECT_EQ(flow->width, 512);
    EXPECT_EQ(flow->height, 384);
    float max_abs = 0;
    size_t valid = 0;
    for (size_t i = 0; i < flow->uv.size(); ++i)
      max_abs = std::max(max_abs, std::fabs(flow->uv[i]));
    for (uint8_t v : flow->valid) valid += v;
    EXPECT_EQ(valid, 512u * 384u) << "FlyingChairs GT is dense";
    // FlyingChairs motions stay well below 200 px; any decode slip gives garbage far above.
    EXPECT_GT(max_abs, 1.f);
    EXPECT_LT(max_abs, 200.f);
  }
  // Known values (read independently with numpy): corners of sample 0, and its u range.
  auto flow = read_flow(vkflow::testing::shared_dir() / "data/chairs/0000000-gt.flo");
  ASSERT_TRUE(flow.ok());
  EXPECT_EQ(flow->uv[0], -19.5f);
  EXPECT_EQ(flow->uv[1], 13.75f);
  const size_t last = 512u * 384u - 1;
  EXPECT_EQ(flow->uv[2 * last], -0.59375f);
  EXPECT_EQ(flow->uv[2 * last + 1], -1.34375f);
  float u_min = 1e9f, u_max = -1e9f;
  for (size_t i = 0; i < flow->valid.size(); ++i) {
    u_min = std::min(u_min, flow->uv[2 * i]);
    u_max = std::max(u_max, flow->uv[2 * i]);
  }
  EXPECT_EQ(u_min, -75.65625f);
  EXPECT_EQ(u_max, 38.03125f);
}

TEST(FlowIoShared, MiddleburyUnknownPixels) {
  VKFLOW_REQUIRE_SHARED("data/middlebury/Dimetrodon/flow10.flo");
  auto flow = read_flow(vkflow::testing::shared_dir() / "data/middlebury/Dimetrodon/flow10.flo");
  ASSERT_TRUE(flow.ok()) << flow.error().message;
  EXPECT_EQ(flow->width, 584);
  EXPECT_EQ(flow->height, 388);
  size_t invalid = 0;
  for (uint8_t v : flow->valid) invalid += v == 0;
  EXPECT_EQ(invalid, 10772u);  // pixels with |value| > 1e9, counted with numpy
}

TEST(FlowIoShared, KittiGroundTruthValidFraction) {
  VKFLOW_REQUIRE_SHARED("data/kitti15/training/flow_occ/000000_10.png");
  auto flow =
      read_flow(vkflow::testing::shared_dir() / "data/kitti15/training/flow_occ/000000_10.png");
  ASSERT_TRUE(flow.ok()) << flow.error().message;
  EXPECT_EQ(flow->width, 1242);
  EXPECT_EQ(flow->height, 375);
  size_t valid = 0;
  float max_abs_u = 0;
  for (size_t i = 0; i < flow->valid.size(); ++i) {
    if (!flow->valid[i]) continue;
    ++valid;
    max_abs_u = std::max(max_abs_u, std::fabs(flow->uv[2 * i]));
  }
  // Sparse LiDAR-based GT: 75453 of 465750 pixels (16.2 %), counted with numpy/OpenCV.
  EXPECT_EQ(valid, 75453u);
  EXPECT_NEAR(static_cast<double>(valid) / (1242.0 * 375.0), 0.16200, 1e-5);
  EXPECT_EQ(max_abs_u, 184.25f);
}

}  // namespace
}  // namespace vkflow::io
