// Engine::warmup: after it, real frames of that size and those options create no pipeline
// (so nothing is left to compile), and it writes the pipeline cache file once.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <random>

#include "api_fixtures.hpp"

namespace vkflow::api_test {
namespace {

class Warmup : public ::testing::Test {
 protected:
  void SetUp() override {
    cache_dir_ = fs::temp_directory_path() /
                 ("vkflow_warmup_" + std::to_string(::getpid()) + "_" +
                  ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(cache_dir_);
  }
  void TearDown() override { fs::remove_all(cache_dir_); }

  std::shared_ptr<Engine> engine(bool persist = true) {
    EngineOptions options;
    options.pipeline_cache_dir = cache_dir_;
    options.persist_pipelines = persist;
    auto e = Engine::create(weights_path("raft_small"), options);
    if (!e.ok()) ADD_FAILURE() << e.error().message;
    return e.ok() ? *e : nullptr;
  }

  static std::vector<uint8_t> noise(int w, int h, uint32_t seed) {
    std::vector<uint8_t> rgb(size_t(w) * h * 3);
    std::mt19937 rng(seed);
    for (auto& v : rgb) v = static_cast<uint8_t>(rng() & 0xff);
    return rgb;
  }

  fs::path cache_dir_;
};

TEST_F(Warmup, RealFramesAfterItCreateNoPipeline) {
  VKFLOW_REQUIRE_GOLDEN();
  constexpr int kWidth = 160, kHeight = 128;
  const auto a = noise(kWidth, kHeight, 1), b = noise(kWidth, kHeight, 2);
  const ImageView first{a.data(), kWidth, kHeight, 0, PixelFormat::kRgb8};
  const ImageView second{b.data(), kWidth, kHeight, 0, PixelFormat::kRgb8};
  // The warm start's own pipelines do not depend on the correlation mode: two cases cover all.
  for (auto [corr, warm_start] :
       {std::pair{CorrelationMode::kVolume, false}, std::pair{CorrelationMode::kOnTheFly, true}}) {
    SCOPED_TRACE(std::string(to_string(corr)) + (warm_start ? ", warm start" : ""));
    auto e = engine();
    ASSERT_TRUE(e);
    EstimateOptions options;
    options.iterations = 2;
    options.correlation = corr;
    options.warm_start = warm_start;
    auto warm = e->warmup(kWidth, kHeight, options);
    ASSERT_TRUE(warm.ok()) << warm.error().message;
    EXPECT_GT(warm->pipelines, 5u);
    EXPECT_GT(warm->milliseconds, 0.0);

    auto session = e->create_session();
    ASSERT_TRUE(session.ok());
    for (int frame = 0; frame < 3; ++frame) {
      auto flow = (*session)->estimate(first, second, options);
      ASSERT_TRUE(flow.ok()) << flow.error().message;
    }
    auto again = e->warmup(kWidth, kHeight, options);
    ASSERT_TRUE(again.ok()) << again.error().message;
    EXPECT_EQ(again->pipelines, warm->pipelines) << "a real frame needed a pipeline the warm-up "
                                                    "did not make";
    EXPECT_EQ(again->pipeline_cache_bytes, 0u) << "nothing new to write";
  }
}

TEST_F(Warmup, WritesThePipelineCacheFileUnlessTurnedOff) {
  VKFLOW_REQUIRE_GOLDEN();
  EstimateOptions options;
  options.iterations = 1;
  {
    auto e = engine();
    ASSERT_TRUE(e);
    auto report = e->warmup(128, 128, options);
    ASSERT_TRUE(report.ok()) << report.error().message;
    EXPECT_EQ(report->pipeline_cache_file.parent_path(), cache_dir_);
    EXPECT_TRUE(fs::is_regular_file(report->pipeline_cache_file));
    EXPECT_GE(report->pipeline_cache_bytes, 32u);  // at least the header
    EXPECT_EQ(fs::file_size(report->pipeline_cache_file), report->pipeline_cache_bytes);
  }
  fs::remove_all(cache_dir_);
  auto e = engine(/*persist=*/false);
  ASSERT_TRUE(e);
  auto report = e->warmup(128, 128, options);
  ASSERT_TRUE(report.ok()) << report.error().message;
  EXPECT_TRUE(report->pipeline_cache_file.empty());
  EXPECT_EQ(report->pipeline_cache_bytes, 0u);
  EXPECT_FALSE(fs::exists(cache_dir_));
}

TEST_F(Warmup, RefusesSizesThatAreNotPictures) {
  VKFLOW_REQUIRE_GOLDEN();
  auto e = engine();
  ASSERT_TRUE(e);
  for (auto [w, h] : {std::pair{0, 128}, std::pair{128, -1}}) {
    auto report = e->warmup(w, h);
    ASSERT_FALSE(report.ok());
    EXPECT_EQ(report.error().code, ErrorCode::kInvalidArgument);
  }
  auto tiny = e->warmup(16, 16);  // below the engine's minimum: the estimate's own error
  ASSERT_FALSE(tiny.ok());
  EXPECT_EQ(tiny.error().code, ErrorCode::kInvalidArgument) << tiny.error().message;
}

}  // namespace
}  // namespace vkflow::api_test
