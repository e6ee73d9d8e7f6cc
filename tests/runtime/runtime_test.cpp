#include <gtest/gtest.h>

#include <cstdlib>
#include <string>
#include <vector>

#include "runtime/context.hpp"
#include "runtime/sequence.hpp"
#include "runtime/transfer.hpp"
#include "support/vulkan_fixture.hpp"
#include "vkflow_spirv.hpp"

namespace vkflow::rt {
namespace {

using testing::VulkanTest;

class RuntimeTest : public VulkanTest {};

TEST_F(RuntimeTest, ReportsTheChosenDevice) {
  const auto& info = ctx().info();
  EXPECT_FALSE(info.name.empty());
  EXPECT_EQ(info.uuid.size(), 32u);
  EXPECT_GT(info.max_storage_buffer_range, 0u);
  EXPECT_GT(info.max_workgroup_invocations, 0u);
  std::cout << info.describe() << (info.is_cpu ? " [CPU]" : "") << "\n";
}

TEST_F(RuntimeTest, FillKernelWritesEveryElement) {
  constexpr uint32_t kCount = 1000;  // not a multiple of the workgroup size
  Buffer out_buf = ctx().allocator().create(kCount * 4, MemoryKind::kDevice, "fill");
  const Pipeline& p = ctx().pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {64, 1, 1}, {}});
  struct {
    uint32_t count;
    float value;
  } push{kCount, 3.5f};
  Sequence seq(ctx());
  seq.begin();
  seq.begin_label("fill");
  seq.dispatch(p, {out(out_buf)}, Sequence::bytes_of(push), {(kCount + 63) / 64, 1, 1});
  seq.end_label();
  seq.end();
  seq.submit_and_wait();
  auto v = download_floats(ctx(), out_buf, kCount);
  for (uint32_t i = 0; i < kCount; ++i) ASSERT_EQ(v[i], 3.5f) << i;
  auto t = seq.timings();
  ASSERT_EQ(t.size(), 1u);
  EXPECT_EQ(t[0].label, "fill");
  EXPECT_GE(t[0].milliseconds, 0.0);
}

// An op scope is a timestamp scope with its FLOPs in a profiled recording, and nothing in
// another; the dispatch scopes nest inside it.
TEST_F(RuntimeTest, OpScopesCarryTheirFlopsWhenProfiling) {
  Buffer out_buf = ctx().allocator().create(64 * 4, MemoryKind::kDevice, "fill");
  const Pipeline& p = ctx().pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {64, 1, 1}, {}});
  struct {
    uint32_t count;
    float value;
  } push{64, 1.f};
  for (const bool profile : {false, true}) {
    Sequence seq(ctx());
    seq.begin(profile);
    seq.begin_label("stage");
    seq.begin_op("fill", 1234.0);
    seq.dispatch(p, {out(out_buf)}, Sequence::bytes_of(push), {1, 1, 1});
    seq.end_op();
    seq.end_label();
    seq.end();
    seq.submit_and_wait();
    const auto t = seq.timings();
    std::vector<std::string> labels;
    for (const auto& s : t) labels.push_back(s.label);
    if (!profile) {
      EXPECT_EQ(labels, std::vector<std::string>{"stage"});
      continue;
    }
    ASSERT_EQ(labels, (std::vector<std::string>{"stage", "op fill", "dispatch noop"}));
    EXPECT_EQ(t[0].flops, 0.0);
    EXPECT_EQ(t[1].flops, 1234.0);
    EXPECT_EQ(t[2].flops, 0.0);
    EXPECT_GE(t[0].milliseconds, t[1].milliseconds);
  }
}

// Past the query pool's capacity scopes go untimed, and each end_label still closes its own
// scope: the enclosing one keeps its end after the work recorded at its end.
TEST_F(RuntimeTest, UntimedScopesPastThePoolLeaveTheEnclosingScopeWhole) {
  constexpr uint32_t kInvocations = 16 * 1024;
  Buffer sink = ctx().allocator().create(kInvocations * 16, MemoryKind::kDevice, "sink");
  const Pipeline& p =
      ctx().pipelines().get({"fma_peak", shaders::spirv_fma_peak(), 1, 8, {64, 1, 1}, {}});
  struct {
    uint32_t iterations;
    float seed;
  } push{4096, 0.5f};
  auto heavy = [&](Sequence& seq) {
    seq.dispatch(p, {out(sink)}, Sequence::bytes_of(push), {kInvocations / 64, 1, 1});
  };
  Sequence alone(ctx());
  alone.begin();
  alone.begin_label("heavy");
  heavy(alone);
  alone.end_label();
  alone.end();
  alone.submit_and_wait();  // compiles
  alone.submit_and_wait();
  const double heavy_ms = alone.timings().at(0).milliseconds;

  Sequence seq(ctx());
  seq.begin();
  seq.begin_label("outer");
  for (int i = 0; i < 400; ++i) {  // more scopes than an unprofiled pool times
    seq.begin_label("inner");
    seq.end_label();
  }
  heavy(seq);
  seq.end_label();
  seq.end();
  seq.submit_and_wait();
  const auto t = seq.timings();
  ASSERT_FALSE(t.empty());
  EXPECT_EQ(t[0].label, "outer");
  EXPECT_LT(t.size(), 401u);
  EXPECT_GT(t[0].milliseconds, 0.5 * heavy_ms) << "the outer scope ended before its work";
}

TEST_F(RuntimeTest, PipelinesAreCachedBySpecialisation) {
  const size_t before = ctx().pipelines().size();
  const Pipeline& a = ctx().pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {32, 1, 1}, {}});
  const Pipeline& b = ctx().pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {32, 1, 1}, {}});
  const Pipeline& c = ctx().pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {16, 1, 1}, {}});
  EXPECT_EQ(&a, &b);
  EXPECT_NE(&a, &c);
  EXPECT_EQ(ctx().pipelines().size(), before + 2);
}

TEST_F(RuntimeTest, AllocatorReusesFreedMemory) {
  const auto before = ctx().allocator().stats();
  for (int frame = 0; frame < 5; ++frame) {
    Buffer a = ctx().allocator().create(1 << 20, MemoryKind::kDevice, "a");
    Buffer b = ctx().allocator().create(3 << 20, MemoryKind::kDevice, "b");
  }
  const auto after = ctx().allocator().stats();
  // At most one new block for all ten buffers: freed ranges are handed out again.
  EXPECT_LE(after.device_memory_allocations - before.device_memory_allocations, 1u);
  EXPECT_EQ(after.buffers_created - before.buffers_created, 10u);
  EXPECT_EQ(after.live_bytes, before.live_bytes);
}

// Every size lands on the same side of llvmpipe's variant lines, close above the request.
TEST(VariantStableBytes, PadsEverySizeToOneVariant) {
  std::vector<uint64_t> sizes;
  for (uint64_t b = 0; b <= 70000; b += 4) sizes.push_back(b);
  for (int bit = 4; bit < 40; ++bit) {
    const uint64_t p = uint64_t{1} << bit;
    sizes.insert(sizes.end(), {p - 16, p, p + 16, 255 * p, 256 * p});
  }
  for (const uint64_t bytes : sizes) {
    const uint64_t padded = variant_stable_bytes(bytes);
    ASSERT_GE(padded, bytes);
    EXPECT_LE(padded - bytes, 287u) << bytes;
    EXPECT_EQ(padded % 16, 0u) << bytes;
    EXPECT_NE(padded & (padded - 1), 0u) << bytes << " padded to a power of two";
    EXPECT_NE((padded >> 8) & 0xffu, 0u) << bytes << " padded to " << padded;
  }
}

// The padding never pushes a buffer that fits one storage binding past it.
TEST_F(RuntimeTest, ABufferOfTheWholeBindingRangeStillFits) {
  const uint64_t limit = ctx().info().max_storage_buffer_range;
  auto r = capture([&] { return ctx().allocator().create(limit, MemoryKind::kDevice, "whole"); });
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r.value().size(), limit);
}

TEST_F(RuntimeTest, RefusesABindingLargerThanTheDeviceAllows) {
  const uint64_t too_big = ctx().info().max_storage_buffer_range + 16;
  auto r = capture([&] { return ctx().allocator().create(too_big, MemoryKind::kDevice, "huge"); });
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kTooLarge);
  EXPECT_NE(r.error().message.find("huge"), std::string::npos);
  EXPECT_NE(r.error().message.find("maxStorageBufferRange"), std::string::npos);
}

TEST_F(RuntimeTest, StagingPathRoundTrips) {
  ContextOptions opts;
  opts.force_staging = true;
  auto staged = Context::create(opts);
  ASSERT_TRUE(staged.ok()) << staged.error().message;
  std::vector<float> values(777);
  for (size_t i = 0; i < values.size(); ++i) values[i] = static_cast<float>(i) * 0.5f;
  Buffer b = upload_floats(**staged, values, "staged");
  EXPECT_EQ(b.mapped(), nullptr);
  EXPECT_EQ(download_floats(**staged, b, values.size()), values);
}

TEST(RuntimeErrors, BudgetExhaustionIsOutOfDeviceMemory) {
  ContextOptions opts;
  opts.device_memory_budget = 8 << 20;
  auto ctx = Context::create(opts);
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  Buffer fits = (*ctx)->allocator().create(4 << 20, MemoryKind::kDevice, "fits");
  auto r = capture([&] { return (*ctx)->allocator().create(6 << 20, MemoryKind::kDevice, "big"); });
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kOutOfDeviceMemory);
  EXPECT_NE(r.error().message.find("budget"), std::string::npos);
}

TEST(RuntimeErrors, NoDriverIsAClearError) {
  // The loader reads VK_ICD_FILENAMES when an instance is created.
  const char* old = std::getenv("VK_ICD_FILENAMES");
  std::string saved = old ? old : "";
  setenv("VK_ICD_FILENAMES", "/nonexistent/icd.json", 1);
  auto r = Context::create();
  if (old)
    setenv("VK_ICD_FILENAMES", saved.c_str(), 1);
  else
    unsetenv("VK_ICD_FILENAMES");
  ASSERT_FALSE(r.ok());
  EXPECT_TRUE(r.error().code == ErrorCode::kNoVulkan || r.error().code == ErrorCode::kNoDevice)
      << to_string(r.error().code);
  EXPECT_FALSE(r.error().message.empty());
  std::cout << "message: " << r.error().message << "\n";
}

TEST(RuntimeErrors, UnknownDeviceIndexAndUuidAreRejected) {
  ContextOptions opts;
  opts.device = "57";
  auto r = Context::create(opts);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kNoDevice);
  opts.device = "00112233-4455-6677-8899-aabbccddeeff";
  r = Context::create(opts);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kNoDevice);
  EXPECT_NE(r.error().message.find("available"), std::string::npos);
}

TEST(RuntimeErrors, DeviceCanBeChosenByUuidAndEnvironment) {
  auto devices = enumerate_devices();
  ASSERT_TRUE(devices.ok()) << devices.error().message;
  ASSERT_FALSE(devices->empty());
  ContextOptions opts;
  opts.device = devices->back().uuid;
  auto by_uuid = Context::create(opts);
  ASSERT_TRUE(by_uuid.ok()) << by_uuid.error().message;
  EXPECT_EQ((*by_uuid)->info().uuid, devices->back().uuid);

  setenv("VKFLOW_DEVICE", "99", 1);
  auto by_env = Context::create();
  unsetenv("VKFLOW_DEVICE");
  ASSERT_FALSE(by_env.ok());
  EXPECT_EQ(by_env.error().code, ErrorCode::kNoDevice);
}

TEST(RuntimeErrors, VkResultsMapToActionableCodes) {
  EXPECT_EQ(error_code_for(VK_ERROR_DEVICE_LOST), ErrorCode::kDeviceLost);
  EXPECT_EQ(error_code_for(VK_ERROR_OUT_OF_DEVICE_MEMORY), ErrorCode::kOutOfDeviceMemory);
  EXPECT_EQ(error_code_for(VK_ERROR_INCOMPATIBLE_DRIVER), ErrorCode::kNoVulkan);
  auto r = capture([] { vk_check(VK_ERROR_DEVICE_LOST, "vkQueueSubmit"); });
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, ErrorCode::kDeviceLost);
  EXPECT_NE(r.error().message.find("VK_ERROR_DEVICE_LOST"), std::string::npos);
}

TEST(RuntimeErrors, FenceTimeoutFromOptionsAndEnvironment) {
  ContextOptions opts;
  opts.fence_timeout_ms = 1234;
  auto ctx = Context::create(opts);
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  EXPECT_EQ((*ctx)->fence_timeout_ms(), 1234u);
  auto by_default = Context::create();
  ASSERT_TRUE(by_default.ok());
  EXPECT_EQ((*by_default)->fence_timeout_ms(), kDefaultFenceTimeoutMs);
  setenv("VKFLOW_FENCE_TIMEOUT_MS", "250", 1);
  auto by_env = Context::create(opts);
  setenv("VKFLOW_FENCE_TIMEOUT_MS", "soon", 1);
  auto bad = Context::create(opts);
  unsetenv("VKFLOW_FENCE_TIMEOUT_MS");
  ASSERT_TRUE(by_env.ok()) << by_env.error().message;
  EXPECT_EQ((*by_env)->fence_timeout_ms(), 250u);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code, ErrorCode::kInvalidArgument);
  EXPECT_NE(bad.error().message.find("VKFLOW_FENCE_TIMEOUT_MS"), std::string::npos);
}

TEST_F(RuntimeTest, InjectedFenceTimeoutIsKTimeoutAndTheContextRecovers) {
  ContextOptions opts;
  opts.fault_injection.time_out_fence_wait = 1;
  auto ctx = Context::create(opts);
  ASSERT_TRUE(ctx.ok()) << ctx.error().message;
  Context& c = **ctx;
  constexpr uint32_t kCount = 1 << 16;
  Buffer b = c.allocator().create(kCount * 4, MemoryKind::kDevice, "b");
  const Pipeline& p = c.pipelines().get({"noop", shaders::spirv_noop(), 1, 8, {64, 1, 1}, {}});
  struct {
    uint32_t count;
    float value;
  } push{kCount, 2.5f};
  Sequence seq(c);
  Status first = capture([&] {
    seq.begin();
    seq.dispatch(p, {out(b)}, Sequence::bytes_of(push), {kCount / 64, 1, 1});
    seq.end();
    seq.submit_and_wait();
  });
  ASSERT_FALSE(first.ok());
  EXPECT_EQ(first.error().code, ErrorCode::kTimeout);
  EXPECT_STREQ(to_string(ErrorCode::kTimeout), "timeout");
  c.settle();
  EXPECT_FALSE(c.has_unfinished_work());
  Status second = capture([&] { seq.submit_and_wait(); });  // the 2nd wait is not injected
  EXPECT_TRUE(second.ok()) << second.error().message;
  auto v = download_floats(c, b, kCount);
  EXPECT_EQ(v.front(), 2.5f);
  EXPECT_EQ(v.back(), 2.5f);
}

}  // namespace
}  // namespace vkflow::rt
