// Fisheye versions of pinhole pairs: zero flow, a camera rotation against its analytic
// fisheye flow, the sampling rules on a hand-checked case, and the photometric error of the
// shared real pairs before and after conversion.
#include <gtest/gtest.h>
#include <Eigen/Geometry>
#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <random>

#include "io_test_util.hpp"
#include "support/test_support.hpp"
#include "vkflow/io/camera.hpp"
#include "vkflow/io/datasets.hpp"

namespace vkflow::io {
namespace {

namespace fs = std::filesystem;

// A smooth colour pattern with some noise: every pixel differs, bilinear sampling matters.
Image pattern_image(int width, int height, uint32_t seed) {
  Image image = make_image(width, height);
  std::mt19937 rng(seed);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c)
        image.rgb[(static_cast<size_t>(y) * width + x) * 3 + c] = static_cast<uint8_t>(
            127 + 90 * std::sin(0.05 * (c + 1) * x + 0.03 * y) + static_cast<int>(rng() % 20));
  return image;
}

FisheyeCamera shared_camera(const std::string& relative, int width, int height) {
  auto camera = read_fisheye_calibration(testing::shared_dir() / "data/fisheye" / relative);
  EXPECT_TRUE(camera.ok()) << camera.error().message;
  auto resized = camera->resized(width, height);
  EXPECT_TRUE(resized.ok()) << resized.error().message;
  return std::move(resized).value();
}

// An undistorted "fisheye" (MEI with ξ = 0): a pinhole whose pixel grid is shifted by
// (shift_u, shift_v) against the source's, so every sample position is known in advance.
FisheyeCamera shifted_pinhole(const PinholeCamera& source, double shift_u, double shift_v) {
  MeiIntrinsics in;
  in.fx = source.fx;
  in.fy = source.fy;
  in.cx = source.cx - shift_u;
  in.cy = source.cy - shift_v;
  in.width = source.width;
  in.height = source.height;
  return FisheyeCamera(MeiCamera::create(in).value());
}

size_t count(const std::vector<uint8_t>& mask) {
  return static_cast<size_t>(std::count(mask.begin(), mask.end(), uint8_t{1}));
}

TEST(FisheyeConvert, ZeroFlowStaysExactlyZero) {
  VKFLOW_REQUIRE_SHARED("data/fisheye/woodscape/front.json");
  const Image first = pattern_image(320, 240, 1), second = pattern_image(320, 240, 2);
  const FlowField zero = make_flow_field(320, 240);
  const PinholeCamera pinhole = PinholeCamera::from_fov(320, 240, 90).value();
  for (const char* calibration : {"woodscape/front.json", "kitti360/kitti360_sample.json"}) {
    const FisheyeCamera fisheye = shared_camera(calibration, 400, 302);
    const auto out = convert_to_fisheye(first, second, zero, pinhole, fisheye);
    ASSERT_TRUE(out.ok()) << out.error().message;
    const size_t seen = count(out->sees_pinhole);
    std::printf("%s at 400x302: %zu pixels see the 90 deg pinhole image\n", calibration, seen);
    EXPECT_GT(seen, 10000u);
    EXPECT_LT(seen, 400u * 302u);
    for (size_t i = 0; i < out->sees_pinhole.size(); ++i) {
      ASSERT_EQ(out->flow.valid[i], out->sees_pinhole[i]) << "pixel " << i;
      ASSERT_EQ(out->flow.uv[2 * i], 0.f) << "pixel " << i;
      ASSERT_EQ(out->flow.uv[2 * i + 1], 0.f) << "pixel " << i;
      if (!out->sees_pinhole[i]) {
        for (int c = 0; c < 3; ++c) {
          ASSERT_EQ(out->image1.rgb[3 * i + c], 0) << "pixel " << i;
          ASSERT_EQ(out->image2.rgb[3 * i + c], 0) << "pixel " << i;
        }
      }
    }
  }
}

Eigen::Vector3d to_eigen(const Ray& r) {
  return {r.x, r.y, r.z};
}
Ray to_ray(const Eigen::Vector3d& v) {
  return {v.x(), v.y(), v.z()};
}

// The pinhole flow of a camera rotation R is K·R·K⁻¹·x̃ (projected) − x at any depth; the
// converted flow must match the rotation seen by the fisheye, project(R·unproject(p)) − p.
TEST(FisheyeConvert, CameraRotationGivesTheAnalyticFisheyeFlow) {
  VKFLOW_REQUIRE_SHARED("data/fisheye/synwoodscape/FV.json");
  const int width = 480, height = 360;
  const PinholeCamera pinhole = PinholeCamera::from_fov(width, height, 90).value();
  const Eigen::Matrix3d rotation =
      Eigen::AngleAxisd(2.0 * M_PI / 180, Eigen::Vector3d(0.3, 1.0, -0.2).normalized())
          .toRotationMatrix();
  FlowField rotation_flow = make_flow_field(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      const Eigen::Vector3d moved = rotation * Eigen::Vector3d((x - pinhole.cx) / pinhole.fx,
                                                               (y - pinhole.cy) / pinhole.fy, 1);
      const size_t i = static_cast<size_t>(y) * width + x;
      rotation_flow.uv[2 * i] =
          static_cast<float>(pinhole.fx * moved.x() / moved.z() + pinhole.cx - x);
      rotation_flow.uv[2 * i + 1] =
          static_cast<float>(pinhole.fy * moved.y() / moved.z() + pinhole.cy - y);
    }
  const Image image = pattern_image(width, height, 3);

  for (const char* calibration : {"synwoodscape/FV.json", "kitti360/kitti360_sample.json"}) {
    const FisheyeCamera fisheye = shared_camera(calibration, 640, 483);
    const auto out = convert_to_fisheye(image, image, rotation_flow, pinhole, fisheye);
    ASSERT_TRUE(out.ok()) << out.error().message;
    double worst = 0, sum = 0, largest_flow = 0;
    size_t compared = 0;
    for (int v = 0; v < fisheye.height(); ++v)
      for (int u = 0; u < fisheye.width(); ++u) {
        const size_t i = static_cast<size_t>(v) * fisheye.width() + u;
        if (!out->flow.valid[i]) continue;
        const Pixel p{static_cast<double>(u), static_cast<double>(v)};
        const auto target = fisheye.project(to_ray(rotation * to_eigen(*fisheye.unproject(p))));
        ASSERT_TRUE(target);
        const double du = target->u - u, dv = target->v - v;
        const double error = std::hypot(out->flow.uv[2 * i] - du, out->flow.uv[2 * i + 1] - dv);
        worst = std::max(worst, error);
        sum += error;
        largest_flow = std::max(largest_flow, std::hypot(du, dv));
        ++compared;
      }
    std::printf("%s, 2 deg rotation: %zu pixels, flow up to %.2f px, error max %.2e mean %.2e px\n",
                calibration, compared, largest_flow, worst, sum / static_cast<double>(compared));
    EXPECT_GT(compared, 40000u);
    // Not exact: bilinear sampling of the pinhole flow misses its curvature, |f″|/8 per axis.
    // Here |f″| ≈ 2α·|x|/f² ≈ 3e-4 /px² at the pinhole's edge, so ≤ 4e-5 px, shrunk by the
    // fisheye's smaller scale (measured: max 2.5e-5 px for FV, 2.8e-5 px for KITTI-360; float
    // storage adds ~1e-6). The bound leaves room for other rotations and sizes.
    EXPECT_LT(worst, 1e-3) << calibration;
  }
}

// With an undistorted target whose grid is shifted by a quarter pixel, every sample lies at
// x + 0.25: weights 0.75 and 0.25, which make the validity rule visible.
TEST(FisheyeConvert, SamplingFollowsTheBilinearAndHalfWeightRules) {
  const int width = 8, height = 6;
  const PinholeCamera pinhole = PinholeCamera::from_fov(width, height, 60).value();
  Image first = make_image(width, height), second = make_image(width, height, 9, 9, 9);
  FlowField flow = make_flow_field(width, height);
  auto at = [&](int x, int y) { return static_cast<size_t>(y) * width + x; };
  first.rgb[3 * at(2, 3)] = 100;
  first.rgb[3 * at(3, 3)] = 200;
  flow.uv[2 * at(2, 3)] = 1.0f;
  flow.uv[2 * at(2, 3) + 1] = -0.5f;
  flow.uv[2 * at(3, 3)] = 7.0f;
  flow.valid[at(3, 3)] = 0;
  flow.uv[2 * at(4, 3)] = 3.0f;

  const auto out =
      convert_to_fisheye(first, second, flow, pinhole, shifted_pinhole(pinhole, 0.25, 0));
  ASSERT_TRUE(out.ok()) << out.error().message;
  EXPECT_EQ(out->image1.rgb[3 * at(2, 3)], 125) << "0.75·100 + 0.25·200";
  EXPECT_EQ(out->image1.rgb[3 * at(1, 3)], 25) << "0.75·0 + 0.25·100";
  EXPECT_EQ(out->image2.rgb[3 * at(2, 3)], 9);
  // (2,3): its valid neighbour carries 0.75 > 0.5, and the mean is normalised over it alone.
  ASSERT_TRUE(out->flow.valid[at(2, 3)]);
  EXPECT_NEAR(out->flow.uv[2 * at(2, 3)], 1.0, 1e-6);
  EXPECT_NEAR(out->flow.uv[2 * at(2, 3) + 1], -0.5, 1e-6);
  // (3,3): only 0.25 of the weight is valid.
  EXPECT_FALSE(out->flow.valid[at(3, 3)]);
  EXPECT_TRUE(out->sees_pinhole[at(3, 3)]);
  EXPECT_NEAR(out->flow.uv[2 * at(1, 3)], 0.25 * 1.0 / 1.0, 1e-6)
      << "0.75·0 + 0.25·1 over full weight";
  // The last column samples x = W − 0.75, outside: black and invalid.
  EXPECT_FALSE(out->sees_pinhole[at(width - 1, 2)]);
  EXPECT_FALSE(out->flow.valid[at(width - 1, 2)]);
  EXPECT_EQ(out->image2.rgb[3 * at(width - 1, 2)], 0);
}

TEST(FisheyeConvert, BadInputsAreErrors) {
  const Image image = make_image(64, 48);
  const FlowField flow = make_flow_field(64, 48);
  const PinholeCamera pinhole = PinholeCamera::from_fov(64, 48, 90).value();
  const FisheyeCamera fisheye = shifted_pinhole(pinhole, 0, 0);
  const auto expect_invalid = [](const Result<FisheyeConversion>& r, const char* piece) {
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, ErrorCode::kInvalidArgument);
    EXPECT_NE(r.error().message.find(piece), std::string::npos) << r.error().message;
  };
  expect_invalid(convert_to_fisheye(image, make_image(64, 40), flow, pinhole, fisheye),
                 "images differ in size");
  expect_invalid(convert_to_fisheye(image, image, make_flow_field(32, 48), pinhole, fisheye),
                 "the flow is 32x48");
  expect_invalid(
      convert_to_fisheye(image, image, flow, PinholeCamera::from_fov(60, 48, 90).value(), fisheye),
      "pinhole camera is 60x48");
  PinholeCamera flat = pinhole;
  flat.fx = 0;
  expect_invalid(convert_to_fisheye(image, image, flow, flat, fisheye), "focal");
  Image broken = image;
  broken.rgb.pop_back();
  expect_invalid(convert_to_fisheye(broken, image, flow, pinhole, fisheye), "pixel data");

  FlowField all_invalid = make_flow_field(64, 48);
  std::fill(all_invalid.valid.begin(), all_invalid.valid.end(), uint8_t{0});
  const auto none = photometric_warp_error(image, image, all_invalid);
  ASSERT_FALSE(none.ok());
  EXPECT_NE(none.error().message.find("no pixel"), std::string::npos);
}

TEST(FisheyeConvert, WarpErrorSamplesTheTargetBilinearly) {
  Image from = make_image(4, 1), to = make_image(4, 1);
  for (int x = 0; x < 4; ++x) {
    to.rgb[3 * x] = static_cast<uint8_t>(40 * x);
    from.rgb[3 * x] = static_cast<uint8_t>(40 * x + 20);
  }
  FlowField flow = make_flow_field(4, 1);
  for (int x = 0; x < 4; ++x) flow.uv[2 * x] = 0.5f;
  // x = 0..2 land half-way to the next pixel (red error 0); x = 3 lands outside.
  auto error = photometric_warp_error(from, to, flow);
  ASSERT_TRUE(error.ok());
  EXPECT_EQ(error->pixels, 3u);
  EXPECT_DOUBLE_EQ(error->mean, 0.0);
  // The last column exactly: counted, with no neighbour past it.
  flow.uv[2 * 0] = 3.0f;
  error = photometric_warp_error(from, to, flow);
  ASSERT_TRUE(error.ok());
  EXPECT_EQ(error->pixels, 3u);
  EXPECT_NEAR(error->mean, (100 / 3.0) / 3, 1e-12) << "red 20 against 120, then two exact matches";
  // A target mask that excludes pixel 3 drops every target touching it (3.0 and 2.5).
  const std::vector<uint8_t> mask = {1, 1, 1, 0};
  error = photometric_warp_error(from, to, flow, &mask);
  ASSERT_TRUE(error.ok());
  EXPECT_EQ(error->pixels, 1u);
}

TEST(FisheyeConvert, WrittenFilesFollowTheirConventions) {
  testing::ScratchDir dir;
  const PinholeCamera pinhole = PinholeCamera::from_fov(8, 6, 60).value();
  FlowField flow = make_flow_field(8, 6);
  flow.valid[10] = 0;
  const auto out = convert_to_fisheye(make_image(8, 6, 50, 60, 70), make_image(8, 6), flow, pinhole,
                                      shifted_pinhole(pinhole, 0.25, 0));
  ASSERT_TRUE(out.ok());
  ASSERT_TRUE(write_fisheye_conversion(dir / "out", *out).ok());
  const auto flo = read_flo(dir / "out/flow.flo");
  ASSERT_TRUE(flo.ok());
  EXPECT_EQ(flo->valid, out->flow.valid) << "invalid pixels are written as unknown";
  const cv::Mat valid = cv::imread((dir / "out/valid.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat mask = cv::imread((dir / "out/mask.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(valid.type(), CV_8UC1);
  ASSERT_EQ(mask.type(), CV_8UC1);
  for (int i = 0; i < 48; ++i) {
    EXPECT_EQ(valid.at<uint8_t>(i / 8, i % 8), out->flow.valid[i] ? 255 : 0) << i;
    EXPECT_EQ(mask.at<uint8_t>(i / 8, i % 8), out->sees_pinhole[i] ? 255 : 0) << i;
  }
  const auto img1 = read_image(dir / "out/img1.png");
  ASSERT_TRUE(img1.ok());
  EXPECT_EQ(img1->rgb, out->image1.rgb);
}

// The converted pair warped by the converted flow should match about as well as the
// original pair warped by its own flow. It cannot match exactly: the fisheye resamples both
// frames (and rounds them to 8 bits), and at 1280x966 the FV camera's centre has 342 px/rad
// against Sintel's 512 (a 90 deg pinhole), so Sintel is shrunk and its texture sampled more
// coarsely, which raises the bilinear warping error; Middlebury (fx 210-320) is enlarged.
// Measured here: Sintel 1.16-1.35x the original, Middlebury 0.82-0.97x; with the camera at
// 1920x1449 (513 px/rad) Sintel's errors come within 4 % of the original's.
TEST(FisheyeConvert, RealPairsKeepTheirPhotometricConsistency) {
  VKFLOW_REQUIRE_SHARED("data/sintel/clean/alley_1/frame_0001.png");
  VKFLOW_REQUIRE_SHARED("data/middlebury/Venus/flow10.flo");
  VKFLOW_REQUIRE_SHARED("data/fisheye/synwoodscape/FV.json");
  const fs::path data = testing::shared_dir() / "data";
  std::vector<FlowSample> samples = sintel_samples(data / "sintel", "clean").value();
  std::erase_if(samples, [](const FlowSample& s) { return s.flow.empty(); });
  const std::vector<FlowSample> middlebury = middlebury_samples(data / "middlebury").value();
  samples.insert(samples.end(), middlebury.begin(), middlebury.end());
  ASSERT_GE(samples.size(), 8u);

  const FisheyeCamera fisheye = shared_camera("synwoodscape/FV.json", 1280, 966);
  for (const FlowSample& sample : samples) {
    const Image first = read_image(sample.image1).value();
    const Image second = read_image(sample.image2).value();
    const FlowField flow = read_ground_truth(sample).value();
    const PinholeCamera pinhole = PinholeCamera::from_fov(first.width, first.height, 90).value();
    const auto out = convert_to_fisheye(first, second, flow, pinhole, fisheye);
    ASSERT_TRUE(out.ok()) << out.error().message;
    const auto original = photometric_warp_error(first, second, flow);
    const auto converted =
        photometric_warp_error(out->image1, out->image2, out->flow, &out->sees_pinhole);
    // The same pixels with no motion: what the flow has to beat.
    FlowField still = make_flow_field(out->flow.width, out->flow.height);
    still.valid = out->flow.valid;
    const auto unmoved =
        photometric_warp_error(out->image1, out->image2, still, &out->sees_pinhole);
    ASSERT_TRUE(original.ok() && converted.ok() && unmoved.ok()) << sample.name;
    std::printf(
        "%-28s warp error original %6.3f (%6zu px), fisheye %6.3f (%6zu px), "
        "fisheye with zero flow %6.3f\n",
        sample.name.c_str(), original->mean, original->pixels, converted->mean, converted->pixels,
        unmoved->mean);
    EXPECT_LE(converted->mean, 1.5 * original->mean + 0.5) << sample.name;
    EXPECT_LT(converted->mean, unmoved->mean) << sample.name;
  }
}

}  // namespace
}  // namespace vkflow::io
