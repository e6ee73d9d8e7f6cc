// The MEI unified camera model (C. Mei, P. Rives 2007) as KITTI-360 calibrates its fisheyes.
#include <Eigen/Dense>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "io/camera_checks.hpp"
#include "vkflow/io/camera.hpp"

namespace vkflow::io {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();
constexpr int kMaxUndistortIterations = 50;
// In normalised image units; γ ≈ 1300 px makes this ~1e-10 px.
constexpr double kUndistortTolerance = 1e-13;

// The largest r² of the undistorted point the model maps one-to-one.
double max_radius_squared(const MeiIntrinsics& in) {
  // Lifting to the sphere needs 1 + (1 − ξ²)r² ≥ 0: the far side folds back for ξ > 1.
  double limit = in.xi > 1 ? 1 / (in.xi * in.xi - 1) : kInfinity;
  // r·(1 + k1r² + k2r⁴) increases while 1 + 3k1 s + 5k2 s² > 0 (s = r²).
  const double a = 5 * in.k2, b = 3 * in.k1;
  if (a == 0) {
    if (b < 0) limit = std::min(limit, -1 / b);
  } else {
    const double discriminant = b * b - 4 * a;
    if (discriminant >= 0) {
      for (const double sign : {-1.0, 1.0}) {
        const double s = (-b + sign * std::sqrt(discriminant)) / (2 * a);
        if (s > 0) limit = std::min(limit, s);
      }
    }
  }
  return limit;
}

Eigen::Vector2d distort(const MeiIntrinsics& in, const Eigen::Vector2d& m) {
  const double x = m.x(), y = m.y(), r2 = m.squaredNorm();
  const double radial = 1 + r2 * (in.k1 + r2 * in.k2);
  return {x * radial + 2 * in.p1 * x * y + in.p2 * (r2 + 2 * x * x),
          y * radial + in.p1 * (r2 + 2 * y * y) + 2 * in.p2 * x * y};
}

Eigen::Matrix2d distort_jacobian(const MeiIntrinsics& in, const Eigen::Vector2d& m) {
  const double x = m.x(), y = m.y(), r2 = m.squaredNorm();
  const double radial = 1 + r2 * (in.k1 + r2 * in.k2);
  const double radial_slope = 2 * (in.k1 + 2 * in.k2 * r2);  // d(radial)/dx = slope·x
  Eigen::Matrix2d j;
  j(0, 0) = radial + radial_slope * x * x + 2 * in.p1 * y + 6 * in.p2 * x;
  j(0, 1) = radial_slope * x * y + 2 * in.p1 * x + 2 * in.p2 * y;
  j(1, 0) = radial_slope * x * y + 2 * in.p1 * x + 2 * in.p2 * y;
  j(1, 1) = radial + radial_slope * y * y + 6 * in.p1 * y + 2 * in.p2 * x;
  return j;
}

}  // namespace

Result<MeiCamera> MeiCamera::create(const MeiIntrinsics& in) {
  constexpr const char* kCamera = "MEI camera";
  if (Status size = check_camera_size(kCamera, in.width, in.height); !size.ok())
    return size.error();
  if (!all_finite({in.xi, in.k1, in.k2, in.p1, in.p2, in.fx, in.fy, in.cx, in.cy}))
    return camera_error(kCamera, "non-finite parameter");
  if (!(in.xi >= 0)) return camera_error(kCamera, "xi must be non-negative");
  if (!(in.fx > 0 && in.fy > 0)) return camera_error(kCamera, "fx and fy must be positive");
  return MeiCamera(in, max_radius_squared(in));
}

std::optional<Pixel> MeiCamera::project(const Ray& ray) const {
  const MeiIntrinsics& in = intrinsics_;
  if (!all_finite({ray.x, ray.y, ray.z})) return std::nullopt;
  const Eigen::Vector3d point(ray.x, ray.y, ray.z);
  const double norm = point.norm();
  if (!(norm > 0) || !std::isfinite(norm)) return std::nullopt;
  const Eigen::Vector3d on_sphere = point / norm;
  const double denominator = on_sphere.z() + in.xi;
  if (!(denominator > 0) || 1 + in.xi * on_sphere.z() < 0) return std::nullopt;
  const Eigen::Vector2d m = on_sphere.head<2>() / denominator;
  if (m.squaredNorm() > max_radius_squared_) return std::nullopt;
  const Eigen::Vector2d d = distort(in, m);
  return Pixel{in.fx * d.x() + in.cx, in.fy * d.y() + in.cy};
}

std::optional<Ray> MeiCamera::unproject(const Pixel& pixel) const {
  const MeiIntrinsics& in = intrinsics_;
  if (!all_finite({pixel.u, pixel.v})) return std::nullopt;
  const Eigen::Vector2d distorted((pixel.u - in.cx) / in.fx, (pixel.v - in.cy) / in.fy);

  Eigen::Vector2d m = distorted;
  bool converged = false;
  for (int iteration = 0; iteration < kMaxUndistortIterations; ++iteration) {
    const Eigen::Vector2d residual = distort(in, m) - distorted;
    if (!residual.allFinite()) return std::nullopt;
    if (residual.norm() <= kUndistortTolerance * std::max(1.0, distorted.norm())) {
      converged = true;
      break;
    }
    const Eigen::Matrix2d jacobian = distort_jacobian(in, m);
    if (!(std::abs(jacobian.determinant()) > 1e-12)) return std::nullopt;
    m -= jacobian.inverse() * residual;
  }
  if (!converged) return std::nullopt;

  const double r2 = m.squaredNorm();
  if (r2 > max_radius_squared_) return std::nullopt;
  const double root_argument = 1 + (1 - in.xi * in.xi) * r2;
  if (root_argument < 0) return std::nullopt;
  const double z = (in.xi + std::sqrt(root_argument)) / (1 + r2);
  return Ray{z * m.x(), z * m.y(), z - in.xi};
}

Result<MeiCamera> MeiCamera::resized(int width, int height) const {
  // create() rejects a non-positive size before the parameters it scaled.
  const double sx = static_cast<double>(width) / intrinsics_.width;
  const double sy = static_cast<double>(height) / intrinsics_.height;
  MeiIntrinsics scaled = intrinsics_;
  scaled.fx *= sx;
  scaled.cx *= sx;
  scaled.fy *= sy;
  scaled.cy *= sy;
  scaled.width = width;
  scaled.height = height;
  return create(scaled);
}

}  // namespace vkflow::io
