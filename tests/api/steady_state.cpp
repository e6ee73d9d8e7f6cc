// The steady-state check runs in its own executable: it replaces the global operator new to
// count this thread's host allocations, and runs without the validation layer, which
// allocates inside every vkQueueSubmit.
#include <gtest/gtest.h>

#include <cstdlib>
#include <new>

#include "api_fixtures.hpp"

namespace {
thread_local uint64_t allocations_on_this_thread = 0;
}

// GCC cannot see that these operators pair malloc with free themselves.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

void* operator new(std::size_t size) {
  ++allocations_on_this_thread;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  return operator new(size);
}
void* operator new(std::size_t size, std::align_val_t align) {
  ++allocations_on_this_thread;
  const size_t a = static_cast<size_t>(align);
  if (void* p = std::aligned_alloc(a, (size + a - 1) / a * a)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size, std::align_val_t align) {
  return operator new(size, align);
}
// The nothrow forms too (LLVM, inside lavapipe, uses them): left to the runtime's own, they
// would not be counted and, under AddressSanitizer (which defines every form), would pair the
// sanitizer's allocation with the free() of the replaced operator delete.
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  ++allocations_on_this_thread;
  return std::malloc(size ? size : 1);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  return operator new(size, std::nothrow);
}
void* operator new(std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  ++allocations_on_this_thread;
  const size_t a = static_cast<size_t>(align);
  return std::aligned_alloc(a, (size + a - 1) / a * a);
}
void* operator new[](std::size_t size, std::align_val_t align, const std::nothrow_t&) noexcept {
  return operator new(size, align, std::nothrow);
}
void operator delete(void* p) noexcept {
  std::free(p);
}
void operator delete[](void* p) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept {
  std::free(p);
}
void operator delete(void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete(void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  std::free(p);
}
void operator delete[](void* p, std::align_val_t, const std::nothrow_t&) noexcept {
  std::free(p);
}

namespace vkflow::api_test {
namespace {

struct Case {
  const char* name;
  EstimateOptions options;
};

std::vector<Case> cases() {
  EstimateOptions full;
  full.iterations = 4;
  EstimateOptions warm_low = full;
  warm_low.warm_start = true;
  warm_low.resolution = OutputResolution::kLow;
  EstimateOptions onthefly = full;
  onthefly.correlation = CorrelationMode::kOnTheFly;
  onthefly.warm_start = true;
  return {{"full", full}, {"warm_low", warm_low}, {"onthefly_warm", onthefly}};
}

TEST(ApiSteadyState, NoAllocationAfterTheFirstFrame) {
  VKFLOW_REQUIRE_GOLDEN();
  const GoldenCase c = load_case("raft_small", 130, 197);
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  for (const Case& k : cases()) {
    SCOPED_TRACE(k.name);
    auto session = engine->create_session();
    ASSERT_TRUE(session.ok());
    const bool low = k.options.resolution == OutputResolution::kLow;
    const int w = low ? 25 : c.width, h = low ? 17 : c.height;
    std::vector<float> out(size_t(2) * w * h);
    const FlowView view{out.data(), w, h, 0};
    ASSERT_TRUE((*session)->estimate_into(c.view1(), c.view2(), k.options, view).ok());
    // A second frame too: the warm-start state is sized at the first warm-started frame.
    ASSERT_TRUE((*session)->estimate_into(c.view1(), c.view2(), k.options, view).ok());
    const SessionStats warmed = (*session)->stats();
    EXPECT_GT(warmed.device_allocations + warmed.buffers_created, 0u)
        << "the counters see the first frame's allocations";

    // Host allocations only; speed is a benchmark's business (benchmarks/raft_bench.cpp
    // prints per-frame wall time), never a test's on a shared machine.
    constexpr int kFrames = 5;
    for (int f = 0; f < kFrames; ++f) {
      const uint64_t before = allocations_on_this_thread;
      const Status st = (*session)->estimate_into(c.view1(), c.view2(), k.options, view);
      const uint64_t host_allocations = allocations_on_this_thread - before;
      ASSERT_TRUE(st.ok()) << st.error().message;
      EXPECT_EQ(host_allocations, 0u) << "frame " << f;
    }
    const SessionStats after = (*session)->stats();
    EXPECT_EQ(after.device_allocations, warmed.device_allocations);
    EXPECT_EQ(after.buffers_created, warmed.buffers_created);
    EXPECT_EQ(after.recordings, warmed.recordings);
    EXPECT_EQ(after.frames, warmed.frames + kFrames);

    std::cout << k.name << ": " << kFrames
              << " frames at 130x197, 4 iterations; device allocations " << after.device_allocations
              << ", buffers " << after.buffers_created << ", recordings " << after.recordings
              << "\n";
  }
}

}  // namespace
}  // namespace vkflow::api_test
