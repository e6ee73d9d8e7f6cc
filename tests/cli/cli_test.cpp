// The vkflow tool end to end: every error path gives a message and a non-zero status, the
// flow it writes equals torchvision's, and golden record/check catch a tampered recording.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>

#include "raft/safetensors.hpp"
#include "runtime/context.hpp"
#include "support/test_support.hpp"
#include "tool_runner.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;

using CliRun = testing::ToolResult;
using testing::file_text;
using testing::shell_quoted;

fs::path golden_dir() {
  return testing::binary_dir() / "golden";
}
fs::path small_weights() {
  return golden_dir() / "raft_small_weights.safetensors";
}

class CliTest : public testing::ToolTest {
 protected:
  // A noise image (every pixel different, so RAFT has something to match).
  fs::path noise_png(const std::string& name, int width, int height, uint32_t seed = 1) const {
    EXPECT_TRUE(io::write_png(path(name), testing::noise_image(width, height, seed)).ok());
    return path(name);
  }
};

TEST_F(CliTest, VersionAndHelp) {
  const CliRun version = run({"--version"});
  EXPECT_EQ(version.status, 0);
  EXPECT_EQ(version.out.rfind("vkflow ", 0), 0u) << version.out;
  EXPECT_NE(version.out.find('.'), std::string::npos) << version.out;

  for (const auto& args : std::vector<std::vector<std::string>>{
           {"help"}, {"--help"}, {"help", "flow"}, {"flow", "--help"}, {"golden", "-h"}}) {
    const CliRun help = run(args);
    EXPECT_EQ(help.status, 0) << args.front();
    EXPECT_NE(help.out.find("usage: vkflow"), std::string::npos) << help.out;
  }
  EXPECT_NE(run({"flow", "--help"}).out.find("--corr"), std::string::npos);
  EXPECT_NE(run({"help", "golden"}).out.find("golden check DIR"), std::string::npos);
  expect_failure(run({"help", "nonsense"}), 2, {"unknown command 'nonsense'"});
  expect_failure(run({}), 2, {"usage: vkflow"});
}

TEST_F(CliTest, CommandLineMistakesAreUsageErrors) {
  const std::string a = noise_png("a.png", 128, 128).string();
  const std::string b = noise_png("b.png", 128, 128, 2).string();
  const std::string w = small_weights().string();
  expect_failure(run({"frobnicate"}), 2, {"unknown command 'frobnicate'"});
  expect_failure(run({"flow", a, b, "-o", "x.flo", "--bogus"}), 2, {"unknown option '--bogus'"});
  expect_failure(run({"flow", a}), 2, {"missing argument IMG2", "vkflow help flow"});
  expect_failure(run({"flow"}), 2, {"missing arguments IMG1, IMG2"});
  expect_failure(run({"flow", a, b, "c.png", "-o", "x.flo"}), 2, {"unexpected argument"});
  expect_failure(run({"flow", a, b}), 2, {"nothing to write"});
  expect_failure(run({"flow", a, b, "-o"}), 2, {"--output needs a value"});
  expect_failure(run({"flow", a, b, "-o", "x.flo", "--iters", "ten"}), 2,
                 {"--iters expects an integer"});
  expect_failure(run({"flow", a, b, "-o", "x.flo", "--iters=0"}), 2, {"--iters must be between"});
  expect_failure(run({"flow", a, b, "-o", "x.flo", "--corr", "fast"}), 2,
                 {"--corr must be one of auto|volume|onthefly"});
  expect_failure(run({"flow", a, b, "-o", "x.flo", "--model", "medium"}), 2,
                 {"--model must be one of large|small"});
  expect_failure(run({"flow", a, b, "-o", "x.flo", "--timing", "--timing"}), 2, {"given twice"});
  expect_failure(run({"devices", "extra"}), 2, {"unexpected argument 'extra'"});
  expect_failure(run({"golden"}), 2, {"record or check"});
  expect_failure(run({"golden", "replay", "d"}), 2, {"unknown golden subcommand"});
  expect_failure(run({"golden", "check"}), 2, {"missing argument DIR"});
  expect_failure(run({"golden", "record", path("g").string(), "--weights", w, "--inputs", a}), 2,
                 {"--inputs takes image pairs"});
}

TEST_F(CliTest, BadImagesAreReportedBeforeTheDeviceIsUsed) {
  const std::string w = small_weights().string();
  const std::string a = noise_png("a.png", 160, 128).string();
  const std::string other_size = noise_png("b.png", 168, 128).string();
  expect_failure(run({"flow", a, other_size, "-o", "x.flo", "--weights", w}), 1,
                 {"differ in size", "160x128", "168x128"});

  const std::string tiny = noise_png("tiny.png", 200, 100).string();
  expect_failure(run({"flow", tiny, tiny, "-o", "x.flo", "--weights", w}), 1,
                 {"200x100", "at least 128x128"});

  expect_failure(run({"flow", path("absent.png").string(), a, "-o", "x.flo", "--weights", w}), 1,
                 {"cannot read", "absent.png", "no such file"});

  std::ofstream(path("text.png")) << "this is not a PNG\n";
  expect_failure(run({"flow", a, path("text.png").string(), "-o", "x.flo", "--weights", w}), 1,
                 {"text.png", "not a decodable image"});
}

TEST_F(CliTest, BadWeightsAreReported) {
  const std::string a = noise_png("a.png", 128, 128).string();
  const std::string b = noise_png("b.png", 128, 128, 2).string();
  expect_failure(
      run({"flow", a, b, "-o", "x.flo", "--weights", path("absent.safetensors").string()}), 1,
      {"absent.safetensors"});

  // A header length of 16 followed by 16 bytes that are not JSON.
  std::ofstream(path("garbage.safetensors"), std::ios::binary)
      << std::string("\x10\0\0\0\0\0\0\0", 8) << "not json at all!";
  expect_failure(
      run({"flow", a, b, "-o", "x.flo", "--weights", path("garbage.safetensors").string()}), 1,
      {"cannot use weights", "garbage.safetensors"});

  // The first half of a valid file: the data section is cut short.
  const std::string whole = file_text(small_weights());
  std::ofstream(path("truncated.safetensors"), std::ios::binary)
      << whole.substr(0, whole.size() / 2);
  expect_failure(
      run({"flow", a, b, "-o", "x.flo", "--weights", path("truncated.safetensors").string()}), 1,
      {"cannot use weights", "truncated.safetensors"});

  // Small weights asked to be large: the message names both architectures (under a neutral
  // file name, so that "small" can only come from the message itself).
  fs::copy_file(small_weights(), path("w.safetensors"));
  const CliRun wrong = run({"flow", a, b, "-o", "x.flo", "--weights",
                            path("w.safetensors").string(), "--model", "large"});
  expect_failure(wrong, 1, {"--model large", "small"});
}

// $VKFLOW_WEIGHTS naming no file is an error (never a silent fall-back to another model), with
// the conversion advice. The lookup's order and its "none found" message are tested on the
// library's search itself in tests/api/default_weights_test.cpp.
TEST_F(CliTest, MissingDefaultWeightsExplainTheConversion) {
  const std::string a = noise_png("a.png", 128, 128).string();
  const std::string absent = path("nope.safetensors").string();
  expect_failure(run({"flow", a, a, "-o", path("x.flo").string()},
                     "env VKFLOW_WEIGHTS=" + shell_quoted(absent)),
                 1,
                 {"no --weights given", "VKFLOW_WEIGHTS is " + absent, "python3 -m weights.convert",
                  "--weights raft-small.safetensors"});
  EXPECT_FALSE(fs::exists(path("x.flo")));
}

// Which model a run used, seen in its flow: the built-in default (the trained RAFT-small of
// weights/) and the golden fixture's seeded random RAFT-small give very different flows.
TEST_F(CliTest, VkflowWeightsChoosesTheModelAndWeightsOptionOverridesIt) {
  const std::string a = noise_png("a.png", 128, 128).string();
  const std::string b = noise_png("b.png", 128, 128, 2).string();
  auto flow = [&](const std::string& name, const std::string& env,
                  const std::vector<std::string>& extra = {}) {
    std::vector<std::string> args = {"flow", a, b, "-o", path(name).string(), "--iters", "2"};
    args.insert(args.end(), extra.begin(), extra.end());
    const CliRun r = run(args, env);
    EXPECT_EQ(r.status, 0) << name << ": " << r.err;
    auto flo = io::read_flo(path(name));
    EXPECT_TRUE(flo.ok()) << name;
    return flo.ok() ? std::move(flo->uv) : std::vector<float>{};
  };
  auto max_diff = [](const std::vector<float>& x, const std::vector<float>& y) {
    if (x.empty() || x.size() != y.size()) return INFINITY;
    float m = 0;
    for (size_t i = 0; i < x.size(); ++i) m = std::max(m, std::abs(x[i] - y[i]));
    return m;
  };
  const std::string source_model = (testing::source_dir() / "weights/default.safetensors").string();
  const std::string small = small_weights().string();
  const auto built_in = flow("built_in.flo", "env -u VKFLOW_WEIGHTS");
  const auto variable_default =
      flow("variable_default.flo", "env VKFLOW_WEIGHTS=" + shell_quoted(source_model));
  const auto variable_small =
      flow("variable_small.flo", "env VKFLOW_WEIGHTS=" + shell_quoted(small));
  const auto option_small = flow(
      "option_small.flo", "env VKFLOW_WEIGHTS=" + shell_quoted(path("nope.safetensors").string()),
      {"--weights", small});
  // Same model, same device: the same flow up to float noise (1e-5 px).
  EXPECT_LE(max_diff(variable_default, built_in), 1e-5f) << "the built-in default is not weights/";
  EXPECT_LE(max_diff(variable_small, option_small), 1e-5f)
      << "--weights does not beat the variable";
  // The two models differ by far more than that (measured: over 1 px).
  EXPECT_GT(max_diff(variable_small, built_in), 0.1f) << "VKFLOW_WEIGHTS was not used";
}

TEST_F(CliTest, VolumeTooLargeForTheDeviceSuggestsOnTheFly) {
  // 1024×1024 -> a 128×128 grid: a 1 GiB level-0 volume, 268 M values. The device's limits
  // decide whether the refusal can be tested here (lavapipe binds at most 128 MiB per storage
  // buffer and 134 M values per texel buffer), never the run.
  constexpr uint64_t kVolumeValues = uint64_t{128 * 128} * (128 * 128);
  {
    const auto ctx = rt::Context::create();
    ASSERT_TRUE(ctx.ok()) << ctx.error().message;
    const auto& info = (*ctx)->info();
    if (info.max_storage_buffer_range >= kVolumeValues * sizeof(float) ||
        info.max_texel_buffer_elements >= kVolumeValues)
      GTEST_SKIP() << "this device holds a 1 GiB volume (a device property, not a failure)";
  }
  const std::string a = noise_png("big.png", 1024, 1024).string();
  const CliRun r = run({"flow", a, a, "-o", path("x.flo").string(), "--weights",
                        small_weights().string(), "--corr", "volume", "--iters", "1"});
  expect_failure(r, 1, {"1024x1024", "1024 MiB", "--corr onthefly"});
}

TEST_F(CliTest, MemoryBudgetIsEnforcedAndNamed) {
  const std::string a = noise_png("a.png", 128, 160).string();
  const std::vector<std::string> base = {
      "flow",    a,  a, "-o", path("x.flo").string(), "--weights", small_weights().string(),
      "--iters", "1"};
  auto with = [&](const std::string& mib) {
    auto args = base;
    args.insert(args.end(), {"--memory-budget", mib});
    return run(args);
  };
  // RAFT-small's weights alone take ~4 MiB as F32 on the device: 1 MiB cannot hold them.
  expect_failure(with("1"), 1, {"memory budget"});
  const CliRun fits = with("256");
  EXPECT_EQ(fits.status, 0) << fits.err;
  expect_failure(with("0"), 2, {"--memory-budget"});
}

TEST_F(CliTest, UnknownDeviceIsAnError) {
  const std::string a = noise_png("a.png", 128, 128).string();
  expect_failure(
      run({"flow", a, a, "-o", "x.flo", "--weights", small_weights().string(), "--device", "99"}),
      1, {"cannot open the Vulkan device '99'"});
}

TEST_F(CliTest, DevicesAreListed) {
  const CliRun r = run({"devices"});
  EXPECT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("0: "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("uuid "), std::string::npos) << r.out;
}

// The torchvision case of tests/golden: RAFT-small, seeded weights, 128×160, 12 iterations.
TEST_F(CliTest, FlowEqualsTorchvisionAndEveryOutputIsWritten) {
  const auto fixture = st::read_safetensors(golden_dir() / "raft_small_128x160.safetensors");
  ASSERT_TRUE(fixture.ok()) << fixture.error().message;
  const int height = 128, width = 160;
  for (const char* name : {"image1", "image2"}) {
    const st::Tensor* t = fixture->find(name);
    ASSERT_TRUE(t && t->bytes.size() == size_t{height} * width * 3) << name;
    io::Image image = io::make_image(width, height);
    image.rgb = t->bytes;
    ASSERT_TRUE(io::write_png(path(std::string(name) + ".png"), image).ok());
  }
  const CliRun r =
      run({"flow", path("image1.png").string(), path("image2.png").string(), "-o",
           path("out.flo").string(), "--kitti-png", path("out_kitti.png").string(), "--viz",
           path("viz.png").string(), "--figure", path("figure.png").string(), "--weights",
           small_weights().string(), "--model", "small", "--iters", "12", "--timing"});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("RAFT-small"), std::string::npos) << r.out;
  for (const char* stage :
       {"encoders", "correlation", "iteration 1 ", "iteration 12", "upsampling", "total"})
    EXPECT_NE(r.out.find(stage), std::string::npos) << stage << " not in: " << r.out;

  const auto expected = st::to_float32(*fixture->find("flow_up"), "flow_up");  // 1×2×H×W
  ASSERT_TRUE(expected.ok());
  const auto flo = io::read_flo(path("out.flo"));
  ASSERT_TRUE(flo.ok()) << flo.error().message;
  ASSERT_EQ(flo->width, width);
  ASSERT_EQ(flo->height, height);
  const size_t plane = size_t{height} * width;
  double max_diff = 0, max_kitti_diff = 0;
  const auto kitti = io::read_kitti_png(path("out_kitti.png"));
  ASSERT_TRUE(kitti.ok()) << kitti.error().message;
  for (size_t p = 0; p < plane; ++p)
    for (size_t c = 0; c < 2; ++c) {
      const double torch_value = (*expected)[c * plane + p];
      max_diff = std::max(max_diff, std::abs(flo->uv[2 * p + c] - torch_value));
      max_kitti_diff =
          std::max(max_kitti_diff, double{std::abs(kitti->uv[2 * p + c] - flo->uv[2 * p + c])});
    }
  // The engine matches torchvision to ~1e-5 px (float summation order); 1e-4 leaves margin.
  EXPECT_LE(max_diff, 1e-4);
  // KITTI PNGs store 1/64 px steps: rounding costs at most 1/128 px (+ float slack).
  EXPECT_LE(max_kitti_diff, 1.0 / 128 + 1e-6);

  const auto viz = io::read_image(path("viz.png"));
  ASSERT_TRUE(viz.ok());
  EXPECT_EQ(viz->width, width);
  EXPECT_EQ(viz->height, height);
  const auto figure = io::read_image(path("figure.png"));
  ASSERT_TRUE(figure.ok());
  EXPECT_EQ(figure->width, 2 * width);
  EXPECT_EQ(figure->height, 2 * height);
}

// Record on this device, check on it (passes), then tamper with an output and the weights.
TEST_F(CliTest, GoldenRecordThenCheckAndTamperedRecordingsFail) {
  const std::string dir = path("recording").string();
  const CliRun record =
      run({"golden", "record", dir, "--weights", small_weights().string(), "--iters", "3"});
  ASSERT_EQ(record.status, 0) << record.err;
  for (const char* file : {"manifest.json", "weights.safetensors", "case0_image1.png",
                           "case1_flow_low.flo", "case1_flow_full.flo"})
    EXPECT_TRUE(fs::exists(fs::path(dir) / file)) << file;

  const CliRun check = run({"golden", "check", dir});
  ASSERT_EQ(check.status, 0) << check.out << check.err;
  EXPECT_NE(check.out.find("synthetic_160x128"), std::string::npos) << check.out;
  EXPECT_NE(check.out.find("max |diff|"), std::string::npos) << check.out;
  EXPECT_NE(check.out.find("passed: 4 outputs"), std::string::npos) << check.out;

  // Shift one pixel of a recorded full-resolution flow by 0.01 px: over 1e-3, under 0.1.
  const fs::path flo = fs::path(dir) / "case0_flow_full.flo";
  auto recorded = io::read_flo(flo);
  ASSERT_TRUE(recorded.ok());
  recorded->uv[2 * 77] += 0.01f;
  ASSERT_TRUE(io::write_flo(flo, *recorded).ok());
  const CliRun tampered = run({"golden", "check", dir});
  EXPECT_EQ(tampered.status, 3) << tampered.out << tampered.err;
  EXPECT_NE(tampered.out.find("FAIL"), std::string::npos) << tampered.out;
  EXPECT_NE(tampered.err.find("1 of 4 outputs over the tolerance"), std::string::npos)
      << tampered.err;
  EXPECT_EQ(run({"golden", "check", dir, "--tolerance", "0.1"}).status, 0);

  // A different weights file is refused before anything runs.
  const fs::path weights = fs::path(dir) / "weights.safetensors";
  std::string bytes = file_text(weights);
  bytes[bytes.size() - 5] ^= 0x40;
  std::ofstream(weights, std::ios::binary | std::ios::trunc) << bytes;
  expect_failure(run({"golden", "check", dir}), 1, {"checksum"});

  expect_failure(run({"golden", "check", path("nothing-here").string()}), 1,
                 {"not a golden recording"});
}

// Given inputs instead of the synthetic pair, and both correlation modes agree.
TEST_F(CliTest, GoldenRecordOfGivenInputsChecksWithOnTheFlyCorrelation) {
  const std::string a = noise_png("a.png", 136, 128).string();
  const std::string b = noise_png("b.png", 136, 128, 2).string();
  const std::string dir = path("recording").string();
  const CliRun record = run({"golden", "record", dir, "--weights", small_weights().string(),
                             "--inputs", a, b, "--iters", "2", "--corr", "onthefly"});
  ASSERT_EQ(record.status, 0) << record.err;
  const std::string manifest = file_text(fs::path(dir) / "manifest.json");
  EXPECT_NE(manifest.find("\"onthefly\""), std::string::npos) << manifest;
  EXPECT_NE(manifest.find("\"a.png\""), std::string::npos) << manifest;
  const CliRun check = run({"golden", "check", dir});
  EXPECT_EQ(check.status, 0) << check.out << check.err;
  EXPECT_NE(check.out.find("passed: 2 outputs"), std::string::npos) << check.out;
}

}  // namespace
}  // namespace vkflow
