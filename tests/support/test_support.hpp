// Helpers shared by the GoogleTest suites.
#pragma once

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

namespace vkflow::testing {

// ../shared beside the repository, or $VKFLOW_SHARED.
inline std::filesystem::path shared_dir() {
  if (const char* env = std::getenv("VKFLOW_SHARED"); env && *env) return env;
  return VKFLOW_SHARED_DEFAULT;
}

inline bool in_ci() {
  const char* ci = std::getenv("CI");
  return ci && std::string(ci) == "true";
}

inline std::filesystem::path source_dir() {
  return VKFLOW_SOURCE_DIR;
}
inline std::filesystem::path binary_dir() {
  return VKFLOW_BINARY_DIR;
}

inline std::vector<float> random_floats(size_t n, uint32_t seed, float lo = -1.f, float hi = 1.f) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> dist(lo, hi);
  std::vector<float> v(n);
  for (auto& x : v) x = dist(rng);
  return v;
}

}  // namespace vkflow::testing

// A test that needs a file from ../shared: fails under CI=true when it is missing, skips
// otherwise (a user's fresh clone has no ../shared).
#define VKFLOW_REQUIRE_SHARED(relative_path)                                         \
  do {                                                                               \
    const auto vkflow_p_ = ::vkflow::testing::shared_dir() / (relative_path);        \
    if (!std::filesystem::exists(vkflow_p_)) {                                       \
      if (::vkflow::testing::in_ci()) FAIL() << "missing shared file " << vkflow_p_; \
      GTEST_SKIP() << "shared file not present: " << vkflow_p_;                      \
    }                                                                                \
  } while (0)
