// `vkflow flow` checks every output path before it reads the inputs or opens the device: a bad
// extension, a folder, a symbolic link or a missing folder fails at once, with a message and a
// non-zero status, and nothing is written. "At once" is shown by order, not by time: those runs
// name input images and weights that do not exist, so a check made after reading them would
// report those files instead.
#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class OutputPathsTest : public testing::ToolTest {
 protected:
  void SetUp() override {
    ToolTest::SetUp();
    for (const char* name : {"a.png", "b.png"}) {
      ASSERT_TRUE(
          io::write_png(path(name), testing::noise_image(256, 256, uint32_t(name[0]))).ok());
    }
  }

  // `vkflow flow a.png b.png --iters 24 --weights W <outputs>`.
  testing::ToolResult flow(const std::vector<std::string>& outputs) const {
    std::vector<std::string> args = {"flow",
                                     path("a.png").string(),
                                     path("b.png").string(),
                                     "--iters",
                                     "24",
                                     "--weights",
                                     testing::small_golden_weights().string()};
    args.insert(args.end(), outputs.begin(), outputs.end());
    return run(args);
  }

  // The same with absent images and weights: an output check that waited for the inputs, the
  // weights or the device would fail on those instead, with their names in the message.
  testing::ToolResult flow_before_inputs(const std::vector<std::string>& outputs) const {
    std::vector<std::string> args = {"flow", path("absent1.png").string(),
                                     path("absent2.png").string(), "--weights",
                                     path("absent.safetensors").string()};
    args.insert(args.end(), outputs.begin(), outputs.end());
    testing::ToolResult r = run(args);
    EXPECT_EQ(r.err.find("absent"), std::string::npos) << "inputs read first: " << r.err;
    return r;
  }

  // Only the inputs and the runner's captured streams are in the folder.
  void expect_nothing_written() const {
    std::vector<std::string> names;
    for (const auto& entry : fs::directory_iterator(dir_))
      names.push_back(entry.path().filename().string());
    std::sort(names.begin(), names.end());
    EXPECT_EQ(names, (std::vector<std::string>{"a.png", "b.png", "stderr.txt", "stdout.txt"}));
  }
};

TEST_F(OutputPathsTest, UnknownExtensionFailsBeforeComputing) {
  expect_failure(flow_before_inputs({"-o", path("out.xyz").string()}), 2,
                 {"-o", "unknown file extension '.xyz'", ".flo, .pfm, .png"});
  expect_failure(flow_before_inputs({"--viz", path("v.flo").string()}), 2,
                 {"--viz", "unknown file extension '.flo'"});
  expect_failure(flow_before_inputs({"--kitti-png", path("k.pfm").string()}), 2, {"--kitti-png"});
  expect_failure(flow_before_inputs({"--figure", path("f").string()}), 2, {"--figure", "''"});
  // With real inputs and weights too: the refusal comes before any output is written.
  expect_failure(flow({"-o", path("ok.flo").string(), "--viz", path("v.flo").string()}), 2,
                 {"--viz", "unknown file extension '.flo'"});
  expect_nothing_written();
}

TEST_F(OutputPathsTest, FolderAsOutputFailsBeforeComputing) {
  fs::create_directory(path("dir.flo"));
  const auto as_folder = flow_before_inputs({"-o", path("dir.flo").string()});
  EXPECT_NE(as_folder.status, 0);
  EXPECT_NE(as_folder.err.find("is a directory"), std::string::npos) << as_folder.err;
  const auto trailing_slash = flow_before_inputs({"-o", path("dir.flo").string() + "/"});
  EXPECT_NE(trailing_slash.status, 0);
  EXPECT_NE(trailing_slash.err.find("not a file name"), std::string::npos) << trailing_slash.err;
  EXPECT_TRUE(fs::is_empty(path("dir.flo")));
  fs::remove(path("dir.flo"));
  expect_nothing_written();
}

TEST_F(OutputPathsTest, MissingFolderForALaterOutputWritesNothing) {
  expect_failure(flow_before_inputs({"-o", path("a.flo").string(), "--viz", "/nonexistent/x.png"}),
                 1, {"--viz", "/nonexistent/x.png", std::strerror(ENOENT)});
  // With real inputs: the first output is not written before the second is found unwritable.
  expect_failure(flow({"-o", path("a.flo").string(), "--viz", "/nonexistent/x.png"}), 1,
                 {"--viz", "/nonexistent/x.png", std::strerror(ENOENT)});
  EXPECT_FALSE(fs::exists(path("a.flo"))) << "the first output was written before the check";
  expect_nothing_written();
}

TEST_F(OutputPathsTest, SymbolicLinkIsRefused) {
  const fs::path victim = path("victim.txt");
  std::ofstream(victim) << "keep me";
  fs::create_symlink(victim, path("link.flo"));
  expect_failure(flow_before_inputs({"-o", path("link.flo").string()}), 1, {"symbolic link"});
  EXPECT_EQ(testing::file_text(victim), "keep me");
  EXPECT_TRUE(fs::is_symlink(path("link.flo")));
}

TEST_F(OutputPathsTest, GoodPathsAreWritten) {
  const auto ok = flow({"-o", path("a.FLO").string(), "--viz", path("v.png").string()});
  ASSERT_EQ(ok.status, 0) << ok.err;
  EXPECT_TRUE(fs::is_regular_file(path("a.FLO")));
  EXPECT_TRUE(fs::is_regular_file(path("v.png")));
}

}  // namespace
}  // namespace vkflow
