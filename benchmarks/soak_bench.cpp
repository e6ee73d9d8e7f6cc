// Soak and load: many frames through one estimator (host RSS and device memory sampled, so a
// leak shows as growth after warm-up), then several estimators on as many threads, every frame
// against a serial run of the same input (bitwise equal), and the same input again and again
// (bitwise equal). Not a timed test: the wall times it prints are only there to size a run.
//   vkflow_soak_bench --weights W [--frames 10000 --threads 4 --thread-frames 1000
//                     --size 160x128 (or --width 160 --height 128) --iters 4 --sample 500
//                     --warmup 500]
#include <algorithm>
#include <chrono>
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

std::string load_average() {
  std::ifstream file("/proc/loadavg");
  std::string one, five, fifteen;
  file >> one >> five >> fifteen;
  return file ? one + " / " + five + " / " + fifteen : "unknown";
}

double seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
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

const char* value_of(int argc, char** argv, const char* name) {
  for (int i = 1; i + 1 < argc; ++i)
    if (std::string(argv[i]) == name) return argv[i + 1];
  return nullptr;
}

int arg(int argc, char** argv, const char* name, int fallback) {
  const char* value = value_of(argc, argv, name);
  return value ? std::atoi(value) : fallback;
}

struct Sample {
  int frame;
  long rss_kib;
  uint64_t reserved, live;
};

}  // namespace

int main(int argc, char** argv) {
  const char* weights_arg = value_of(argc, argv, "--weights");
  if (!weights_arg) {
    std::fprintf(stderr, "usage: vkflow_soak_bench --weights W [--frames N ...]\n");
    return 2;
  }
  const std::string weights_path = weights_arg;
  const int frames = arg(argc, argv, "--frames", 10000);
  const int threads = arg(argc, argv, "--threads", 4);
  const int thread_frames = arg(argc, argv, "--thread-frames", 1000);
  int width = arg(argc, argv, "--width", 160), height = arg(argc, argv, "--height", 128);
  if (const char* size = value_of(argc, argv, "--size")) {
    if (std::sscanf(size, "%dx%d", &width, &height) != 2) {
      std::fprintf(stderr, "--size: expected WxH, got '%s'\n", size);
      return 2;
    }
  }
  const int sample = arg(argc, argv, "--sample", 500);
  const int warmup = arg(argc, argv, "--warmup", 500);
  raft::EstimateOptions options;
  options.iterations = arg(argc, argv, "--iters", 4);
  if (frames < 0 || threads < 0 || thread_frames < 1 || sample < 1 || warmup < 1) {
    std::fprintf(stderr,
                 "--frames, --threads: >= 0 (0 skips that part); --thread-frames, "
                 "--sample, --warmup: >= 1\n");
    return 2;
  }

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
  std::printf("%dx%d, %d iterations; load average at start %s\n", width, height, options.iterations,
              load_average().c_str());
  const auto a = texture(width, height, 0), b = texture(width, height, 3);
  const raft::HostImage ha{a.data(), width, height}, hb{b.data(), width, height};

  // 1. Soak: one estimator, `frames` frames of one pair; RSS and the allocator sampled every
  // `sample` frames. Every frame must give the first frame's bits.
  int differing = 0;
  bool equal = true;
  if (frames > 0) {
    const auto soak_start = std::chrono::steady_clock::now();
    std::vector<Sample> samples;
    {
      raft::Estimator estimator(*model);
      std::vector<float> first;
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
          ++differing;
        if (f == 1 || f % sample == 0 || f == frames) {
          const auto stats = (*context)->allocator().stats();
          samples.push_back({f, rss_kib(), stats.reserved_bytes, stats.live_bytes});
          std::printf("%d,%ld,%llu,%llu\n", f, samples.back().rss_kib,
                      static_cast<unsigned long long>(stats.reserved_bytes),
                      static_cast<unsigned long long>(stats.live_bytes));
          std::fflush(stdout);
        }
      }
    }
    std::printf("same input %d times, every frame bitwise equal to the first: %s (%d differ)\n",
                frames, differing == 0 ? "yes" : "NO", differing);
    // Flat after warm-up: the spread of each quantity over the samples from frame `warmup` on.
    std::vector<Sample> steady;
    for (const auto& s : samples)
      if (s.frame >= warmup) steady.push_back(s);
    if (!steady.empty()) {
      auto spread = [&](auto field) {
        const auto [lo, hi] = std::minmax_element(
            steady.begin(), steady.end(),
            [&](const Sample& x, const Sample& y) { return field(x) < field(y); });
        return std::pair(field(*lo), field(*hi));
      };
      const auto rss = spread([](const Sample& s) { return static_cast<double>(s.rss_kib); });
      const auto res = spread([](const Sample& s) { return static_cast<double>(s.reserved); });
      const auto live = spread([](const Sample& s) { return static_cast<double>(s.live); });
      std::printf(
          "from frame %d to %d (%zu samples): host RSS %.0f..%.0f KiB (spread %.0f KiB; "
          "frame %d -> %d: %+ld KiB), device reserved %.0f..%.0f bytes, live %.0f..%.0f bytes\n",
          steady.front().frame, steady.back().frame, steady.size(), rss.first, rss.second,
          rss.second - rss.first, steady.front().frame, steady.back().frame,
          steady.back().rss_kib - steady.front().rss_kib, res.first, res.second, live.first,
          live.second);
    }
    std::printf("soak wall %.0f s (under whatever load the machine had; not a benchmark)\n",
                seconds_since(soak_start));
  }

  // 2. Load: `threads` estimators on as many threads, each its own sequence of frames (8
  // distinct pairs per thread, in turn). First each thread's pairs run serially, one after
  // another on this thread; then every frame of every thread must equal the serial flow of
  // its pair, bit for bit.
  if (threads > 0) {
    const auto load_start = std::chrono::steady_clock::now();
    constexpr int kPairs = 8;
    using Pair = std::pair<std::vector<uint8_t>, std::vector<uint8_t>>;
    std::vector<std::vector<Pair>> pairs(threads);
    for (int t = 0; t < threads; ++t)
      for (int p = 0; p < kPairs; ++p)
        pairs[t].emplace_back(texture(width, height, t + 0.25 * p), texture(width, height, t + 3));
    std::vector<std::vector<std::vector<float>>> serial(threads);
    for (int t = 0; t < threads; ++t) {
      raft::Estimator own(*model);
      for (const auto& [x, y] : pairs[t]) {
        auto r = own.estimate({x.data(), width, height}, {y.data(), width, height}, options);
        if (!r.ok()) {
          std::fprintf(stderr, "serial, thread %d: %s\n", t, r.error().message.c_str());
          return 1;
        }
        serial[t].push_back(std::move(r->flow));
      }
    }
    std::vector<int> mismatches(threads, 0);
    std::vector<std::string> errors(threads);
    auto run = [&](int t) {
      raft::Estimator own(*model);
      for (int f = 0; f < thread_frames; ++f) {
        const auto& [x, y] = pairs[t][f % kPairs];
        auto r = own.estimate({x.data(), width, height}, {y.data(), width, height}, options);
        if (!r.ok()) {
          errors[t] = r.error().message;
          return;
        }
        if (r->flow != serial[t][f % kPairs]) ++mismatches[t];
      }
    };
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(run, t);
    for (auto& th : pool) th.join();
    for (int t = 0; t < threads; ++t) {
      if (!errors[t].empty()) std::fprintf(stderr, "thread %d: %s\n", t, errors[t].c_str());
      if (mismatches[t]) std::fprintf(stderr, "thread %d: %d frames differ\n", t, mismatches[t]);
      equal = equal && errors[t].empty() && mismatches[t] == 0;
    }
    const auto stats = (*context)->allocator().stats();
    std::printf(
        "%d threads x %d frames, every frame bitwise equal to the serial run of its pair: %s; "
        "host RSS after %ld KiB, device reserved %llu / live %llu bytes after\n",
        threads, thread_frames, equal ? "yes" : "NO", rss_kib(),
        static_cast<unsigned long long>(stats.reserved_bytes),
        static_cast<unsigned long long>(stats.live_bytes));
    std::printf("load wall %.0f s (not a benchmark); load average at end %s\n",
                seconds_since(load_start), load_average().c_str());
  }
  return differing == 0 && equal ? 0 : 1;
}
