// The default model's lookup ($VKFLOW_WEIGHTS first) and errors that carry a hint.
#include <gtest/gtest.h>

#include <cstdlib>
#include <optional>
#include <string>
#include <vector>

#include "api_fixtures.hpp"

namespace vkflow::api_test {
namespace {

// Sets VKFLOW_WEIGHTS for one test and restores what the process had.
class ScopedWeightsVariable {
 public:
  explicit ScopedWeightsVariable(const std::string& value) {
    if (const char* old = std::getenv(kName)) previous_ = old;
    setenv(kName, value.c_str(), 1);
  }
  ~ScopedWeightsVariable() {
    if (previous_)
      setenv(kName, previous_->c_str(), 1);
    else
      unsetenv(kName);
  }
  ScopedWeightsVariable(const ScopedWeightsVariable&) = delete;
  ScopedWeightsVariable& operator=(const ScopedWeightsVariable&) = delete;

 private:
  static constexpr const char* kName = "VKFLOW_WEIGHTS";
  std::optional<std::string> previous_;
};

TEST(DefaultWeights, VariableComesFirst) {
  VKFLOW_REQUIRE_GOLDEN();
  const fs::path weights = weights_path("raft_small");
  const ScopedWeightsVariable variable(weights.string());
  const auto found = Engine::default_weights_path();
  ASSERT_TRUE(found.ok()) << found.error().message;
  EXPECT_EQ(*found, weights);

  // Engine::create without weights loads that file.
  const auto engine = Engine::create(EngineOptions{});
  ASSERT_TRUE(engine.ok()) << engine.error().message;
  EXPECT_EQ((*engine)->architecture(), Architecture::kSmall);
}

TEST(DefaultWeights, VariableNamingNoFileIsAnErrorWithAHint) {
  const fs::path absent = fs::path(testing::source_dir()) / "no-such-dir" / "absent.safetensors";
  const ScopedWeightsVariable variable(absent.string());
  const auto found = Engine::default_weights_path();
  ASSERT_FALSE(found.ok());
  EXPECT_EQ(found.error().code, ErrorCode::kIo);
  EXPECT_EQ(found.error().hint, ErrorHint::kPassWeights);
  EXPECT_NE(found.error().message.find("absent.safetensors"), std::string::npos)
      << found.error().message;
  // No fallback to another model: creating an engine fails the same way.
  const auto engine = Engine::create(EngineOptions{});
  ASSERT_FALSE(engine.ok());
  EXPECT_EQ(engine.error().hint, ErrorHint::kPassWeights);
}

TEST(ErrorHints, PlainErrorsHaveNone) {
  const std::vector<uint8_t> junk = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12};
  const auto engine = Engine::create(std::span<const uint8_t>(junk));
  ASSERT_FALSE(engine.ok());
  EXPECT_EQ(engine.error().hint, ErrorHint::kNone);
}

TEST(ErrorHints, VolumeTooLargeSuggestsOnTheFly) {
  VKFLOW_REQUIRE_GOLDEN();
  const auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  // 640x640 -> an 80x80 grid: a 156 MiB level-0 volume, over lavapipe's 128 MiB binding.
  if (engine->device().max_storage_buffer_bytes >= (160ull << 20))
    GTEST_SKIP() << "this device binds the whole volume";
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok()) << session.error().message;
  const std::vector<uint8_t> image(640 * 640 * 3);
  EstimateOptions options;
  options.correlation = CorrelationMode::kVolume;
  const auto r = (*session)->estimate({image.data(), 640, 640}, {image.data(), 640, 640}, options);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kTooLarge) << r.error().message;
  EXPECT_EQ(r.error().hint, ErrorHint::kUseOnTheFlyCorrelation) << r.error().message;
  // The library names no front end's options.
  EXPECT_EQ(r.error().message.find("--"), std::string::npos) << r.error().message;
}

TEST(MinimumImageSide, IsTheLibrarysLimit) {
  VKFLOW_REQUIRE_GOLDEN();
  const auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok()) << session.error().message;
  const int side = kMinImageSide;
  const std::vector<uint8_t> image(size_t(side) * side * 3);
  const auto narrow =
      (*session)->estimate({image.data(), side - 1, side}, {image.data(), side - 1, side});
  ASSERT_FALSE(narrow.ok());
  EXPECT_EQ(narrow.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(narrow.error().message.find(std::to_string(side)), std::string::npos)
      << narrow.error().message;
  EstimateOptions quick;
  quick.iterations = 1;
  const auto square =
      (*session)->estimate({image.data(), side, side}, {image.data(), side, side}, quick);
  EXPECT_TRUE(square.ok()) << square.error().message;
}

}  // namespace
}  // namespace vkflow::api_test
