// Misuse that must give a clear error rather than a Vulkan race: two threads on one session.
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>

#include "api_fixtures.hpp"

namespace vkflow::api_test {
namespace {

TEST(SessionGuard, ConcurrentUseOfOneSessionIsBusy) {
  VKFLOW_REQUIRE_GOLDEN();
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  const GoldenCase c = load_case("raft_small", 128, 160);
  EstimateOptions options;
  options.iterations = 2;
  auto session = engine->create_session();
  ASSERT_TRUE(session.ok());
  auto reference = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(reference.ok()) << reference.error().message;

  // Two threads each run three frames on the one session, retrying (after a pause) a call that
  // found the session busy: calls overlap, and every overlap is refused cleanly.
  std::atomic<int> busy{0};
  auto run_frames = [&](std::vector<Error>& unexpected) {
    std::vector<float> flow(size_t(2) * c.width * c.height);
    for (int frames = 0, attempts = 0; frames < 3 && attempts < 10000; ++attempts) {
      Status s = (*session)->estimate_into(c.view1(), c.view2(), options,
                                           FlowView{flow.data(), c.width, c.height, 0});
      if (s.ok()) {
        ++frames;
      } else if (s.error().code == ErrorCode::kBusy) {
        ++busy;
        EXPECT_NE(s.error().message.find("in use by another thread"), std::string::npos);
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      } else {
        unexpected.push_back(s.error());
      }
    }
  };
  std::vector<Error> unexpected, other_unexpected;
  std::thread runner([&] { run_frames(unexpected); });
  run_frames(other_unexpected);
  runner.join();
  for (const auto& e : unexpected) ADD_FAILURE() << to_string(e.code) << ": " << e.message;
  for (const auto& e : other_unexpected) ADD_FAILURE() << to_string(e.code) << ": " << e.message;
  EXPECT_GT(busy.load(), 0) << "no call overlapped another";
  // The session is unharmed: the next frame is the same as before.
  auto after = (*session)->estimate(c.view1(), c.view2(), options);
  ASSERT_TRUE(after.ok()) << after.error().message;
  EXPECT_TRUE(after->uv == reference->uv);
}

}  // namespace
}  // namespace vkflow::api_test
