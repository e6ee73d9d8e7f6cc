// The input formats beyond 8-bit RGB/BGR (grayscale, 16-bit, NV12), converted on the device by
// shaders/prepare_input.comp: each against an 8-bit RGB image that means the same, through the
// public API, and NV12's conversion against a CPU one done here from the BT.601 definition.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "api_fixtures.hpp"
#include "raft/ops.hpp"
#include "runtime/transfer.hpp"
#include "support/vulkan_fixture.hpp"

namespace vkflow::api_test {
namespace {

// Few iterations: the equalities below hold bit for bit at any count.
EstimateOptions short_run() {
  EstimateOptions o;
  o.iterations = 3;
  return o;
}

std::vector<float> flow_of(Session& session, const ImageView& a, const ImageView& b) {
  auto r = session.estimate(a, b, short_run());
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  return r.ok() ? r->uv : std::vector<float>{};
}

bool bitwise_equal(const std::vector<float>& a, const std::vector<float>& b) {
  return !a.empty() && a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), a.size() * sizeof(float)) == 0;
}

// One channel of an RGB image (the green one: any channel makes a valid gray picture).
std::vector<uint8_t> green_of(const std::vector<uint8_t>& rgb) {
  std::vector<uint8_t> gray(rgb.size() / 3);
  for (size_t p = 0; p < gray.size(); ++p) gray[p] = rgb[3 * p + 1];
  return gray;
}
std::vector<uint8_t> replicated(const std::vector<uint8_t>& gray) {
  std::vector<uint8_t> rgb(gray.size() * 3);
  for (size_t p = 0; p < gray.size(); ++p) rgb[3 * p] = rgb[3 * p + 1] = rgb[3 * p + 2] = gray[p];
  return rgb;
}
// `values` per row of `row_values`, copied into rows `stride` bytes apart (the gap filled with
// a pattern the conversion must not read).
template <class T>
std::vector<uint8_t> with_stride(const std::vector<T>& values, size_t row_values, size_t stride) {
  const size_t rows = values.size() / row_values;
  std::vector<uint8_t> out(rows * stride, 0xA5);
  for (size_t y = 0; y < rows; ++y)
    std::memcpy(out.data() + y * stride, values.data() + y * row_values, row_values * sizeof(T));
  return out;
}
std::vector<uint16_t> times_257(const std::vector<uint8_t>& v) {
  std::vector<uint16_t> out(v.size());
  for (size_t i = 0; i < v.size(); ++i) out[i] = uint16_t(v[i] * 257);
  return out;
}

class InputFormats : public ::testing::Test {
 protected:
  void SetUp() override {
    VKFLOW_REQUIRE_GOLDEN();
    c_ = load_case("raft_small", 128, 160);
    engine_ = make_engine("raft_small");
    ASSERT_TRUE(engine_);
    auto s = engine_->create_session();
    ASSERT_TRUE(s.ok()) << s.error().message;
    session_ = std::move(*s);
  }
  GoldenCase c_;
  std::shared_ptr<Engine> engine_;
  std::unique_ptr<Session> session_;
};

TEST_F(InputFormats, Gray8EqualsRgbWithThreeEqualChannels) {
  const int w = c_.width, h = c_.height;
  const auto g1 = green_of(c_.image1), g2 = green_of(c_.image2);
  const auto rgb1 = replicated(g1), rgb2 = replicated(g2);
  const std::vector<float> want = flow_of(*session_, {rgb1.data(), w, h, 0, PixelFormat::kRgb8},
                                          {rgb2.data(), w, h, 0, PixelFormat::kRgb8});
  // Packed, and with rows 7 bytes longer than the pixels.
  const auto s1 = with_stride(g1, w, w + 7), s2 = with_stride(g2, w, w + 7);
  EXPECT_TRUE(bitwise_equal(flow_of(*session_, {g1.data(), w, h, 0, PixelFormat::kGray8},
                                    {g2.data(), w, h, 0, PixelFormat::kGray8}),
                            want));
  EXPECT_TRUE(
      bitwise_equal(flow_of(*session_, {s1.data(), w, h, size_t(w) + 7, PixelFormat::kGray8},
                            {s2.data(), w, h, size_t(w) + 7, PixelFormat::kGray8}),
                    want));
}

TEST_F(InputFormats, SixteenBitTimes257EqualsEightBit) {
  const int w = c_.width, h = c_.height;
  const std::vector<float> want = flow_of(*session_, c_.view1(), c_.view2());
  // RGB16 with 4 spare bytes a row (the stride stays even, as uint16 rows must).
  const size_t stride16 = size_t(w) * 6 + 4;
  const auto a = with_stride(times_257(c_.image1), size_t(w) * 3, stride16);
  const auto b = with_stride(times_257(c_.image2), size_t(w) * 3, stride16);
  EXPECT_TRUE(bitwise_equal(flow_of(*session_, {a.data(), w, h, stride16, PixelFormat::kRgb16},
                                    {b.data(), w, h, stride16, PixelFormat::kRgb16}),
                            want));
  // BGR16 (OpenCV's CV_16UC3), packed.
  const auto swapped = [](std::vector<uint8_t> rgb) {
    for (size_t p = 0; p + 2 < rgb.size(); p += 3) std::swap(rgb[p], rgb[p + 2]);
    return times_257(rgb);
  };
  const auto bgr1 = swapped(c_.image1), bgr2 = swapped(c_.image2);
  EXPECT_TRUE(bitwise_equal(
      flow_of(*session_,
              {reinterpret_cast<const uint8_t*>(bgr1.data()), w, h, 0, PixelFormat::kBgr16},
              {reinterpret_cast<const uint8_t*>(bgr2.data()), w, h, 0, PixelFormat::kBgr16}),
      want));

  const auto g1 = green_of(c_.image1), g2 = green_of(c_.image2);
  const auto rgb1 = replicated(g1), rgb2 = replicated(g2);
  const std::vector<float> want_gray =
      flow_of(*session_, {rgb1.data(), w, h, 0, PixelFormat::kRgb8},
              {rgb2.data(), w, h, 0, PixelFormat::kRgb8});
  const auto g16a = times_257(g1), g16b = times_257(g2);
  EXPECT_TRUE(bitwise_equal(
      flow_of(*session_,
              {reinterpret_cast<const uint8_t*>(g16a.data()), w, h, 0, PixelFormat::kGray16},
              {reinterpret_cast<const uint8_t*>(g16b.data()), w, h, 0, PixelFormat::kGray16}),
      want_gray));
}

// ---- NV12 ---------------------------------------------------------------------------------

// BT.601 limited range, from its definition (Kr = 0.299, Kb = 0.114; Y 16..235, U, V 16..240),
// in double: the oracle for the shader's float constants.
constexpr double kKr = 0.299, kKb = 0.114, kKg = 1 - kKr - kKb;
constexpr double kYScale = 255.0 / 219.0, kCScale = 255.0 / 224.0;

struct Nv12 {
  int width = 0, height = 0;
  size_t stride = 0;
  std::vector<uint8_t> bytes;  // Y rows, then U, V rows, `stride` apart
  uint8_t y(int r, int c) const { return bytes[size_t(r) * stride + c]; }
  uint8_t u(int r, int c) const { return bytes[size_t(height + r / 2) * stride + (c / 2) * 2]; }
  uint8_t v(int r, int c) const { return bytes[size_t(height + r / 2) * stride + (c / 2) * 2 + 1]; }
};

uint8_t to_byte(double x) {
  return uint8_t(std::clamp(std::lround(x), 0L, 255L));
}

// RGB → NV12 (the inverse matrix, chroma averaged over each 2×2 block), to make test input.
Nv12 to_nv12(const std::vector<uint8_t>& rgb, int w, int h, size_t stride) {
  Nv12 out{w, h, stride, std::vector<uint8_t>(size_t(h + h / 2) * stride, 0x5A)};
  const auto at = [&](int r, int c, int k) { return double(rgb[(size_t(r) * w + c) * 3 + k]); };
  for (int r = 0; r < h; ++r)
    for (int c = 0; c < w; ++c) {
      const double luma = kKr * at(r, c, 0) + kKg * at(r, c, 1) + kKb * at(r, c, 2);
      out.bytes[size_t(r) * stride + c] = to_byte(16 + luma / kYScale);
    }
  for (int r = 0; r < h; r += 2)
    for (int c = 0; c < w; c += 2) {
      double cb = 0, cr = 0;
      for (int dr = 0; dr < 2; ++dr)
        for (int dc = 0; dc < 2; ++dc) {
          const double R = at(r + dr, c + dc, 0), G = at(r + dr, c + dc, 1),
                       B = at(r + dr, c + dc, 2);
          const double luma = kKr * R + kKg * G + kKb * B;
          cb += (B - luma) / (2 * (1 - kKb)) / 4;
          cr += (R - luma) / (2 * (1 - kKr)) / 4;
        }
      const size_t uv = size_t(h + r / 2) * stride + c;
      out.bytes[uv] = to_byte(128 + cb / kCScale);
      out.bytes[uv + 1] = to_byte(128 + cr / kCScale);
    }
  return out;
}

// NV12 → RGB in 0..255, clamped (what the shader computes, in double).
std::array<double, 3> nv12_rgb(const Nv12& im, int r, int c) {
  const double y = kYScale * (im.y(r, c) - 16.0);
  const double u = kCScale * (im.u(r, c) - 128.0), v = kCScale * (im.v(r, c) - 128.0);
  const double R = y + 2 * (1 - kKr) * v;
  const double B = y + 2 * (1 - kKb) * u;
  const double G = y - (2 * (1 - kKb) * kKb / kKg) * u - (2 * (1 - kKr) * kKr / kKg) * v;
  return {std::clamp(R, 0.0, 255.0), std::clamp(G, 0.0, 255.0), std::clamp(B, 0.0, 255.0)};
}

class PrepareInput : public testing::VulkanTest {};

// The prepared input itself (the normalised, padded float image the encoders read) against
// the CPU conversion: the shader's float arithmetic and 8-digit constants keep within 2e-6 of
// the exact value (1 unit of 8-bit input is 7.8e-3 in this range, so a wrong coefficient,
// channel or chroma position shows up thousands of times larger).
TEST_F(PrepareInput, Nv12EqualsTheCpuConversion) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 128, 160);
  const int w = c.width, h = c.height;
  Nv12 im = to_nv12(c.image1, w, h, size_t(w) + 6);
  // Extremes the clamp must catch (beyond 0..255 before it): bright and dark Y under
  // saturated chroma in the first 2x2 blocks of the first row.
  const uint8_t extremes[4][3] = {{255, 240, 240}, {16, 16, 16}, {235, 16, 240}, {0, 240, 16}};
  for (int block = 0; block < 4; ++block) {
    for (int dy = 0; dy < 2; ++dy)
      for (int dx = 0; dx < 2; ++dx)
        im.bytes[size_t(dy) * im.stride + 2 * block + dx] = extremes[block][0];
    im.bytes[size_t(h) * im.stride + 2 * block] = extremes[block][1];
    im.bytes[size_t(h) * im.stride + 2 * block + 1] = extremes[block][2];
  }
  std::vector<uint8_t> words(im.bytes);
  words.resize((words.size() + 3) / 4 * 4);
  rt::Buffer bytes = ctx().allocator().create(words.size(), rt::MemoryKind::kDevice, "nv12");
  rt::upload(ctx(), bytes, words.data(), words.size());
  const raft::Pad pad{2, 1, 3, 0};
  raft::DeviceTensor out =
      raft::make_tensor(ctx(), 1, 3, h + pad.top + pad.bottom, w + pad.left + pad.right, "nv12");
  rt::Sequence seq(ctx());
  seq.begin();
  raft::prepare_image(
      ctx(), seq, {&bytes, uint32_t(h), uint32_t(w), uint32_t(im.stride), 0, PixelFormat::kNv12},
      pad, out, 0);
  seq.end();
  seq.submit_and_wait();
  const std::vector<float> got = rt::download_floats(ctx(), out.buffer, out.elements());
  double worst = 0;
  size_t clamped = 0;
  for (int oy = 0; oy < out.h; ++oy)
    for (int ox = 0; ox < out.w; ++ox) {
      const int r = std::clamp(oy - pad.top, 0, h - 1), col = std::clamp(ox - pad.left, 0, w - 1);
      const auto rgb = nv12_rgb(im, r, col);
      for (int k = 0; k < 3; ++k) {
        clamped += rgb[size_t(k)] == 0.0 || rgb[size_t(k)] == 255.0;
        const double want = 2 * (rgb[size_t(k)] / 255) - 1;
        const double d = std::abs(got[size_t(k) * out.plane() + size_t(oy) * out.w + ox] - want);
        worst = std::isnan(d) ? INFINITY : std::max(worst, d);
      }
    }
  std::cout << "nv12 prepared input: max |diff| " << worst << " (" << clamped
            << " clamped values)\n";
  EXPECT_LE(worst, 2e-6);
  EXPECT_GT(clamped, 0u) << "the extremes above must reach the clamp";
}

// The stated 16-bit mapping, v / 257 in the 8-bit range, on values around its steps: within
// 2 float ulps of the exact value (the driver may divide through a reciprocal).
TEST_F(PrepareInput, Gray16IsScaledByOne257th) {
  const std::vector<uint16_t> values = {0, 1, 128, 256, 257, 258, 32896, 65278, 65534, 65535};
  const int w = int(values.size());
  std::vector<uint8_t> words(values.size() * 2);
  std::memcpy(words.data(), values.data(), words.size());
  words.resize((words.size() + 3) / 4 * 4);
  rt::Buffer bytes = ctx().allocator().create(words.size(), rt::MemoryKind::kDevice, "gray16");
  rt::upload(ctx(), bytes, words.data(), words.size());
  raft::DeviceTensor out = raft::make_tensor(ctx(), 1, 3, 1, w, "gray16");
  rt::Sequence seq(ctx());
  seq.begin();
  raft::prepare_image(
      ctx(), seq, {&bytes, 1, uint32_t(w), uint32_t(w * 2), 0, PixelFormat::kGray16}, {}, out, 0);
  seq.end();
  seq.submit_and_wait();
  const std::vector<float> got = rt::download_floats(ctx(), out.buffer, out.elements());
  for (int k = 0; k < 3; ++k)
    for (int x = 0; x < w; ++x) {
      const double want = 2 * (values[size_t(x)] / 257.0 / 255.0) - 1;
      EXPECT_NEAR(got[size_t(k * w + x)], want, 2.4e-7) << "v = " << values[size_t(x)];
    }
}

// Through the public API (host staging with a row stride, the U, V plane after the Y plane):
// NV12 against the RGB8 picture the CPU conversion rounds to. The conversion itself is checked
// exactly above; here the inputs differ by that rounding (up to half a unit of 8 bits a
// channel, 3.9e-3 after normalising), which the fixture's random weights amplify: measured
// 0.25 px at most and 0.031 px on average after 3 iterations, so the bounds are 0.4 and 0.05 px
// (a U, V plane left out of the upload moves the flow by far more).
TEST_F(InputFormats, Nv12FlowMatchesTheRgbOfItsCpuConversion) {
  const int w = c_.width, h = c_.height;
  const Nv12 a = to_nv12(c_.image1, w, h, size_t(w) + 2), b = to_nv12(c_.image2, w, h, size_t(w));
  const auto rounded = [&](const Nv12& im) {
    std::vector<uint8_t> rgb(size_t(w) * h * 3);
    for (int r = 0; r < h; ++r)
      for (int col = 0; col < w; ++col) {
        const auto px = nv12_rgb(im, r, col);
        for (int k = 0; k < 3; ++k) rgb[(size_t(r) * w + col) * 3 + k] = to_byte(px[size_t(k)]);
      }
    return rgb;
  };
  const auto rgb1 = rounded(a), rgb2 = rounded(b);
  const auto want = flow_of(*session_, {rgb1.data(), w, h, 0, PixelFormat::kRgb8},
                            {rgb2.data(), w, h, 0, PixelFormat::kRgb8});
  const auto got = flow_of(*session_, {a.bytes.data(), w, h, a.stride, PixelFormat::kNv12},
                           {b.bytes.data(), w, h, 0, PixelFormat::kNv12});
  ASSERT_EQ(got.size(), want.size());
  double sum = 0;
  for (size_t i = 0; i < got.size(); ++i) sum += std::abs(double(got[i]) - want[i]);
  const double mean = sum / double(got.size());
  std::cout << "nv12 flow vs rgb8: mean |diff| " << mean << " px\n";
  EXPECT_LE(max_abs_diff(got, want, "nv12 flow vs rgb8"), 0.4);
  EXPECT_LE(mean, 0.05);
}

// ---- refusals -----------------------------------------------------------------------------

void expect_refused(Session& session, const ImageView& view, const std::string& words) {
  auto r = session.estimate(view, view, short_run());
  ASSERT_FALSE(r.ok()) << to_string(view.format) << " " << view.width << "x" << view.height
                       << " stride " << view.row_stride << " was accepted";
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find(words), std::string::npos) << r.error().message;
}

TEST_F(InputFormats, BadLayoutsAreRefused) {
  std::vector<uint8_t> bytes(200 * 200 * 6, 0x80);
  const uint8_t* d = bytes.data();
  expect_refused(*session_, {d, 129, 128, 0, PixelFormat::kNv12}, "even width and height");
  expect_refused(*session_, {d, 128, 131, 0, PixelFormat::kNv12}, "even width and height");
  expect_refused(*session_, {d, 160, 128, 159, PixelFormat::kNv12}, "row needs 160");
  expect_refused(*session_, {d, 160, 128, 159, PixelFormat::kGray8}, "row needs 160");
  expect_refused(*session_, {d, 160, 128, 318, PixelFormat::kGray16}, "row needs 320");
  expect_refused(*session_, {d, 160, 128, 958, PixelFormat::kRgb16}, "row needs 960");
  expect_refused(*session_, {d, 160, 128, 479, PixelFormat::kRgb8}, "row needs 480");
  expect_refused(*session_, {d, 160, 128, 321, PixelFormat::kGray16}, "must be even");
  expect_refused(*session_, {d, 160, 128, 0, static_cast<PixelFormat>(9)}, "unknown pixel format");
  // A refused call leaves the session usable.
  const std::vector<uint8_t> g1 = green_of(c_.image1);
  EXPECT_FALSE(flow_of(*session_, {g1.data(), 160, 128, 0, PixelFormat::kGray8},
                       {g1.data(), 160, 128, 0, PixelFormat::kGray8})
                   .empty());
}

}  // namespace
}  // namespace vkflow::api_test
