// `vkflow warmup`: compiles for a size, names the cache file it wrote (or says nothing is kept),
// and refuses a bad size before any work.
#include <gtest/gtest.h>

#include <filesystem>
#include <regex>
#include <string>

#include "tool_runner.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class WarmupCli : public testing::ToolTest {
 protected:
  testing::ToolResult warmup(const std::string& env, const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args{"warmup", "--weights", testing::small_golden_weights().string(),
                                  "--size", "128x128",   "--iters",
                                  "1"};
    args.insert(args.end(), extra.begin(), extra.end());
    return run(args, env);
  }
};

TEST_F(WarmupCli, CompilesAndNamesTheCacheFile) {
  const fs::path cache = path("cache");
  const auto r = warmup("env VKFLOW_PIPELINE_CACHE_DIR=" + cache.string());
  ASSERT_EQ(r.status, 0) << r.err;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex(R"(compiled (\d+) pipelines for 128x128)")))
      << r.out;
  EXPECT_GT(std::stoi(m[1]), 5);
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex(R"(pipeline cache: (\S+) \((\d+) bytes)")))
      << r.out;
  const fs::path file = m[1].str();
  EXPECT_EQ(file.parent_path(), cache);
  ASSERT_TRUE(fs::is_regular_file(file));
  EXPECT_EQ(fs::file_size(file), std::stoull(m[2]));
}

// Mesa's CPU driver (lavapipe) writes one disk-cache entry per compiled shader variant. One
// entry per pipeline shows that no pipeline compiled twice for the buffers it was given, which
// a cold first run would pay for and a warm cache would miss on. Other drivers keep no such
// folder: the test then has nothing to count.
TEST_F(WarmupCli, CompilesEachPipelineOnceOnACpuDevice) {
  const fs::path mesa_cache = path("mesa");
  const auto r = warmup("env VKFLOW_PIPELINE_CACHE=0 MESA_SHADER_CACHE_DIR=" + mesa_cache.string());
  ASSERT_EQ(r.status, 0) << r.err;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(r.out, m, std::regex(R"(compiled (\d+) pipelines)"))) << r.out;
  const fs::path entries_dir = mesa_cache / "mesa_shader_cache";
  if (!fs::is_directory(entries_dir)) GTEST_SKIP() << "no Mesa multi-file shader cache here";
  size_t entries = 0;
  for (const auto& entry : fs::recursive_directory_iterator(entries_dir))
    if (entry.is_regular_file() && entry.path().parent_path() != entries_dir) ++entries;
  EXPECT_EQ(entries, std::stoul(m[1])) << r.out;
}

TEST_F(WarmupCli, KeepsNothingWhenTurnedOff) {
  const fs::path cache = path("cache");
  const auto r = warmup("env VKFLOW_PIPELINE_CACHE=0 VKFLOW_PIPELINE_CACHE_DIR=" + cache.string(),
                        {"--corr", "onthefly"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("onthefly correlation, 1 iterations)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("pipeline cache: not kept"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(cache));
}

TEST_F(WarmupCli, RefusesABadSizeFirst) {
  const auto r = run({"warmup", "--size", "64x0", "--weights", "no_such_weights.safetensors"});
  expect_failure(r, 2, {"--size"});
  EXPECT_EQ(r.err.find("no_such_weights"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace vkflow
