// Soak and load: many frames through one estimator (host RSS and device memory sampled, so a
// leak shows as growth after warm-up), then several estimators on as many threads against a
// serial run (bitwise equal), and the same input twice (bitwise equal). Not a timed test.
//   vkflow_soak_bench --weights W [--frames 10000 --threads 4 --thread-frames 1000
//                     --width 160 --height 128 --iters 4 --sample 500]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "raft/estimator.hpp"
#include "raft/model.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"
#include "runtime/memory.hpp"

namespace {

using namespace vkflow;

long rss_kib() {
  std::ifstream status("/proc/self/status");
  for (std::string line; std::getline(status, line);)
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

// A smooth texture; `shift` moves it, so each frame index gives a different pair.
std::vector<uint8_t> texture(int width, int height, double shift) {
  std::vector<uint8_t> rgb(size_t(3) * width * height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c)
        rgb[(size_t(y) * width + x) * 3 + c] = static_cast<uint8_t>(
            128 + 60 * std::sin(0.11 * (x - shift) + c) + 60 * std::cos(0.07 * (y - shift / 2)));
  return rgb;
}

int arg(int argc, char** argv, const char* name, int fallback) {
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == name) return std::atoi(argv[i + 1]);
  return fallback;
}

}  // namespace

int main(int argc, char** argv) {
  std::string weights_path;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == "--weights") weights_path = argv[i + 1];
  if (weights_path.empty()) {
    std::fprintf(stderr, "usage: vkflow_soak_bench --weights W [--frames N ...]\n");
    return 2;
  }
  const int frames = arg(argc, argv, "--frames", 10000);
  const int threads = arg(argc, argv, "--threads", 4);
  const int thread_frames = arg(argc, argv, "--thread-frames", 1000);
  const int width = arg(argc, argv, "--width", 160), height = arg(argc, argv, "--height", 128);
  const int sample = arg(argc, argv, "--sample", 500);
  raft::EstimateOptions options;
  options.iterations = arg(argc, argv, "--iters", 4);

  auto weights = raft::load_weights(weights_path);
  auto context = rt::Context::create();
  if (!weights.ok() || !context.ok()) {
    std::fprintf(stderr, "%s\n",
                 (!weights.ok() ? weights.error() : context.error()).message.c_str());
    return 1;
  }
  auto model = raft::Model::create(*context, *weights);
  if (!model.ok()) {
    std::fprintf(stderr, "%s\n", model.error().message.c_str());
    return 1;
  }
  const auto a = texture(width, height, 0), b = texture(width, height, 3);
  const raft::HostImage ha{a.data(), width, height}, hb{b.data(), width, height};

  // 1. Soak: one estimator, `frames` frames; RSS and the allocator sampled every `sample`.
  raft::Estimator estimator(*model);
  std::vector<float> first;
  bool same = true;
  std::printf("frame,rss_kib,device_reserved_bytes,device_live_bytes\n");
  for (int f = 1; f <= frames; ++f) {
    auto r = estimator.estimate(ha, hb, options);
    if (!r.ok()) {
      std::fprintf(stderr, "frame %d: %s\n", f, r.error().message.c_str());
      return 1;
    }
    if (f == 1)
      first = r->flow;
    else if (r->flow != first)
      same = false;  // the same input must give the same bits
    if (f == 1 || f % sample == 0 || f == frames) {
      const auto stats = (*context)->allocator().stats();
      std::printf("%d,%ld,%llu,%llu\n", f, rss_kib(),
                  static_cast<unsigned long long>(stats.reserved_bytes),
                  static_cast<unsigned long long>(stats.live_bytes));
      std::fflush(stdout);
    }
  }
  std::printf("same input, every frame bitwise equal: %s\n", same ? "yes" : "NO");

  // 2. Load: `threads` estimators on as many threads, each its own frame sequence; each
  // thread's last flow against the same sequence run serially.
  auto pair_of = [&](int t, int f) {
    return std::pair(texture(width, height, t + 0.25 * (f % 8)), texture(width, height, t + 3));
  };
  std::vector<std::vector<float>> parallel(threads), serial(threads);
  std::vector<std::string> errors(threads);
  auto run = [&](int t, std::vector<float>& out) {
    raft::Estimator own(*model);
    for (int f = 0; f < thread_frames; ++f) {
      const auto [x, y] = pair_of(t, f);
      auto r = own.estimate({x.data(), width, height}, {y.data(), width, height}, options);
      if (!r.ok()) {
        errors[t] = r.error().message;
        return;
      }
      out = r->flow;
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < threads; ++t) pool.emplace_back(run, t, std::ref(parallel[t]));
  for (auto& th : pool) th.join();
  for (int t = 0; t < threads; ++t) run(t, serial[t]);
  bool equal = true;
  for (int t = 0; t < threads; ++t) {
    if (!errors[t].empty()) std::fprintf(stderr, "thread %d: %s\n", t, errors[t].c_str());
    equal = equal && errors[t].empty() && parallel[t] == serial[t];
  }
  std::printf("%d threads x %d frames, bitwise equal to serial: %s\n", threads, thread_frames,
              equal ? "yes" : "NO");
  return same && equal ? 0 : 1;
}
