// The default model's lookup ($VKFLOW_WEIGHTS first) and errors that carry a hint.
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "api/default_weights.hpp"
#include "api_fixtures.hpp"

namespace vkflow::api_test {
namespace {

// Sets (or, given nullopt, unsets) VKFLOW_WEIGHTS for one test and restores what the process
// had.
class ScopedWeightsVariable {
 public:
  explicit ScopedWeightsVariable(const std::optional<std::string>& value) {
    if (const char* old = std::getenv(kName)) previous_ = old;
    if (value)
      setenv(kName, value->c_str(), 1);
    else
      unsetenv(kName);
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

// The lookup itself, with candidates this test controls: a fresh folder per test.
class DefaultWeightsSearch : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = testing::binary_dir() / "test_outputs" / info->test_suite_name() / info->name();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  fs::path file(const std::string& name) const {
    std::ofstream(dir_ / name) << "weights\n";
    return dir_ / name;
  }
  fs::path dir_;
};

TEST_F(DefaultWeightsSearch, FirstCandidateThatIsAFileWins) {
  const fs::path absent = dir_ / "absent.safetensors";
  const fs::path second = file("second.safetensors");
  const fs::path third = file("third.safetensors");
  for (const char* unset : {static_cast<const char*>(nullptr), ""}) {
    const auto found = api::find_default_weights(unset, {absent, dir_, second, third});
    ASSERT_TRUE(found.ok()) << found.error().message;
    EXPECT_EQ(*found, second);  // a missing path and a folder are passed over
  }
}

TEST_F(DefaultWeightsSearch, NoneFoundNamesEveryPlaceLookedAt) {
  const fs::path first = dir_ / "installed" / "default.safetensors";
  const fs::path second = dir_ / "source" / "default.safetensors";
  const auto found = api::find_default_weights(nullptr, {first, second});
  ASSERT_FALSE(found.ok());
  EXPECT_EQ(found.error().code, ErrorCode::kIo);
  EXPECT_EQ(found.error().hint, ErrorHint::kPassWeights);
  const std::string& message = found.error().message;
  EXPECT_NE(message.find("no default model found"), std::string::npos) << message;
  EXPECT_NE(message.find("VKFLOW_WEIGHTS is unset"), std::string::npos) << message;
  EXPECT_NE(message.find(first.string()), std::string::npos) << message;
  EXPECT_NE(message.find(second.string()), std::string::npos) << message;

  const auto nowhere = api::find_default_weights(nullptr, {});
  ASSERT_FALSE(nowhere.ok());
  EXPECT_EQ(nowhere.error().hint, ErrorHint::kPassWeights);
  EXPECT_NE(nowhere.error().message.find("knows no installed or source-tree copy"),
            std::string::npos)
      << nowhere.error().message;
}

TEST_F(DefaultWeightsSearch, VariableOverridesEveryCandidateAndNeverFallsBack) {
  const fs::path candidate = file("candidate.safetensors");
  const fs::path chosen = file("chosen.safetensors");
  const auto found = api::find_default_weights(chosen.c_str(), {candidate});
  ASSERT_TRUE(found.ok()) << found.error().message;
  EXPECT_EQ(*found, chosen);

  const fs::path absent = dir_ / "absent.safetensors";
  const auto wrong = api::find_default_weights(absent.c_str(), {candidate});
  ASSERT_FALSE(wrong.ok()) << "fell back to " << *wrong;
  EXPECT_EQ(wrong.error().hint, ErrorHint::kPassWeights);
  EXPECT_NE(wrong.error().message.find(absent.string()), std::string::npos)
      << wrong.error().message;
  // A folder is not a model either.
  EXPECT_FALSE(api::find_default_weights(dir_.c_str(), {candidate}).ok());
}

// The built-in candidates: share/vkflow beside the binary comes before the configured install
// path and the source tree. This test binary links the static library, so "beside the binary"
// is <this executable>/../../share/vkflow; a link to the source tree's model there is found.
TEST_F(DefaultWeightsSearch, ShareFolderBesideTheBinaryComesFirst) {
  const fs::path source_model = testing::source_dir() / "weights" / "default.safetensors";
  ASSERT_TRUE(fs::is_regular_file(source_model)) << source_model << " is tracked";
  const fs::path share = fs::canonical("/proc/self/exe").parent_path().parent_path() / "share";
  const fs::path beside = share / "vkflow" / "default.safetensors";
  ASSERT_FALSE(fs::exists(share)) << share << " is left from elsewhere";
  fs::create_directories(beside.parent_path());
  // Removed however the test ends; the link has the source model's content, so another test
  // that runs meanwhile loads the same model either way.
  struct RemoveShare {
    fs::path path;
    ~RemoveShare() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  } remove_share{share};
  fs::create_symlink(source_model, beside);

  const ScopedWeightsVariable unset(std::nullopt);
  const auto found = Engine::default_weights_path();
  ASSERT_TRUE(found.ok()) << found.error().message;
  EXPECT_EQ(*found, beside);
  // Without it the lookup goes on to a later candidate: an installed copy or the source tree's.
  fs::remove_all(share);
  const auto later = Engine::default_weights_path();
  ASSERT_TRUE(later.ok()) << later.error().message;
  EXPECT_NE(*later, beside);
  EXPECT_TRUE(fs::is_regular_file(*later)) << *later;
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
  // 2048x2048 -> a 256x256 grid: a 16 GiB level-0 volume of 2^32 values, past every device's
  // storage binding (maxStorageBufferRange is 32-bit) and texel buffer limit.
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok()) << session.error().message;
  const std::vector<uint8_t> image(2048 * 2048 * 3);
  EstimateOptions options;
  options.correlation = CorrelationMode::kVolume;
  const auto r =
      (*session)->estimate({image.data(), 2048, 2048}, {image.data(), 2048, 2048}, options);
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
