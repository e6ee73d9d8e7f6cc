// `vkflow fisheye-convert` and `vkflow flow-direction` end to end: the files written equal the
// library's conversion, data sets keep their sample names, the direction of a real flow is
// found, and every bad input gives a message and a non-zero status.
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include <random>

#include "tool_runner.hpp"
#include "vkflow/io/camera.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow {
namespace {

namespace fs = std::filesystem;
using testing::ToolTest;

fs::path fisheye_data(const std::string& relative) {
  return testing::shared_dir() / "data/fisheye" / relative;
}
fs::path sintel(const std::string& relative) {
  return testing::shared_dir() / "data/sintel" / relative;
}

class FisheyeCli : public ToolTest {
 protected:
  // A noise pair and a flow with invalid pixels, written as PNG and .flo.
  void write_pinhole_inputs(int width, int height) {
    for (const uint32_t seed : {1u, 2u}) {
      ASSERT_TRUE(io::write_png(path("img" + std::to_string(seed) + ".png"),
                                testing::noise_image(width, height, seed))
                      .ok());
    }
    io::FlowField flow = io::make_flow_field(width, height);
    for (size_t i = 0; i < flow.valid.size(); ++i) {
      flow.uv[2 * i] = static_cast<float>(i % 13) * 0.5f - 3;
      flow.uv[2 * i + 1] = static_cast<float>(i % 7) * 0.25f - 1;
      flow.valid[i] = i % 11 == 0 ? 0 : 1;
    }
    ASSERT_TRUE(io::write_flo(path("flow.flo"), flow).ok());
  }

  std::vector<std::string> inputs() const {
    return {path("img1.png").string(), path("img2.png").string(), path("flow.flo").string()};
  }

  // fisheye-convert OPTIONS -o <test dir>/OUT with the inputs (or `files`).
  std::vector<std::string> convert_command(const std::vector<std::string>& options,
                                           const std::string& out,
                                           std::vector<std::string> files = {}) const {
    std::vector<std::string> args = {"fisheye-convert"};
    args.insert(args.end(), options.begin(), options.end());
    args.insert(args.end(), {"-o", path(out).string()});
    if (files.empty()) files = inputs();
    args.insert(args.end(), files.begin(), files.end());
    return args;
  }

  // The conversion the library makes of the same inputs.
  io::FisheyeConversion expected(const fs::path& calibration, int width, int height,
                                 const io::PinholeCamera& pinhole) const {
    const auto camera = io::read_fisheye_calibration(calibration)->resized(width, height);
    return io::convert_to_fisheye(*io::read_image(path("img1.png")),
                                  *io::read_image(path("img2.png")),
                                  *io::read_flo(path("flow.flo")), pinhole, *camera)
        .value();
  }

  // OUT's five files against the library's conversion.
  void expect_outputs(const fs::path& out, const io::FisheyeConversion& want) const {
    const auto img1 = io::read_image(out / "img1.png");
    const auto img2 = io::read_image(out / "img2.png");
    const auto flow = io::read_flo(out / "flow.flo");
    ASSERT_TRUE(img1.ok() && img2.ok() && flow.ok());
    EXPECT_EQ(img1->rgb, want.image1.rgb);
    EXPECT_EQ(img2->rgb, want.image2.rgb);
    EXPECT_EQ(flow->valid, want.flow.valid);
    EXPECT_EQ(flow->uv, want.flow.uv);  // invalid pixels read back as 0, as stored
    for (const auto& [name, flags] :
         {std::pair{"valid.png", &want.flow.valid}, std::pair{"mask.png", &want.sees_pinhole}}) {
      const cv::Mat gray = cv::imread((out / name).string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(gray.type(), CV_8UC1) << name;
      ASSERT_EQ(gray.total(), flags->size()) << name;
      for (size_t i = 0; i < flags->size(); ++i)
        ASSERT_EQ(gray.data[i], (*flags)[i] ? 255 : 0) << name << " pixel " << i;
    }
  }
};

TEST_F(FisheyeCli, HelpDescribesBothCommands) {
  EXPECT_NE(run({"help"}).out.find("fisheye-convert"), std::string::npos);
  const auto help = run({"fisheye-convert", "--help"});
  EXPECT_EQ(help.status, 0);
  EXPECT_NE(help.out.find("--pinhole-fov"), std::string::npos);
  EXPECT_NE(help.out.find("mask.png"), std::string::npos);
  EXPECT_NE(run({"help", "flow-direction"}).out.find("undecided"), std::string::npos);
}

TEST_F(FisheyeCli, ConvertWritesTheLibrarysConversion) {
  VKFLOW_REQUIRE_SHARED("data/fisheye/woodscape/front.json");
  write_pinhole_inputs(200, 150);
  const fs::path calibration = fisheye_data("woodscape/front.json");
  const auto r = run(convert_command(
      {"--camera", calibration.string(), "--size", "320x241", "--pinhole-fov", "100"}, "out"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("radial_poly fisheye 320x241"), std::string::npos) << r.out;
  expect_outputs(path("out"), expected(calibration, 320, 241,
                                       io::PinholeCamera::from_fov(200, 150, 100).value()));

  // Explicit intrinsics, the MEI camera at a quarter of its size, and the default 90 deg.
  const fs::path kitti = fisheye_data("kitti360/kitti360_sample.json");
  const auto mei = run(convert_command(
      {"--camera", kitti.string(), "--size", "350x350", "--pinhole", "120,110.5,99.5,70"}, "mei"));
  ASSERT_EQ(mei.status, 0) << mei.err;
  EXPECT_NE(mei.out.find("MEI fisheye 350x350"), std::string::npos) << mei.out;
  expect_outputs(path("mei"),
                 expected(kitti, 350, 350, io::PinholeCamera{120, 110.5, 99.5, 70, 200, 150}));

  ASSERT_EQ(run(convert_command({"--camera", calibration.string()}, "full")).status, 0);
  expect_outputs(path("full"), expected(calibration, 1280, 966,
                                        io::PinholeCamera::from_fov(200, 150, 90).value()));
}

TEST_F(FisheyeCli, DatasetsKeepTheirSampleNames) {
  VKFLOW_REQUIRE_SHARED("data/middlebury/Venus/flow10.flo");
  VKFLOW_REQUIRE_SHARED("data/fisheye/synwoodscape/FV.json");
  const std::string camera = fisheye_data("synwoodscape/FV.json").string();
  const auto r = run({"fisheye-convert", "--camera", camera, "--size", "320x241", "--dataset",
                      "middlebury", (testing::shared_dir() / "data/middlebury").string(), "--limit",
                      "2", "-o", path("out").string()});
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("converted 2 samples"), std::string::npos) << r.out;
  EXPECT_NE(r.err.find("[2/2] Grove2"), std::string::npos) << r.err;
  for (const char* name : {"Dimetrodon", "Grove2"})
    for (const char* file : {"img1.png", "img2.png", "flow.flo", "valid.png", "mask.png"})
      EXPECT_TRUE(fs::exists(path("out") / name / file)) << name << "/" << file;
  EXPECT_FALSE(fs::exists(path("out/RubberWhale")));

  // Sintel: both passes, names with their folders; pairs without ground truth are left out.
  const auto s = run({"fisheye-convert", "--camera", camera, "--size", "320x241", "--dataset",
                      "sintel", sintel("").string(), "-o", path("sintel").string()});
  ASSERT_EQ(s.status, 0) << s.err;
  EXPECT_NE(s.out.find("converted 8 samples"), std::string::npos) << s.out;
  EXPECT_TRUE(fs::exists(path("sintel/final/cave_2/frame_0002/flow.flo")));
  EXPECT_FALSE(fs::exists(path("sintel/clean/cave_2/frame_0001")));
}

TEST_F(FisheyeCli, BadInputsAreClearErrors) {
  VKFLOW_REQUIRE_SHARED("data/fisheye/woodscape/front.json");
  write_pinhole_inputs(200, 150);
  const std::string camera = fisheye_data("woodscape/front.json").string();
  const auto convert = [&](const std::vector<std::string>& options,
                           const std::vector<std::string>& files = {}) {
    return run(convert_command(options, "out", files));
  };
  const std::vector<std::string> with_camera = {"--camera", camera};

  expect_failure(convert(with_camera, {path("nope.png").string(), path("img2.png").string(),
                                       path("flow.flo").string()}),
                 1, {"nope.png"});
  ASSERT_TRUE(io::write_flo(path("small.flo"), io::make_flow_field(200, 100)).ok());
  expect_failure(convert(with_camera, {path("img1.png").string(), path("img2.png").string(),
                                       path("small.flo").string()}),
                 1, {"small.flo is 200x100, the images 200x150"});
  std::ofstream(path("broken.json")) << "{\"intrinsic\": {";
  expect_failure(convert({"--camera", path("broken.json").string()}), 1,
                 {"bad calibration", "broken.json", "not valid JSON"});
  std::string other = testing::file_text(camera);
  other.replace(other.find("radial_poly"), 11, "equidistant");
  std::ofstream(path("other.json")) << other;
  expect_failure(convert({"--camera", path("other.json").string()}), 1,
                 {"other.json", "intrinsic.model", "equidistant"});
  expect_failure(convert({"--camera", path("missing.json").string()}), 1, {"missing.json"});
  // (A negative value needs the --name=VALUE form: "-5" alone reads as an option.)
  for (const char* fov :
       {"--pinhole-fov=0", "--pinhole-fov=180", "--pinhole-fov=-5", "--pinhole-fov=250"})
    expect_failure(convert({"--camera", camera, fov}), 2,
                   {"--pinhole-fov must lie strictly between 0 and 180"});
  expect_failure(convert({"--camera", camera, "--pinhole-fov", "wide"}), 2, {"expects a number"});
  expect_failure(convert({"--camera", camera, "--pinhole-fov", "90", "--pinhole", "1,1,1,1"}), 2,
                 {"either --pinhole or --pinhole-fov"});
  expect_failure(convert({"--camera", camera, "--pinhole", "100,100,50"}), 2, {"four numbers"});
  expect_failure(convert({"--camera", camera, "--pinhole", "0,100,50,50"}), 2, {"positive"});
  expect_failure(convert({"--camera", camera, "--size", "320"}), 2, {"WIDTHxHEIGHT"});
  expect_failure(convert({"--camera", camera, "--size", "0x10"}), 2, {"--size sides"});
  expect_failure(convert({}), 2, {"missing --camera"});
  expect_failure(convert(with_camera, {path("img1.png").string()}), 2,
                 {"missing arguments IMG2, FLOW"});
  expect_failure(run({"fisheye-convert", "--camera", camera, "img1", "img2", "flow"}), 2,
                 {"missing -o OUTDIR"});
  expect_failure(convert({"--camera", camera, "--limit", "3"}), 2, {"--limit goes with --dataset"});
  expect_failure(run({"fisheye-convert", "--camera", camera, "--dataset", "sintel", "-o", "x"}), 2,
                 {"--dataset expects NAME ROOT"});
  expect_failure(
      run({"fisheye-convert", "--camera", camera, "--dataset", "things", dir_.string(), "-o", "x"}),
      1, {"unknown dataset 'things'"});
  expect_failure(run({"fisheye-convert", "--camera", camera, "--dataset", "middlebury",
                      path("empty").string(), "-o", "x"}),
                 1, {"empty"});
}

TEST_F(FisheyeCli, FlowDirectionOfARealPair) {
  VKFLOW_REQUIRE_SHARED("data/sintel/flow/alley_1/frame_0001.flo");
  const std::string frame1 = sintel("clean/alley_1/frame_0001.png").string();
  const std::string frame2 = sintel("clean/alley_1/frame_0002.png").string();
  const std::string flow = sintel("flow/alley_1/frame_0001.flo").string();
  const auto forward = run({"flow-direction", frame1, frame2, flow});
  ASSERT_EQ(forward.status, 0) << forward.err;
  std::printf("%s", forward.out.c_str());
  EXPECT_NE(forward.out.find("verdict: forward"), std::string::npos) << forward.out;
  const auto backward = run({"flow-direction", frame2, frame1, flow});
  ASSERT_EQ(backward.status, 0) << backward.err;
  EXPECT_NE(backward.out.find("verdict: backward"), std::string::npos) << backward.out;
  // Zero flow between a frame and itself supports both directions equally.
  ASSERT_TRUE(io::write_flo(path("zero.flo"), io::make_flow_field(1024, 436)).ok());
  const auto same = run({"flow-direction", frame1, frame1, path("zero.flo").string()});
  EXPECT_NE(same.out.find("verdict: undecided"), std::string::npos) << same.out;

  ASSERT_TRUE(io::write_flo(path("small.flo"), io::make_flow_field(100, 100)).ok());
  expect_failure(run({"flow-direction", frame1, frame2, path("small.flo").string()}), 1,
                 {"small.flo is 100x100"});
  expect_failure(run({"flow-direction", frame1, frame2}), 2, {"missing argument FLOW"});
}

}  // namespace
}  // namespace vkflow
