// `vkflow eval` on a tree with one bad pair (a truncated ground-truth file): without
// --keep-going the run stops with an error naming the pair; with it the pair is reported,
// skipped and listed at the end, the others are evaluated, and the status is 1 (the table
// is incomplete). Output paths are checked before any pair is computed.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <string>
#include <vector>

#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class EvalKeepGoingTest : public testing::ToolTest {
 protected:
  // FlyingChairs names: 00001_img1.ppm, 00001_img2.ppm, 00001_flow.flo; pair 00002's flow
  // file is cut in half.
  void SetUp() override {
    ToolTest::SetUp();
    fs::create_directories(path("chairs"));
    std::mt19937 rng(7);
    for (const char* id : {"00001", "00002", "00003"}) {
      for (const char* suffix : {"_img1.ppm", "_img2.ppm"}) {
        cv::Mat image(128, 128, CV_8UC3);
        for (auto it = image.begin<cv::Vec3b>(); it != image.end<cv::Vec3b>(); ++it)
          *it = cv::Vec3b(uint8_t(rng()), uint8_t(rng()), uint8_t(rng()));
        ASSERT_TRUE(cv::imwrite((path("chairs") / (std::string(id) + suffix)).string(), image));
      }
      io::FlowField gt = io::make_flow_field(128, 128);
      const fs::path flo = path("chairs") / (std::string(id) + "_flow.flo");
      ASSERT_TRUE(io::write_flo(flo, gt).ok());
      if (std::string(id) == "00002") fs::resize_file(flo, fs::file_size(flo) / 2);
    }
  }
  testing::ToolResult eval(std::vector<std::string> extra) const {
    std::vector<std::string> args = {"eval",
                                     "--dataset",
                                     "chairs",
                                     "--root",
                                     path("chairs").string(),
                                     "--iters",
                                     "1",
                                     "--weights",
                                     testing::small_golden_weights().string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return run(args);
  }
};

TEST_F(EvalKeepGoingTest, WithoutKeepGoingTheBadPairStopsTheRunAndIsNamed) {
  const auto r = eval({"--csv", path("t.csv").string()});
  expect_failure(r, 1, {"chairs pair 00002", "ground truth"});
  EXPECT_FALSE(fs::exists(path("t.csv")));
}

TEST_F(EvalKeepGoingTest, KeepGoingSkipsListsAndEvaluatesTheRest) {
  const auto r =
      eval({"--keep-going", "--csv", path("t.csv").string(), "--json", path("t.json").string()});
  expect_failure(r, 1, {"00002: skipped", "1 pair(s) skipped", "chairs 00002: "});
  EXPECT_NE(r.out.find("chairs: 2 pairs (0 without ground truth skipped, 1 bad skipped)"),
            std::string::npos)
      << r.out;
  const std::string csv = testing::file_text(path("t.csv"));
  EXPECT_NE(csv.find(",chairs,2,"), std::string::npos) << "two pairs averaged: " << csv;
  const auto json = nlohmann::json::parse(testing::file_text(path("t.json")));
  const auto& result = json["results"][0];
  EXPECT_EQ(result["samples"], 2);
  ASSERT_EQ(result["skipped"].size(), 1u);
  EXPECT_EQ(result["skipped"][0]["name"], "00002");
  std::vector<std::string> evaluated;
  for (const auto& s : result["per_sample"]) evaluated.push_back(s["name"]);
  EXPECT_EQ(evaluated, (std::vector<std::string>{"00001", "00003"}));
}

TEST_F(EvalKeepGoingTest, KeepGoingOnAGoodTreeSucceeds) {
  fs::remove(path("chairs") / "00002_flow.flo");  // now a pair without ground truth: not scored
  const auto r = eval({"--keep-going"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(r.err.find("skipped,"), std::string::npos) << r.err;
}

TEST_F(EvalKeepGoingTest, OutputPathsAreCheckedBeforeAnyPair) {
  struct Case {
    std::string option, file;
    int status;
    std::string message;
  };
  for (const Case& c : std::vector<Case>{{"--csv", "missing/t.csv", 1, "--csv: "},
                                         {"--json", "missing/t.json", 1, "--json: "},
                                         {"--csv", "t.txt", 2, "unknown file extension"}}) {
    const auto r = eval({c.option, path(c.file).string()});
    expect_failure(r, c.status, {c.message});
    EXPECT_EQ(r.err.find("[1/"), std::string::npos) << "a pair was computed: " << r.err;
  }
}

}  // namespace
}  // namespace vkflow
