// Camera models for fisheye work, and fisheye versions of pinhole data with exact flow.
//
// Camera frame: x right, y down, z forward. Pixels: u column, v row, integer values at pixel
// centres. Everything is computed in double. project() and unproject() never return garbage:
// a ray or pixel the model cannot map gives std::nullopt (NaN input included). A projected
// pixel may lie outside the image: the model, not the sensor, decides validity.
//
// The header is self-contained (no Eigen) so that users of the installed library need nothing
// beyond the standard library.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>
#include <vector>

#include "vkflow/error.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {

struct Pixel {
  double u = 0, v = 0;
};
// A direction; it need not be normalised.
struct Ray {
  double x = 0, y = 0, z = 0;
};

// --- WoodScape radial_poly (order 4) -------------------------------------------------------
//
// θ = atan2(√(X²+Y²), Z), ρ(θ) = k1θ + k2θ² + k3θ³ + k4θ⁴, u = ρ·X/χ + cx,
// v = ρ·Y/χ·aspect + cy with χ = √(X²+Y²). The model is used where ρ increases: up to θ_max,
// the first θ in (0, π] where ρ′(θ) ≤ 0 (π when there is none). Rays beyond θ_max, image
// points with ρ > ρ(θ_max), and a ray straight backwards (θ = π has no direction) are invalid.

struct RadialPolyIntrinsics {
  std::array<double, 4> k{};  // k1..k4, pixels per radian^i
  double cx = 0, cy = 0;      // principal point in pixels (not the JSON's offsets)
  double aspect_ratio = 1;
  int width = 0, height = 0;
};

class RadialPolyCamera {
 public:
  // kInvalidArgument unless every value is finite, k1 > 0 (ρ increasing at the axis),
  // aspect_ratio > 0 and the size positive.
  static Result<RadialPolyCamera> create(const RadialPolyIntrinsics& intrinsics);

  std::optional<Pixel> project(const Ray& ray) const;
  // The unit ray; the smallest θ ≥ 0 with ρ(θ) = ρ.
  std::optional<Ray> unproject(const Pixel& pixel) const;

  // The camera at another image size: with sx = width / W, sy = height / H,
  // k_i·sx, cx·sx, cy·sy, aspect·sy/sx.
  Result<RadialPolyCamera> resized(int width, int height) const;

  double rho(double theta) const;
  double theta_max() const { return theta_max_; }
  double rho_max() const { return rho(theta_max_); }
  const RadialPolyIntrinsics& intrinsics() const { return intrinsics_; }
  int width() const { return intrinsics_.width; }
  int height() const { return intrinsics_.height; }

 private:
  RadialPolyCamera(const RadialPolyIntrinsics& intrinsics, double theta_max)
      : intrinsics_(intrinsics), theta_max_(theta_max) {}

  RadialPolyIntrinsics intrinsics_;
  double theta_max_;
};

// --- MEI unified model (KITTI-360 fisheye cameras) -----------------------------------------
//
// Xs = X/|X|, m = (Xs.x, Xs.y)/(Xs.z + ξ), radial distortion 1 + k1r² + k2r⁴ and tangential
// (2p1xy + p2(r²+2x²), p1(r²+2y²) + 2p2xy), u = fx·x_d + cx, v = fy·y_d + cy. Valid where the
// map is one-to-one: Xs.z + ξ > 0, 1 + ξ·Xs.z ≥ 0 (the sphere's far side folds back for
// ξ > 1), and r below the first radius where the radial distortion stops increasing.

struct MeiIntrinsics {
  double xi = 0;
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0;
  double fx = 0, fy = 0;  // γ1, γ2
  double cx = 0, cy = 0;  // u0, v0
  int width = 0, height = 0;
};

class MeiCamera {
 public:
  // kInvalidArgument unless every value is finite, ξ ≥ 0, fx, fy > 0 and the size positive.
  static Result<MeiCamera> create(const MeiIntrinsics& intrinsics);

  std::optional<Pixel> project(const Ray& ray) const;
  // The unit ray. Undistorts by Newton iteration; invalid when it does not converge or the
  // point lies beyond the one-to-one region.
  std::optional<Ray> unproject(const Pixel& pixel) const;

  // fx·sx, fy·sy, cx·sx, cy·sy (the same convention as RadialPolyCamera::resized).
  Result<MeiCamera> resized(int width, int height) const;

  const MeiIntrinsics& intrinsics() const { return intrinsics_; }
  int width() const { return intrinsics_.width; }
  int height() const { return intrinsics_.height; }

 private:
  MeiCamera(const MeiIntrinsics& intrinsics, double max_radius_squared)
      : intrinsics_(intrinsics), max_radius_squared_(max_radius_squared) {}

  MeiIntrinsics intrinsics_;
  double max_radius_squared_;  // of the undistorted point m; infinity when unbounded
};

// Either model behind one interface (what the converter and the CLI take).
class FisheyeCamera {
 public:
  FisheyeCamera(RadialPolyCamera camera) : model_(std::move(camera)) {}
  FisheyeCamera(MeiCamera camera) : model_(std::move(camera)) {}

  std::optional<Pixel> project(const Ray& ray) const;
  std::optional<Ray> unproject(const Pixel& pixel) const;
  Result<FisheyeCamera> resized(int width, int height) const;
  int width() const;
  int height() const;
  const char* model_name() const;  // "radial_poly" / "MEI"
  const std::variant<RadialPolyCamera, MeiCamera>& model() const { return model_; }

 private:
  std::variant<RadialPolyCamera, MeiCamera> model_;
};

// --- Calibration files ----------------------------------------------------------------------

struct Extrinsics {
  std::array<double, 4> quaternion{};  // as stored in the file (its order is not interpreted)
  std::array<double, 3> translation{};
};

struct WoodScapeCalibration {
  RadialPolyCamera camera;
  Extrinsics extrinsics;
  std::string name;  // "FV", ...; empty when the file has none
};

// WoodScape / SynWoodScape JSON: "intrinsic" {k1..k4, cx_offset, cy_offset, aspect_ratio,
// width, height, model "radial_poly", poly_order 4} and "extrinsic" {quaternion, translation
// (SynWoodScape: "translation used in CARLA (CARLA reference)")}; cx = cx_offset + W/2 − 0.5,
// cy = cy_offset + H/2 − 0.5. kFormat naming the file and the field for invalid JSON, a missing
// or mistyped field, another model or a rejected calibration (k1 ≤ 0); kIo when unreadable.
Result<WoodScapeCalibration> decode_woodscape_calibration(std::string_view json_text,
                                                          std::string_view name = "<memory>");
Result<WoodScapeCalibration> read_woodscape_calibration(const std::filesystem::path& path);

// KITTI-360 MEI parameters as JSON: "cam_params" {xi, k1, k2, p1, p2, fx, fy, cx, cy,
// camera_model "MEI"}; the image size from cam_params "image_width"/"image_height" when
// present, else KITTI-360's fisheye size, 1400x1400. Errors as above.
Result<MeiCamera> decode_kitti360_calibration(std::string_view json_text,
                                              std::string_view name = "<memory>");

// Either kind, told apart by content ("intrinsic" or "cam_params").
Result<FisheyeCamera> decode_fisheye_calibration(std::string_view json_text,
                                                 std::string_view name = "<memory>");
Result<FisheyeCamera> read_fisheye_calibration(const std::filesystem::path& path);

// --- Pinhole --------------------------------------------------------------------------------

struct PinholeCamera {
  double fx = 0, fy = 0, cx = 0, cy = 0;
  int width = 0, height = 0;

  // fx = fy = (W/2)/tan(fov/2), cx = (W − 1)/2, cy = (H − 1)/2; kInvalidArgument unless
  // 0 < fov < 180 and the size is positive.
  static Result<PinholeCamera> from_fov(int width, int height, double horizontal_fov_deg);
};

// --- Fisheye versions of pinhole data -------------------------------------------------------
//
// Both cameras share the optical centre and axis. For each fisheye pixel p: r = unproject(p)
// (invalid unless it succeeds with r.z > 1e-9), pinhole point x = (fx·r.x/r.z + cx,
// fy·r.y/r.z + cy); p sees the pinhole image when 0 ≤ x ≤ W−1 and 0 ≤ y ≤ H−1, else it is
// black in both frames and its flow invalid. Images: bilinear at x, rounded half away from
// zero. Flow: bilinear over the neighbours with non-zero weight that are valid, normalised by
// their weight, valid when that weight is > 0.5. Then x′ = x + f(x) and the flow is
// project(K⁻¹x̃′) − project(K⁻¹x̃): the second term is p up to the round trip (< 1e-9 px)
// and makes zero flow exactly zero.

struct FisheyeConversion {
  Image image1, image2;
  FlowField flow;
  std::vector<uint8_t> sees_pinhole;  // per pixel, 1 where the ray hits the pinhole image
};

// kInvalidArgument for inconsistent or differently sized inputs, a pinhole camera whose size
// differs from the images', or non-positive / non-finite focal lengths; kTooLarge when the
// fisheye camera has more than kMaxImagePixels pixels (image_io.hpp).
Result<FisheyeConversion> convert_to_fisheye(const Image& image1, const Image& image2,
                                             const FlowField& flow, const PinholeCamera& pinhole,
                                             const FisheyeCamera& fisheye);

// DIR/img1.png, img2.png, flow.flo (invalid pixels as unknown), valid.png and mask.png
// (grayscale, 255 = valid flow / sees the pinhole image, else 0). DIR is created.
Status write_fisheye_conversion(const std::filesystem::path& dir,
                                const FisheyeConversion& conversion);

// --- Photometric check of a flow ------------------------------------------------------------

struct WarpError {
  double mean = 0;    // mean |from(p) − to(p + f(p))| over channels and counted pixels, 0..255
  size_t pixels = 0;  // pixels counted
};

// Counts the pixels with valid flow whose target p + f(p) lies inside `to` (bilinear); with
// `target_mask` (one entry per pixel of `to`), only targets whose non-zero-weight neighbours
// are all set. kInvalidArgument for inconsistent or differently sized inputs, or when no
// pixel counts.
Result<WarpError> photometric_warp_error(const Image& from, const Image& to, const FlowField& flow,
                                         const std::vector<uint8_t>* target_mask = nullptr);

}  // namespace vkflow::io
