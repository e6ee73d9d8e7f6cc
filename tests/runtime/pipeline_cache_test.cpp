// The pipeline cache file: written with this device's header, read back by the next context,
// and a truncated, foreign or unreadable file dropped (and replaced) rather than handed to the
// driver.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <vector>

#include "runtime/context.hpp"
#include "runtime/pipeline.hpp"
#include "runtime/sequence.hpp"
#include "runtime/transfer.hpp"
#include "vkflow_spirv.hpp"

namespace vkflow::rt {
namespace {

namespace fs = std::filesystem;

class PipelineCacheFile : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("vkflow_pipeline_cache_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::shared_ptr<Context> context() {
    ContextOptions options;
    options.pipeline_cache_dir = dir_;
    auto ctx = Context::create(options);
    if (!ctx.ok()) ADD_FAILURE() << ctx.error().message;
    return ctx.ok() ? *ctx : nullptr;
  }

  // Fills a buffer with the noop kernel: the pipeline works whatever the file held.
  static void fill_and_check(Context& ctx) {
    constexpr uint32_t kCount = 100;
    Buffer buffer = ctx.allocator().create(kCount * 4, MemoryKind::kDevice, "fill");
    const Pipeline& p = ctx.pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {64, 1, 1}, {}});
    struct {
      uint32_t count;
      float value;
    } push{kCount, 2.25f};
    Sequence seq(ctx);
    seq.begin();
    seq.dispatch(p, {out(buffer)}, Sequence::bytes_of(push), {(kCount + 63) / 64, 1, 1});
    seq.end();
    seq.submit_and_wait();
    for (float v : download_floats(ctx, buffer, kCount)) ASSERT_EQ(v, 2.25f);
  }

  static std::vector<uint8_t> read(const fs::path& file) {
    std::ifstream in(file, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), {}};
  }
  static void write(const fs::path& file, const std::vector<uint8_t>& bytes) {
    fs::create_directories(file.parent_path());
    std::ofstream(file, std::ios::binary)
        .write(reinterpret_cast<const char*>(bytes.data()),
               static_cast<std::streamsize>(bytes.size()));
  }

  fs::path dir_;
};

TEST_F(PipelineCacheFile, IsWrittenWithThisDevicesHeaderAndLoadedByTheNextContext) {
  fs::path file;
  {
    auto ctx = context();
    ASSERT_TRUE(ctx);
    file = ctx->pipelines().file();
    EXPECT_EQ(file, pipeline_cache_file(dir_, ctx->info()));
    EXPECT_EQ(ctx->pipelines().load_note(), "no file yet");
    fill_and_check(*ctx);
    auto saved = ctx->pipelines().save();
    ASSERT_TRUE(saved.ok()) << saved.error().message;
    EXPECT_GE(*saved, 32u);  // at least VkPipelineCacheHeaderVersionOne
    auto again = ctx->pipelines().save();
    ASSERT_TRUE(again.ok());
    EXPECT_EQ(*again, 0u) << "nothing new to write";
    EXPECT_EQ(pipeline_cache_mismatch(read(file), ctx->info()), "");
  }
  auto next = context();
  ASSERT_TRUE(next);
  EXPECT_EQ(next->pipelines().load_note().rfind("loaded ", 0), 0u) << next->pipelines().load_note();
  fill_and_check(*next);
}

TEST_F(PipelineCacheFile, AForeignOrBrokenFileIsIgnoredAndReplaced) {
  std::vector<uint8_t> good;
  fs::path file;
  {
    auto ctx = context();
    ASSERT_TRUE(ctx);
    fill_and_check(*ctx);
    file = ctx->pipelines().file();
  }
  good = read(file);
  ASSERT_GE(good.size(), 32u);
  auto patched = [&](size_t at, uint32_t value) {
    auto bytes = good;
    std::memcpy(bytes.data() + at, &value, sizeof value);
    return bytes;
  };
  auto other_uuid = good;
  other_uuid[16] ^= 0xff;
  const struct {
    const char* what;
    std::vector<uint8_t> bytes;
    const char* reason;
  } cases[] = {
      {"truncated", {good.begin(), good.begin() + 10}, "shorter than a pipeline cache header"},
      {"empty", {}, "shorter than a pipeline cache header"},
      {"header size past the end", patched(0, 1u << 30), "does not fit"},
      {"header version", patched(4, 7), "header version 7"},
      {"vendor", patched(8, good[8] ^ 0x55u), "another device"},
      {"pipeline cache UUID", other_uuid, "another driver build"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.what);
    write(file, c.bytes);
    {
      auto ctx = context();
      ASSERT_TRUE(ctx);
      EXPECT_NE(ctx->pipelines().load_note().find(c.reason), std::string::npos)
          << ctx->pipelines().load_note();
      fill_and_check(*ctx);
    }
    EXPECT_EQ(pipeline_cache_mismatch(read(file), context()->info()), "") << "replaced";
  }

  fs::remove(file);
  fs::create_directories(file);  // a folder where the file should be
  auto ctx = context();
  ASSERT_TRUE(ctx);
  EXPECT_NE(ctx->pipelines().load_note().find("not a regular file"), std::string::npos);
  fill_and_check(*ctx);
  auto saved = ctx->pipelines().save();
  ASSERT_FALSE(saved.ok());
  EXPECT_EQ(saved.error().code, ErrorCode::kIo);
  EXPECT_NE(saved.error().message.find(file.string()), std::string::npos) << saved.error().message;
}

TEST_F(PipelineCacheFile, AFolderThatCannotBeMadeIsAnErrorFromSave) {
  write(dir_ / "plain_file", {1, 2, 3});
  ContextOptions options;
  options.pipeline_cache_dir = dir_ / "plain_file" / "cache";
  auto ctx = Context::create(options);
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  fill_and_check(**ctx);
  auto saved = (*ctx)->pipelines().save();
  ASSERT_FALSE(saved.ok());
  EXPECT_EQ(saved.error().code, ErrorCode::kIo);
  EXPECT_NE(saved.error().message.find("plain_file"), std::string::npos) << saved.error().message;
  // The context's destructor saves again and must not throw.
}

TEST_F(PipelineCacheFile, NothingPersistsWhenTurnedOffByTheEnvironment) {
  setenv("VKFLOW_PIPELINE_CACHE", "0", 1);
  {
    auto ctx = context();
    unsetenv("VKFLOW_PIPELINE_CACHE");
    ASSERT_TRUE(ctx);
    EXPECT_TRUE(ctx->pipelines().file().empty());
    fill_and_check(*ctx);
    auto saved = ctx->pipelines().save();
    ASSERT_TRUE(saved.ok());
    EXPECT_EQ(*saved, 0u);
  }
  EXPECT_FALSE(fs::exists(dir_));
}

TEST(PipelineCacheFileName, NamesTheDeviceAndTheDriverBuild) {
  DeviceInfo a;
  a.vendor_id = 0x10de;
  a.device_id = 0x2330;
  a.pipeline_cache_uuid[0] = 0xab;
  DeviceInfo b = a;
  b.pipeline_cache_uuid[15] = 0x01;
  const fs::path name = pipeline_cache_file("dir", a);
  EXPECT_EQ(name.parent_path(), fs::path("dir"));
  EXPECT_EQ(name.filename().string(), "pipelines-10de-2330-ab000000000000000000000000000000.bin");
  EXPECT_NE(name, pipeline_cache_file("dir", b));
}

TEST(PipelineCacheFileName, DefaultFolderFollowsTheEnvironment) {
  auto saved = [](const char* name) {
    const char* v = std::getenv(name);
    return v ? std::optional<std::string>(v) : std::nullopt;
  };
  const auto home = saved("HOME"), xdg = saved("XDG_CACHE_HOME"),
             dir = saved("VKFLOW_PIPELINE_CACHE_DIR");
  setenv("VKFLOW_PIPELINE_CACHE_DIR", "/cache/here", 1);
  EXPECT_EQ(default_pipeline_cache_dir(), fs::path("/cache/here"));
  unsetenv("VKFLOW_PIPELINE_CACHE_DIR");
  setenv("XDG_CACHE_HOME", "/xdg", 1);
  EXPECT_EQ(default_pipeline_cache_dir(), fs::path("/xdg/vkflow"));
  unsetenv("XDG_CACHE_HOME");
  setenv("HOME", "/home/someone", 1);
  EXPECT_EQ(default_pipeline_cache_dir(), fs::path("/home/someone/.cache/vkflow"));
  unsetenv("HOME");
  EXPECT_TRUE(default_pipeline_cache_dir().empty());
  if (home) setenv("HOME", home->c_str(), 1);
  if (xdg) setenv("XDG_CACHE_HOME", xdg->c_str(), 1);
  if (dir) setenv("VKFLOW_PIPELINE_CACHE_DIR", dir->c_str(), 1);
}

}  // namespace
}  // namespace vkflow::rt
