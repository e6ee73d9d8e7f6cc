// `vkflow bench`: the --json report's schema for both models (device memory included), its
// counts against what was asked for, and the table's rows; bad sizes and precisions are refused
// before any work.
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "tool_runner.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

class BenchTest : public testing::ToolTest {
 protected:
  static std::string weights(const std::string& model) {
    return (testing::binary_dir() / "golden" / ("raft_" + model + "_weights.safetensors")).string();
  }
  // The smallest size the engine takes, so that both models run in seconds on a CPU driver.
  testing::ToolResult bench(const std::string& model, const std::string& extra = "--json") {
    return run({"bench", "--weights", weights(model), "--model", model, "--size", "128x128",
                "--iters", "3", "--warmup", "1", "--repeats", "2", extra});
  }
};

void expect_summary(const nlohmann::json& s, size_t samples, const std::string& what) {
  SCOPED_TRACE(what);
  ASSERT_TRUE(s.is_object());
  EXPECT_EQ(s.at("samples").get<size_t>(), samples);
  const double median = s.at("median_ms"), p90 = s.at("p90_ms"), max = s.at("max_ms");
  EXPECT_GT(median, 0.0);
  EXPECT_LE(median, p90);
  EXPECT_LE(p90, max);
}

TEST_F(BenchTest, JsonReportsEveryStageForBothModels) {
  for (const std::string model : {"small", "large"}) {
    SCOPED_TRACE(model);
    const auto r = bench(model);
    ASSERT_EQ(r.status, 0) << r.err;
    const auto report = nlohmann::json::parse(r.out);  // the whole stdout is one object
    EXPECT_EQ(report.at("model"), model);
    EXPECT_EQ(report.at("precision"), "fp32");
    EXPECT_EQ(report.at("width"), 128);
    EXPECT_EQ(report.at("height"), 128);
    EXPECT_EQ(report.at("iterations"), 3);
    EXPECT_EQ(report.at("warmup"), 1);
    EXPECT_EQ(report.at("repeats"), 2);
    EXPECT_TRUE(report.at("correlation") == "volume" || report.at("correlation") == "onthefly");
    const auto& device = report.at("device");
    EXPECT_FALSE(device.at("name").get<std::string>().empty());
    EXPECT_EQ(device.at("uuid").get<std::string>().size(), 32u);
    EXPECT_TRUE(device.at("is_cpu").is_boolean());
    EXPECT_GT(device.at("max_storage_buffer_bytes").get<uint64_t>(), 0u);

    const auto& stages = report.at("stages");
    for (const char* stage : {"encoders", "correlation", "upsampling"})
      expect_summary(stages.at(stage), 2, stage);
    expect_summary(stages.at("iteration"), 3 * 2, "iteration");  // pooled over frames
    EXPECT_EQ(stages.size(), 4u) << stages.dump();
    // Device memory: the model and the session's buffers, in blocks reserved around them.
    const auto& memory = report.at("device_memory");
    for (const char* key : {"reserved_bytes", "live_bytes", "peak_live_bytes", "allocations"})
      EXPECT_GT(memory.at(key).get<uint64_t>(), 0u) << key;
    EXPECT_LE(memory.at("live_bytes").get<uint64_t>(),
              memory.at("peak_live_bytes").get<uint64_t>());
    EXPECT_LE(memory.at("peak_live_bytes").get<uint64_t>(),
              memory.at("reserved_bytes").get<uint64_t>());
    // At least level 0 of the correlation volume at 128x128 ((16 * 16)^2 floats) when it is used.
    if (report.at("correlation") == "volume") {
      EXPECT_GE(memory.at("live_bytes").get<uint64_t>(), uint64_t(256 * 256) * sizeof(float));
    }
    expect_summary(report.at("gpu_total"), 2, "gpu_total");
    expect_summary(report.at("wall"), 2, "wall");
    // The GPU total is the sum of the stages of one frame, so it is at least the slowest
    // single stage's median share.
    EXPECT_GE(report.at("gpu_total").at("max_ms").get<double>(),
              stages.at("encoders").at("median_ms").get<double>());
  }
}

TEST_F(BenchTest, TableNamesTheDeviceAndEveryRow) {
  const auto r = bench("small", "--corr=onthefly");
  ASSERT_EQ(r.status, 0) << r.err;
  for (const char* piece : {"RAFT-small fp32, 128x128, 3 iterations, onthefly correlation",
                            "1 warm-up, 2 timed", "MiB reserved", "MiB peak live", "encoders",
                            "iteration", "upsampling", "total (GPU)", "frame (wall)"})
    EXPECT_NE(r.out.find(piece), std::string::npos) << piece << " not in:\n" << r.out;
}

// fp16 keeps the volume pyramid in 16-bit floats: at 256x256 (a 32x32 grid) level 0 alone is
// 1024^2 values, so the peak must drop by at least its 2 bytes a value saved.
TEST_F(BenchTest, Fp16HalvesTheVolumesMemory) {
  uint64_t peak[2] = {0, 0};
  for (int half = 0; half < 2; ++half) {
    const auto r = run({"bench", "--weights", weights("small"), "--size", "256x256", "--iters", "2",
                        "--warmup", "0", "--repeats", "1", "--corr", "volume", "--precision",
                        half ? "fp16" : "fp32", "--json"});
    ASSERT_EQ(r.status, 0) << r.err;
    const auto report = nlohmann::json::parse(r.out);
    if (half && !report.at("device").at("storage_16bit").get<bool>()) GTEST_SKIP();
    EXPECT_EQ(report.at("precision"), half ? "fp16" : "fp32");
    peak[half] = report.at("device_memory").at("peak_live_bytes").get<uint64_t>();
  }
  EXPECT_GE(peak[0], peak[1] + (uint64_t(1024) * 1024 * 2)) << peak[0] << " vs " << peak[1];
}

TEST_F(BenchTest, RefusesBadSizesAndPrecisions) {
  expect_failure(run({"bench", "--size", "64x64"}), 2, {"--size 64x64", "128"});
  expect_failure(run({"bench", "--size", "12x"}), 2, {"--size expects WIDTHxHEIGHT"});
  expect_failure(run({"bench", "--size", "0x300"}), 2, {"--size sides must be positive"});
  expect_failure(run({"bench", "--precision", "bf16"}), 2, {"--precision", "fp32", "fp16"});
  expect_failure(run({"bench", "--repeats", "0"}), 2, {"--repeats"});
}

}  // namespace
}  // namespace vkflow
