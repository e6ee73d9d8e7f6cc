// `vkflow golden check` with hand-edited manifests: every path it names must stay inside the
// recording's folder (absolute paths, ".." and symbolic links out of it are refused), and the
// manifest's width and height must match the stored images and flows.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class GoldenManifestTest : public testing::ToolTest {
 protected:
  void SetUp() override {
    ToolTest::SetUp();
    const auto weights = testing::small_golden_weights();
    const auto record = run(
        {"golden", "record", recording().string(), "--weights", weights.string(), "--iters", "1"});
    ASSERT_EQ(record.status, 0) << record.err;
    original_ = testing::file_text(manifest_path());
  }

  fs::path recording() const { return path("recording"); }
  fs::path manifest_path() const { return recording() / "manifest.json"; }

  // The recorded manifest with `edit` applied, written back.
  void edit_manifest(const std::function<void(json&)>& edit) const {
    json manifest = json::parse(original_);
    edit(manifest);
    std::ofstream(manifest_path(), std::ios::trunc) << manifest.dump(2);
  }

  testing::ToolResult check() const { return run({"golden", "check", recording().string()}); }

  std::string original_;
};

TEST_F(GoldenManifestTest, AbsolutePathsAreRefused) {
  edit_manifest([](json& m) { m["cases"][0]["image1"] = "/etc/passwd"; });
  expect_failure(check(), 1, {"/etc/passwd", "absolute paths are not allowed"});
  edit_manifest([](json& m) { m["weights"]["file"] = "/etc/passwd"; });
  expect_failure(check(), 1, {"/etc/passwd", "absolute"});
}

TEST_F(GoldenManifestTest, PathsLeavingTheFolderAreRefused) {
  ASSERT_TRUE(io::write_png(path("x.png"), io::make_image(160, 128)).ok());
  edit_manifest([](json& m) { m["cases"][0]["image2"] = "../x.png"; });
  expect_failure(check(), 1, {"../x.png", "\"..\""});
  edit_manifest([](json& m) { m["cases"][1]["outputs"]["flow_full"] = "a/../../../x.flo"; });
  expect_failure(check(), 1, {"a/../../../x.flo", "\"..\""});
  // A link inside the folder to a file outside it.
  fs::create_symlink(path("x.png"), recording() / "link.png");
  edit_manifest([](json& m) { m["cases"][0]["image1"] = "link.png"; });
  expect_failure(check(), 1, {"link.png", "resolves outside the recording's folder"});
}

TEST_F(GoldenManifestTest, SizesMustMatchTheStoredArrays) {
  edit_manifest([](json& m) { m["cases"][0]["width"] = 999; });
  expect_failure(check(), 1,
                 {"synthetic_160x128", "the manifest says 999x128", "case0_image1.png is 160x128"});
  edit_manifest([](json& m) { m["cases"][1]["height"] = 1; });
  expect_failure(check(), 1, {"the manifest says 197x1"});
  edit_manifest([](json& m) { m["cases"][1].erase("width"); });
  expect_failure(check(), 1, {"missing \"width\""});
  // The untouched manifest still checks.
  std::ofstream(manifest_path(), std::ios::trunc) << original_;
  const auto passed = check();
  EXPECT_EQ(passed.status, 0) << passed.out << passed.err;
}

}  // namespace
}  // namespace vkflow
