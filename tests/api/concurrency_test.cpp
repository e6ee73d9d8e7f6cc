// Four streams on four threads share one engine; each must get exactly what it gets alone.
#include <gtest/gtest.h>

#include <thread>

#include "api_fixtures.hpp"

namespace vkflow::api_test {
namespace {

struct Stream {
  GoldenCase frames;
  bool swapped = false;  // estimate image2 -> image1: a different result for the same size
  ImageView first() const { return swapped ? frames.view2() : frames.view1(); }
  ImageView second() const { return swapped ? frames.view1() : frames.view2(); }
};

TEST(ApiConcurrency, FourThreadsEqualSingleThreaded) {
  VKFLOW_REQUIRE_GOLDEN();
  auto engine = make_engine("raft_small");
  ASSERT_TRUE(engine);
  std::vector<Stream> streams = {{load_case("raft_small", 128, 160), false},
                                 {load_case("raft_small", 136, 200), false},
                                 {load_case("raft_small", 130, 197), false},
                                 {load_case("raft_small", 128, 160), true}};
  EstimateOptions options;
  options.iterations = 4;     // enough recurrence to expose a shared buffer; kept short for time
  options.warm_start = true;  // the second frame depends on each session's own first one

  // Alone: two frames per stream, one session each, one after the other.
  constexpr int kFrames = 2;
  std::vector<std::vector<std::vector<float>>> alone(streams.size());
  for (size_t i = 0; i < streams.size(); ++i) {
    auto session = engine->create_session();
    ASSERT_TRUE(session.ok());
    for (int f = 0; f < kFrames; ++f) {
      auto r = (*session)->estimate(streams[i].first(), streams[i].second(), options);
      ASSERT_TRUE(r.ok()) << r.error().message;
      alone[i].push_back(r->uv);
    }
  }

  std::vector<std::unique_ptr<Session>> sessions;
  for (size_t i = 0; i < streams.size(); ++i) {
    auto s = engine->create_session();
    ASSERT_TRUE(s.ok());
    sessions.push_back(std::move(*s));
  }
  std::vector<std::vector<std::vector<float>>> together(streams.size());
  std::vector<std::string> errors(streams.size());
  std::vector<std::thread> threads;
  for (size_t i = 0; i < streams.size(); ++i)
    threads.emplace_back([&, i] {
      for (int f = 0; f < kFrames; ++f) {
        auto r = sessions[i]->estimate(streams[i].first(), streams[i].second(), options);
        if (!r.ok()) {
          errors[i] = r.error().message;
          return;
        }
        together[i].push_back(std::move(r->uv));
      }
    });
  for (auto& t : threads) t.join();
  for (size_t i = 0; i < streams.size(); ++i) {
    ASSERT_TRUE(errors[i].empty()) << "stream " << i << ": " << errors[i];
    ASSERT_EQ(together[i].size(), size_t(kFrames));
    for (int f = 0; f < kFrames; ++f)
      EXPECT_TRUE(together[i][f] == alone[i][f]) << "stream " << i << " frame " << f;
  }
  // The streams really differ (a test that compared equal constants would prove nothing).
  EXPECT_FALSE(alone[0][0] == alone[3][0]);
  EXPECT_EQ(engine->validation_message_count(), 0u);
}

}  // namespace
}  // namespace vkflow::api_test
