// The fisheye camera models: round trips over every shared calibration, the field of view
// each implies, resizing, the calibration readers, and every kind of invalid input.
#include "vkflow/io/camera.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <sstream>

#include "support/test_support.hpp"

namespace vkflow::io {
namespace {

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDegreesPerRadian = 180 / std::numbers::pi;

struct SharedCalibration {
  const char* path;  // under ../shared/data/fisheye
  // Stated by this test (computed from the calibration, see FieldOfViewOfEachCalibration):
  double horizontal_fov_deg;   // between the first and last pixel of the principal row
  double max_field_angle_deg;  // the largest angle from the axis of any valid pixel
};

// WoodScape's cameras see ~190 deg across the principal row, and their image corners see
// 110-113 deg off the axis (the corners lie outside the lens's image circle, but the
// polynomial still maps them). KITTI-360's MEI camera is bounded by the fold of the unit
// sphere at acos(-1/xi) = 116.83 deg, which its image circle reaches.
const SharedCalibration kCalibrations[] = {
    {"woodscape/front.json", 189.652, 112.906},
    {"synwoodscape/FV.json", 188.347, 110.554},
    {"synwoodscape/MVL.json", 186.942, 109.447},
    {"synwoodscape/MVR.json", 188.012, 109.888},
    {"synwoodscape/RV.json", 187.825, 110.340},
    {"kitti360/kitti360_sample.json", 197.997, 116.830},
};

FisheyeCamera load(const SharedCalibration& calibration) {
  auto camera = read_fisheye_calibration(testing::shared_dir() / "data/fisheye" / calibration.path);
  if (!camera.ok()) ADD_FAILURE() << camera.error().message;
  return std::move(camera).value();
}

#define REQUIRE_FISHEYE_DATA() VKFLOW_REQUIRE_SHARED("data/fisheye/kitti360/kitti360_sample.json")

double field_angle_deg(const Ray& ray) {
  return std::acos(ray.z / std::sqrt(ray.x * ray.x + ray.y * ray.y + ray.z * ray.z)) *
         kDegreesPerRadian;
}

double angle_between(const Ray& a, const Ray& b) {
  const double dot = a.x * b.x + a.y * b.y + a.z * b.z;
  const double cross_x = a.y * b.z - a.z * b.y, cross_y = a.z * b.x - a.x * b.z,
               cross_z = a.x * b.y - a.y * b.x;
  return std::atan2(std::sqrt(cross_x * cross_x + cross_y * cross_y + cross_z * cross_z), dot);
}

Pixel principal_point(const FisheyeCamera& camera) {
  if (const auto* poly = std::get_if<RadialPolyCamera>(&camera.model()))
    return {poly->intrinsics().cx, poly->intrinsics().cy};
  const auto& mei = std::get<MeiCamera>(camera.model()).intrinsics();
  return {mei.cx, mei.cy};
}

TEST(Camera, PixelRoundTripOverTheWholeValidImageOfEveryCalibration) {
  REQUIRE_FISHEYE_DATA();
  for (const auto& calibration : kCalibrations) {
    const FisheyeCamera camera = load(calibration);
    double worst = 0;
    size_t valid = 0, total = 0;
    // Every 2nd pixel centre and, between them, off-centre points.
    for (const double offset : {0.0, 0.37}) {
      for (double v = offset; v <= camera.height() - 1; v += 2) {
        for (double u = offset; u <= camera.width() - 1; u += 2) {
          ++total;
          const auto ray = camera.unproject({u, v});
          if (!ray) continue;
          ++valid;
          const auto back = camera.project(*ray);
          ASSERT_TRUE(back) << calibration.path << " at " << u << "," << v;
          worst = std::max(worst, std::hypot(back->u - u, back->v - v));
        }
      }
    }
    std::printf("%-30s %s: %zu of %zu grid points valid, worst round trip %.2e px\n",
                calibration.path, camera.model_name(), valid, total, worst);
    EXPECT_LT(worst, 1e-6) << calibration.path;
    if (camera.model_name() == std::string("radial_poly"))
      EXPECT_EQ(valid, total) << "every pixel of a WoodScape image lies inside ρ(θ_max)";
    else  // The MEI model's one-to-one region is a disc that leaves the corners out.
      EXPECT_GT(valid, total * 3 / 4) << calibration.path;
  }
}

TEST(Camera, RayRoundTripOverTheFieldOfViewOfEveryCalibration) {
  REQUIRE_FISHEYE_DATA();
  for (const auto& calibration : kCalibrations) {
    const FisheyeCamera camera = load(calibration);
    double worst = 0;
    int projected = 0;
    for (double theta_deg = 0; theta_deg <= calibration.max_field_angle_deg; theta_deg += 0.5) {
      for (double phi = 0; phi < 2 * std::numbers::pi; phi += 0.05) {
        const double theta = theta_deg / kDegreesPerRadian;
        const Ray ray{std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                      std::cos(theta)};
        const auto pixel = camera.project(ray);
        if (!pixel) continue;
        ++projected;
        const auto back = camera.unproject(*pixel);
        ASSERT_TRUE(back) << calibration.path << " theta " << theta_deg << " phi " << phi;
        worst = std::max(worst, angle_between(ray, *back));
      }
    }
    std::printf("%-30s worst ray round trip %.2e rad over %d rays\n", calibration.path, worst,
                projected);
    EXPECT_GT(projected, 1000);
    EXPECT_LT(worst, 1e-9) << calibration.path;
  }
}

// The field of view each calibration implies, stated in kCalibrations.
TEST(Camera, FieldOfViewOfEachCalibration) {
  REQUIRE_FISHEYE_DATA();
  for (const auto& calibration : kCalibrations) {
    const FisheyeCamera camera = load(calibration);
    const Pixel centre = principal_point(camera);
    const auto left = camera.unproject({0, centre.v});
    const auto right = camera.unproject({camera.width() - 1.0, centre.v});
    ASSERT_TRUE(left && right) << calibration.path;
    const double horizontal = field_angle_deg(*left) + field_angle_deg(*right);
    double max_angle = 0;
    for (int v = 0; v < camera.height(); ++v)
      for (int u = 0; u < camera.width(); ++u)
        if (const auto ray = camera.unproject({static_cast<double>(u), static_cast<double>(v)}))
          max_angle = std::max(max_angle, field_angle_deg(*ray));
    std::printf("%-30s horizontal FOV %.3f deg, largest field angle %.3f deg (full %.3f deg)\n",
                calibration.path, horizontal, max_angle, 2 * max_angle);
    EXPECT_NEAR(horizontal, calibration.horizontal_fov_deg, 0.01) << calibration.path;
    EXPECT_NEAR(max_angle, calibration.max_field_angle_deg, 0.01) << calibration.path;
  }
}

RadialPolyCamera poly_camera(std::array<double, 4> k) {
  RadialPolyIntrinsics in;
  in.k = k;
  in.cx = 639.5;
  in.cy = 482.5;
  in.width = 1280;
  in.height = 966;
  auto camera = RadialPolyCamera::create(in);
  EXPECT_TRUE(camera.ok()) << camera.error().message;
  return std::move(camera).value();
}

Ray at_angle(double theta) {
  return {std::sin(theta), 0, std::cos(theta)};
}

TEST(Camera, InvalidRaysAndPixelsGiveNoResult) {
  const RadialPolyCamera camera = poly_camera({339.749, -31.988, 48.275, -7.201});  // WoodScape
  EXPECT_EQ(camera.theta_max(), std::numbers::pi) << "this polynomial increases up to π";
  EXPECT_FALSE(camera.project({0, 0, -1})) << "straight backwards has no direction";
  EXPECT_FALSE(camera.project({0, 0, 0}));
  EXPECT_FALSE(camera.project({kNaN, 0, 1}));
  EXPECT_FALSE(camera.project({0, std::numeric_limits<double>::infinity(), 1}));
  EXPECT_FALSE(camera.unproject({kNaN, 10}));
  EXPECT_FALSE(camera.unproject({10, kNaN}));
  // Beyond the image circle ρ(θ_max) = ρ(π) ≈ 1548 px.
  EXPECT_NEAR(camera.rho_max(), 1548.0, 1.0);
  EXPECT_TRUE(camera.unproject({639.5 + camera.rho_max() - 1, 482.5}));
  EXPECT_FALSE(camera.unproject({639.5 + camera.rho_max() + 1e-6, 482.5}));
  EXPECT_FALSE(camera.unproject({1e300, 1e300}));
  // A ray behind the camera within θ_max is a valid point of the model, but outside the image.
  const auto behind = camera.project(at_angle(2.5));
  ASSERT_TRUE(behind);
  EXPECT_GT(behind->u, camera.width());
  const auto axis = camera.project({0, 0, 5});
  ASSERT_TRUE(axis);
  EXPECT_EQ(axis->u, 639.5);
  EXPECT_EQ(axis->v, 482.5);

  // The MEI half needs a calibration from ../shared: missing, it fails under CI=true and skips
  // otherwise; present, it must parse (a parser regression is a failure, never a skip).
  const std::string mei_file = "data/fisheye/kitti360/kitti360_sample.json";
  VKFLOW_REQUIRE_SHARED(mei_file);
  auto mei = read_fisheye_calibration(testing::shared_dir() / mei_file);
  ASSERT_TRUE(mei.ok()) << mei.error().message;
  // ξ ≈ 2.213: the unit sphere folds back at cos θ = −1/ξ (θ ≈ 116.8°).
  EXPECT_TRUE(mei->project(at_angle(116.0 / kDegreesPerRadian)));
  EXPECT_FALSE(mei->project(at_angle(117.5 / kDegreesPerRadian)));
  EXPECT_FALSE(mei->project({0, 0, -1}));
  EXPECT_FALSE(mei->project({kNaN, 0, 1}));
  EXPECT_FALSE(mei->unproject({0, 0})) << "the image corner lies beyond the one-to-one disc";
  EXPECT_FALSE(mei->unproject({kNaN, 700}));
  EXPECT_TRUE(mei->unproject({700, 700}));
}

TEST(Camera, NonMonotonicPolynomialIsCutAtItsTurningPoint) {
  // ρ′ = 300 − 150θ² turns at θ = √2; ρ(√2) = 200√2.
  const RadialPolyCamera camera = poly_camera({300, 0, -50, 0});
  EXPECT_NEAR(camera.theta_max(), std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(camera.rho_max(), 200 * std::sqrt(2.0), 1e-9);
  EXPECT_TRUE(camera.project(at_angle(1.40)));
  EXPECT_FALSE(camera.project(at_angle(1.43))) << "past θ_max the polynomial folds back";
  EXPECT_FALSE(camera.project(at_angle(2.0)));
  // Pixels past ρ(θ_max) have no ray; those before come back on the increasing branch.
  EXPECT_FALSE(camera.unproject({639.5 + 283, 482.5}));
  const auto ray = camera.unproject({639.5 + 282, 482.5});
  ASSERT_TRUE(ray);
  EXPECT_LT(std::acos(ray->z), camera.theta_max());
  EXPECT_NEAR(camera.rho(std::acos(ray->z)), 282, 1e-9);

  // A derivative that only touches zero: ρ′ = 30(θ − 1.5)².
  const RadialPolyCamera touching = poly_camera({67.5, -45, 10, 0});
  // ρ′ is within rounding of zero for |θ − 1.5| < ~1e-8, and the cut falls there.
  EXPECT_NEAR(touching.theta_max(), 1.5, 1e-6);
  EXPECT_FALSE(touching.project(at_angle(1.6)));
  const auto near_turn = touching.unproject({639.5 + touching.rho(1.49), 482.5});
  ASSERT_TRUE(near_turn);
  EXPECT_NEAR(std::acos(near_turn->z), 1.49, 1e-9);
}

TEST(Camera, NonPositiveK1AndBadParametersAreRejected) {
  RadialPolyIntrinsics in;
  in.k = {0, 1, 1, 1};
  in.width = in.height = 100;
  for (const double k1 : {0.0, -5.0, kNaN}) {
    in.k[0] = k1;
    const auto camera = RadialPolyCamera::create(in);
    ASSERT_FALSE(camera.ok()) << k1;
    EXPECT_EQ(camera.error().code, ErrorCode::kInvalidArgument);
  }
  in.k[0] = 300;
  in.aspect_ratio = 0;
  EXPECT_FALSE(RadialPolyCamera::create(in).ok());
  in.aspect_ratio = 1;
  in.width = 0;
  EXPECT_FALSE(RadialPolyCamera::create(in).ok());

  MeiIntrinsics mei;
  mei.fx = mei.fy = 100;
  mei.width = mei.height = 100;
  EXPECT_TRUE(MeiCamera::create(mei).ok());
  mei.xi = -0.1;
  EXPECT_FALSE(MeiCamera::create(mei).ok());
  mei.xi = 1;
  mei.fy = 0;
  EXPECT_FALSE(MeiCamera::create(mei).ok());
}

TEST(Camera, ResizeScalesEveryPixelByTheSizeRatio) {
  REQUIRE_FISHEYE_DATA();
  for (const auto& calibration : kCalibrations) {
    const FisheyeCamera camera = load(calibration);
    const int width = 500, height = 300;
    const double sx = 500.0 / camera.width(), sy = 300.0 / camera.height();
    const auto small = camera.resized(width, height);
    ASSERT_TRUE(small.ok()) << small.error().message;
    EXPECT_EQ(small->width(), width);
    EXPECT_EQ(small->height(), height);
    for (const Ray ray : {Ray{0.3, -0.2, 1}, Ray{-1, 0.5, 0.2}, Ray{0, 0, 1}}) {
      const auto big = camera.project(ray);
      const auto scaled = small->project(ray);
      ASSERT_TRUE(big && scaled);
      EXPECT_NEAR(scaled->u, big->u * sx, 1e-9) << calibration.path;
      EXPECT_NEAR(scaled->v, big->v * sy, 1e-9) << calibration.path;
    }
  }
  // The formulas themselves: k·sx, cx·sx, cy·sy, aspect·sy/sx.
  const RadialPolyCamera camera = poly_camera({300, -20, 10, -1});
  const auto half = camera.resized(640, 322);
  ASSERT_TRUE(half.ok());
  const RadialPolyIntrinsics& in = half->intrinsics();
  EXPECT_DOUBLE_EQ(in.k[0], 150);
  EXPECT_DOUBLE_EQ(in.k[3], -0.5);
  EXPECT_DOUBLE_EQ(in.cx, 639.5 / 2);
  EXPECT_DOUBLE_EQ(in.cy, 482.5 / 3);
  EXPECT_DOUBLE_EQ(in.aspect_ratio, (1.0 / 3) / 0.5);
  EXPECT_FALSE(camera.resized(0, 10).ok());
}

TEST(Camera, PinholeFromFieldOfView) {
  const auto pinhole = PinholeCamera::from_fov(1024, 436, 90);
  ASSERT_TRUE(pinhole.ok());
  EXPECT_NEAR(pinhole->fx, 512, 1e-9);
  EXPECT_EQ(pinhole->fy, pinhole->fx);
  EXPECT_EQ(pinhole->cx, 511.5);
  EXPECT_EQ(pinhole->cy, 217.5);
  for (const double fov : {0.0, -10.0, 180.0, 200.0, kNaN})
    EXPECT_EQ(PinholeCamera::from_fov(100, 100, fov).error().code, ErrorCode::kInvalidArgument)
        << fov;
  EXPECT_FALSE(PinholeCamera::from_fov(0, 100, 90).ok());
}

std::string slurp(const fs::path& path) {
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Expects kFormat with every piece in the message.
template <class T>
void expect_format_error(const Result<T>& result, std::initializer_list<const char*> pieces) {
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.error().code, ErrorCode::kFormat) << result.error().message;
  for (const char* piece : pieces)
    EXPECT_NE(result.error().message.find(piece), std::string::npos)
        << "'" << piece << "' not in: " << result.error().message;
}

// `text` with the first occurrence of `from` replaced by `to`.
std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

TEST(Camera, CalibrationFilesAreReadWithTheirExtrinsics) {
  REQUIRE_FISHEYE_DATA();
  const fs::path dir = testing::shared_dir() / "data/fisheye";
  const auto front = read_woodscape_calibration(dir / "woodscape/front.json");
  ASSERT_TRUE(front.ok()) << front.error().message;
  EXPECT_EQ(front->name, "FV");
  EXPECT_DOUBLE_EQ(front->camera.intrinsics().k[0], 339.749);
  EXPECT_DOUBLE_EQ(front->camera.intrinsics().cx, 3.942 + 640 - 0.5);
  EXPECT_DOUBLE_EQ(front->camera.intrinsics().cy, -3.093 + 483 - 0.5);
  EXPECT_DOUBLE_EQ(front->extrinsics.translation[0], 3.7484);
  EXPECT_DOUBLE_EQ(front->extrinsics.quaternion[3], -0.3890121040340926);

  // SynWoodScape's translation key.
  const auto rear = read_woodscape_calibration(dir / "synwoodscape/RV.json");
  ASSERT_TRUE(rear.ok()) << rear.error().message;
  EXPECT_EQ(rear->name, "RV");
  EXPECT_NE(rear->extrinsics.translation, (std::array<double, 3>{}));

  const auto kitti = read_fisheye_calibration(dir / "kitti360/kitti360_sample.json");
  ASSERT_TRUE(kitti.ok()) << kitti.error().message;
  EXPECT_STREQ(kitti->model_name(), "MEI");
  EXPECT_EQ(kitti->width(), 1400);
  const auto& mei = std::get<MeiCamera>(kitti->model()).intrinsics();
  EXPECT_DOUBLE_EQ(mei.xi, 2.2134047507854890);
  EXPECT_DOUBLE_EQ(mei.cy, 7.0576498308221585e+02);
}

TEST(Camera, BadCalibrationFilesNameTheFileAndTheField) {
  REQUIRE_FISHEYE_DATA();
  const fs::path dir = testing::shared_dir() / "data/fisheye";
  const std::string woodscape = slurp(dir / "woodscape/front.json");
  const std::string kitti = slurp(dir / "kitti360/kitti360_sample.json");

  expect_format_error(decode_fisheye_calibration("{\"intrinsic\": ", "cal.json"),
                      {"cal.json", "not valid JSON"});
  expect_format_error(decode_fisheye_calibration("[1, 2]", "cal.json"), {"not a JSON object"});
  expect_format_error(decode_fisheye_calibration("{\"a\": 1}", "cal.json"),
                      {"cal.json", "intrinsic", "cam_params"});
  expect_format_error(decode_fisheye_calibration(replaced(woodscape, "\"k3\"", "\"k9\""), "f.json"),
                      {"f.json", "\"intrinsic.k3\"", "missing"});
  expect_format_error(
      decode_fisheye_calibration(replaced(woodscape, "\"radial_poly\"", "\"equidistant\""), "f"),
      {"intrinsic.model", "equidistant", "radial_poly"});
  expect_format_error(decode_fisheye_calibration(
                          replaced(woodscape, "\"poly_order\": 4", "\"poly_order\": 5"), "f"),
                      {"intrinsic.poly_order"});
  expect_format_error(decode_fisheye_calibration(replaced(woodscape, "966.0", "\"966\""), "f"),
                      {"intrinsic.height"});
  expect_format_error(decode_fisheye_calibration(replaced(woodscape, "966.0", "966.5"), "f"),
                      {"intrinsic.height", "integer"});
  expect_format_error(decode_fisheye_calibration(replaced(woodscape, "339.749", "-339.749"), "f"),
                      {"f:", "k1", "positive"});
  expect_format_error(
      decode_fisheye_calibration(replaced(woodscape, "\"translation\"", "\"t\""), "f"),
      {"extrinsic.translation"});
  expect_format_error(
      decode_woodscape_calibration(replaced(woodscape, "\"quaternion\"", "\"q\""), "f"),
      {"extrinsic.quaternion"});
  expect_format_error(decode_fisheye_calibration(replaced(kitti, "\"xi\"", "\"chi\""), "k.json"),
                      {"k.json", "cam_params.xi", "missing"});
  expect_format_error(decode_fisheye_calibration(replaced(kitti, "\"MEI\"", "\"KB\""), "k"),
                      {"cam_params.camera_model", "KB"});
  expect_format_error(decode_kitti360_calibration(woodscape, "w"), {"cam_params", "missing"});

  const auto missing = read_fisheye_calibration("/nonexistent/cal.json");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, ErrorCode::kIo);
  EXPECT_NE(missing.error().message.find("/nonexistent/cal.json"), std::string::npos);
}

}  // namespace
}  // namespace vkflow::io
