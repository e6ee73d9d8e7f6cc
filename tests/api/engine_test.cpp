// The C++ API end to end on the golden fixtures, input/output layouts, and errors as values.
#include <gtest/gtest.h>

#include <fstream>
#include <iterator>

#include "api_fixtures.hpp"
#include "vkflow/version.h"

namespace vkflow::api_test {
namespace {

TEST(Version, ComesFromTheProject) {
  const Version v = version();
  EXPECT_EQ(v.major, VKFLOW_VERSION_MAJOR);
  EXPECT_EQ(v.minor, VKFLOW_VERSION_MINOR);
  EXPECT_EQ(v.patch, VKFLOW_VERSION_PATCH);
  EXPECT_EQ(std::string(version_string()), std::to_string(v.major) + "." + std::to_string(v.minor) +
                                               "." + std::to_string(v.patch));
}

class ApiGolden : public ::testing::TestWithParam<std::string> {};

// fp16 stores the volume pyramid and the encoders' temporaries as 16-bit floats. Measured on
// lavapipe (which rounds to nearest): max 0.055 px, mean 0.0066 px (RAFT-small, 197x130; these
// random-weight models amplify perturbations more than trained ones: the official RAFT-small
// on Sintel moves by 5e-4 px on average), RAFT-large max 0.007 px. A device rounding towards
// zero has twice the error per stored value, hence 2.5x.
constexpr double kFp16MaxDiff = 0.15, kFp16MeanDiff = 0.02;

TEST_P(ApiGolden, MatchesTorchvision) {
  VKFLOW_REQUIRE_GOLDEN();
  auto engine = make_engine(GetParam());
  ASSERT_TRUE(engine);
  EXPECT_EQ(engine->architecture(),
            GetParam() == "raft_large" ? Architecture::kLarge : Architecture::kSmall);
  const GoldenCase c = load_case(GetParam(), 128, 160);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok()) << session.error().message;

  EstimateOptions options;  // 12 iterations, as the fixtures
  auto full = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(full.ok()) << full.error().message;
  EXPECT_EQ(full->width, 160);
  EXPECT_EQ(full->height, 128);
  EXPECT_FALSE(full->timings.empty());
  // The bounds of tests/raft/golden_test.cpp: measured <= 1e-5 px (low) and 7e-5 px (full) on
  // lavapipe; 1e-4 px leaves room for other devices' fp32 rounding, and the full-resolution
  // flow is 8x the low one, so its bound is 8x.
  EXPECT_LE(max_abs_diff(full->uv, c.flow_up, GetParam() + " full"), 8e-4);

  options.resolution = OutputResolution::kLow;
  auto low = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(low.ok()) << low.error().message;
  EXPECT_EQ(low->width, 20);
  EXPECT_EQ(low->height, 16);
  EXPECT_LE(max_abs_diff(low->uv, c.flow_low, GetParam() + " low"), 1e-4);
  EXPECT_EQ(engine->validation_message_count(), 0u);
}

// Precision::kFp16 against the same torchvision flows, on both fixture sizes: every value the
// encoders and the volume store carries a relative error of up to 2^-11, which the 12
// iterations carry into the flow.
TEST_P(ApiGolden, Fp16MatchesTorchvision) {
  VKFLOW_REQUIRE_GOLDEN();
  EngineOptions engine_options;
  engine_options.precision = Precision::kFp16;
  auto engine = Engine::create(weights_path(GetParam()), engine_options);
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  if (!(*engine)->device().storage_16bit) GTEST_SKIP() << "no 16-bit storage on this device";
  EXPECT_EQ((*engine)->precision(), Precision::kFp16);
  auto session = (*engine)->create_session();
  ASSERT_TRUE(session.ok()) << session.error().message;
  for (const auto& [h, w] : {std::pair{128, 160}, std::pair{130, 197}}) {
    const GoldenCase c = load_case(GetParam(), h, w);
    EstimateOptions options;
    options.correlation = CorrelationMode::kVolume;
    auto full = (*session)->estimate(c.view1(), c.view2(), options);
    ASSERT_TRUE(full.ok()) << full.error().message;
    double sum = 0;
    for (size_t i = 0; i < full->uv.size(); ++i) sum += std::abs(full->uv[i] - c.flow_up[i]);
    const double max = max_abs_diff(full->uv, c.flow_up, GetParam() + " fp16");
    std::printf("%s %dx%d fp16 against torchvision: max |diff| %.3g px, mean %.3g px\n",
                GetParam().c_str(), w, h, max, sum / double(full->uv.size()));
    EXPECT_LE(max, kFp16MaxDiff);
    EXPECT_LE(sum / double(full->uv.size()), kFp16MeanDiff);
  }
  EXPECT_EQ((*engine)->validation_message_count(), 0u);
}

INSTANTIATE_TEST_SUITE_P(Models, ApiGolden, ::testing::Values("raft_small", "raft_large"),
                         [](const auto& param_info) { return std::string(param_info.param); });

std::vector<uint8_t> file_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// Memory-loaded weights, BGR input with padded rows and a strided output give exactly the
// result of file weights, packed RGB and a packed output: only the layout differs.
TEST(ApiLayouts, MemoryWeightsBgrAndStridesAreExact) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 136, 200);
  auto from_file = make_engine("raft_small");
  ASSERT_TRUE(from_file);
  const std::vector<uint8_t> bytes = file_bytes(weights_path("raft_small"));
  auto from_memory = Engine::create(std::span<const uint8_t>(bytes));
  ASSERT_TRUE(from_memory.ok()) << from_memory.error().message;
  EstimateOptions options;
  options.iterations = 3;

  auto s1 = from_file->create_session();
  ASSERT_TRUE(s1.ok());
  auto want = (*s1)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(want.ok()) << want.error().message;

  const size_t in_stride = size_t(c.width) * 3 + 7;
  std::vector<uint8_t> bgr[2];
  for (int i = 0; i < 2; ++i) {
    const std::vector<uint8_t>& rgb = i == 0 ? c.image1 : c.image2;
    bgr[i].assign(in_stride * c.height, 0xAB);
    for (int y = 0; y < c.height; ++y)
      for (int x = 0; x < c.width; ++x)
        for (int k = 0; k < 3; ++k)
          bgr[i][y * in_stride + 3 * x + k] = rgb[(size_t(y) * c.width + x) * 3 + (2 - k)];
  }
  const ImageView a{bgr[0].data(), c.width, c.height, in_stride, PixelFormat::kBgr8};
  const ImageView b{bgr[1].data(), c.width, c.height, in_stride, PixelFormat::kBgr8};
  const size_t out_stride = size_t(c.width) * 2 + 6;
  std::vector<float> out(out_stride * c.height, -7.f);
  auto s2 = (*from_memory)->create_session();
  ASSERT_TRUE(s2.ok());
  const Status st =
      (*s2)->estimate_into(a, b, options, {out.data(), c.width, c.height, out_stride});
  ASSERT_TRUE(st.ok()) << st.error().message;
  for (int y = 0; y < c.height; ++y) {
    for (int x = 0; x < 2 * c.width; ++x)
      ASSERT_EQ(out[y * out_stride + x], want->uv[size_t(y) * c.width * 2 + x]) << y << "," << x;
    for (size_t x = 2 * size_t(c.width); x < out_stride; ++x)
      ASSERT_EQ(out[y * out_stride + x], -7.f) << "wrote past the row at " << y;
  }
}

class ApiErrors : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    std::string why;
    if (!ensure_fixtures(why)) return;
    engine_ = make_engine("raft_small");
  }
  static void TearDownTestSuite() { engine_.reset(); }
  void SetUp() override {
    VKFLOW_REQUIRE_GOLDEN();
    ASSERT_TRUE(engine_);
    auto s = engine_->create_session();
    ASSERT_TRUE(s.ok()) << s.error().message;
    session_ = std::move(*s);
  }
  static inline std::shared_ptr<Engine> engine_;
  std::unique_ptr<Session> session_;
};

TEST_F(ApiErrors, BadWeightBytes) {
  const std::vector<uint8_t> junk = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
  auto e = Engine::create(std::span<const uint8_t>(junk));
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.error().code, ErrorCode::kFormat) << e.error().message;
  EXPECT_FALSE(e.error().message.empty());
}

TEST_F(ApiErrors, MissingWeightsFile) {
  auto e = Engine::create(fs::path("/nonexistent/weights.safetensors"));
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.error().code, ErrorCode::kIo) << e.error().message;
}

TEST_F(ApiErrors, WrongArchitecture) {
  EngineOptions options;
  options.expected_architecture = Architecture::kLarge;
  auto e = Engine::create(weights_path("raft_small"), options);
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.error().code, ErrorCode::kInvalidArgument) << e.error().message;
}

TEST_F(ApiErrors, MismatchedImageSizes) {
  std::vector<uint8_t> a(160 * 128 * 3), b(168 * 128 * 3);
  auto r = session_->estimate({a.data(), 160, 128}, {b.data(), 168, 128});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("differ in size"), std::string::npos) << r.error().message;
}

TEST_F(ApiErrors, ImagesBelow128Pixels) {
  std::vector<uint8_t> a(160 * 120 * 3);
  auto r = session_->estimate({a.data(), 160, 120}, {a.data(), 160, 120});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(r.error().message.find("128"), std::string::npos) << r.error().message;
}

TEST_F(ApiErrors, NullImageAndBadStrideAndIterations) {
  std::vector<uint8_t> a(160 * 128 * 3);
  auto null_data = session_->estimate({nullptr, 160, 128}, {a.data(), 160, 128});
  ASSERT_FALSE(null_data.ok());
  EXPECT_EQ(null_data.error().code, ErrorCode::kInvalidArgument);
  auto stride = session_->estimate({a.data(), 160, 128, 100}, {a.data(), 160, 128, 100});
  ASSERT_FALSE(stride.ok());
  EXPECT_EQ(stride.error().code, ErrorCode::kInvalidArgument);
  EstimateOptions zero;
  zero.iterations = 0;
  auto iterations = session_->estimate({a.data(), 160, 128}, {a.data(), 160, 128}, zero);
  ASSERT_FALSE(iterations.ok());
  EXPECT_EQ(iterations.error().code, ErrorCode::kInvalidArgument);
}

TEST_F(ApiErrors, WrongOutputSize) {
  std::vector<uint8_t> a(160 * 128 * 3);
  std::vector<float> out(20 * 16 * 2);
  // Full resolution wants 160x128; a low-resolution-sized buffer is refused before any work.
  const Status st = session_->estimate_into({a.data(), 160, 128}, {a.data(), 160, 128}, {},
                                            {out.data(), 20, 16, 0});
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(st.error().message.find("160x128"), std::string::npos) << st.error().message;
}

TEST_F(ApiErrors, TooLargeForTheVolume) {
  // 2048x2048 -> a 256x256 grid: a 65536^2 float volume (16 GiB, 2^32 values), past every
  // device's storage binding and texel buffer limit (both 32-bit). The limits are checked
  // before anything is allocated, so this is quick.
  std::vector<uint8_t> a(2048 * 2048 * 3);
  EstimateOptions options;
  options.correlation = CorrelationMode::kVolume;
  auto r = session_->estimate({a.data(), 2048, 2048}, {a.data(), 2048, 2048}, options);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kTooLarge) << r.error().message;
  EXPECT_EQ(engine_->resolve_correlation(2048, 2048), CorrelationMode::kOnTheFly);
  EXPECT_EQ(engine_->resolve_correlation(160, 128), CorrelationMode::kVolume);
}

TEST_F(ApiErrors, SessionStillWorksAfterErrors) {
  VKFLOW_REQUIRE_GOLDEN();
  std::vector<uint8_t> small(100 * 100 * 3);
  ASSERT_FALSE(session_->estimate({small.data(), 100, 100}, {small.data(), 100, 100}).ok());
  const GoldenCase c = load_case("raft_small", 128, 160);
  EstimateOptions options;
  options.iterations = 2;
  auto r = session_->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->uv.size(), size_t(128) * 160 * 2);
}

}  // namespace
}  // namespace vkflow::api_test
