// Where the golden fixtures (tests/golden/make_golden.py: torchvision with seeded random
// weights) live, and making them when a test binary runs outside ctest.
#pragma once

#include <cstdlib>
#include <filesystem>
#include <string>

#include "support/test_support.hpp"

namespace vkflow::testing {

inline std::filesystem::path golden_dir() {
  return binary_dir() / "golden";
}

// ctest makes the fixtures once (the golden_fixtures test); a binary run alone makes them.
inline bool ensure_golden_fixtures(std::string& why) {
  if (std::filesystem::exists(golden_dir() / "raft_large_130x197.safetensors")) return true;
  const std::string cmd = std::string(VKFLOW_PYTHON) + " " +
                          (source_dir() / "tests/golden/make_golden.py").string() + " " +
                          golden_dir().string();
  if (std::system(cmd.c_str()) != 0) {
    why = "could not run " + cmd;
    return false;
  }
  return true;
}

}  // namespace vkflow::testing
