// Runs the built `vkflow` tool for the CLI tests: one scratch folder per test, the exit status
// and both output streams captured.
#pragma once

#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::testing {

struct ToolResult {
  int status = -1;  // exit status; -1 when killed by a signal (a crash)
  std::string out, err;
};

// RAFT-small with the golden fixtures' seeded random weights: fast, and all that tests of the
// tool's plumbing (not its accuracy) need.
inline std::filesystem::path small_golden_weights() {
  return binary_dir() / "golden" / "raft_small_weights.safetensors";
}

// Uniform noise, the same for a given seed: nothing flat that could hide a wrong pixel.
inline io::Image noise_image(int width, int height, uint32_t seed) {
  io::Image image = io::make_image(width, height);
  std::mt19937 rng(seed);
  for (auto& v : image.rgb) v = static_cast<uint8_t>(rng() & 0xff);
  return image;
}

inline std::string shell_quoted(const std::string& s) {
  std::string q = "'";
  for (const char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

inline std::string file_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// A fixture with a fresh folder build/test_outputs/<suite>/<test>; stderr goes to a file, so
// the tools print log lines rather than a progress bar.
class ToolTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = binary_dir() / "test_outputs" / info->test_suite_name() / info->name();
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }

  std::filesystem::path path(const std::string& name) const { return dir_ / name; }

  // `env` is prepended verbatim (e.g. "env -u VKFLOW_WEIGHTS").
  ToolResult run(const std::vector<std::string>& args, const std::string& env = "") const {
    std::string cmd = env + " " + shell_quoted(VKFLOW_CLI);
    for (const auto& a : args) cmd.append(" ").append(shell_quoted(a));
    cmd += " >" + shell_quoted(path("stdout.txt").string()) + " 2>" +
           shell_quoted(path("stderr.txt").string());
    const int raw = std::system(cmd.c_str());
    ToolResult r;
    r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
    r.out = file_text(path("stdout.txt"));
    r.err = file_text(path("stderr.txt"));
    return r;
  }

  // Expects `status`, and every piece somewhere in stderr.
  static void expect_failure(const ToolResult& r, int status,
                             const std::vector<std::string>& pieces) {
    EXPECT_EQ(r.status, status) << "stderr: " << r.err;
    for (const auto& piece : pieces)
      EXPECT_NE(r.err.find(piece), std::string::npos) << "'" << piece << "' not in: " << r.err;
  }

  std::filesystem::path dir_;
};

}  // namespace vkflow::testing
