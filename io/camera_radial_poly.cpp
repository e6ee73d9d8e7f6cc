// The WoodScape radial_poly camera (docs/ARCHITECTURE.md §7).
#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "io/camera_checks.hpp"
#include "vkflow/io/camera.hpp"

namespace vkflow::io {
namespace {

constexpr double kPi = std::numbers::pi;

double polynomial_rho(const std::array<double, 4>& k, double t) {
  return t * (k[0] + t * (k[1] + t * (k[2] + t * k[3])));
}
double polynomial_rho_derivative(const std::array<double, 4>& k, double t) {
  return k[0] + t * (2 * k[1] + t * (3 * k[2] + t * 4 * k[3]));
}

// Real roots of a·t² + b·t + c in (lo, hi), ascending; a = b = 0 gives none.
std::vector<double> quadratic_roots_between(double a, double b, double c, double lo, double hi) {
  std::vector<double> roots;
  if (a == 0) {
    if (b != 0) roots.push_back(-c / b);
  } else {
    const double discriminant = b * b - 4 * a * c;
    if (discriminant >= 0) {
      // The stable form: no cancellation between -b and the square root.
      const double q = -0.5 * (b + std::copysign(std::sqrt(discriminant), b));
      roots.push_back(q / a);
      if (q != 0) roots.push_back(c / q);
    }
  }
  std::erase_if(roots, [&](double t) { return !(t > lo && t < hi); });
  std::sort(roots.begin(), roots.end());
  return roots;
}

// The first θ in (0, π] where ρ′(θ) ≤ 0, else π. Between consecutive roots of ρ″, ρ′ is
// monotonic, so a sign change there is bracketed and bisected; a ρ′ that only touches zero
// does so at a root of ρ″, which is a breakpoint and checked directly.
double first_non_increasing_angle(const std::array<double, 4>& k) {
  const auto derivative = [&](double t) { return polynomial_rho_derivative(k, t); };
  std::vector<double> breakpoints = {0.0};
  for (const double t : quadratic_roots_between(12 * k[3], 6 * k[2], 2 * k[1], 0.0, kPi))
    breakpoints.push_back(t);
  breakpoints.push_back(kPi);
  for (size_t i = 1; i < breakpoints.size(); ++i) {
    double lo = breakpoints[i - 1], hi = breakpoints[i];
    if (derivative(hi) > 0) continue;
    while (true) {
      const double mid = 0.5 * (lo + hi);
      if (mid <= lo || mid >= hi) break;
      (derivative(mid) > 0 ? lo : hi) = mid;
    }
    return hi;
  }
  return kPi;
}

}  // namespace

Result<RadialPolyCamera> RadialPolyCamera::create(const RadialPolyIntrinsics& in) {
  constexpr const char* kCamera = "radial_poly camera";
  if (Status size = check_camera_size(kCamera, in.width, in.height); !size.ok())
    return size.error();
  if (!all_finite({in.k[0], in.k[1], in.k[2], in.k[3], in.cx, in.cy, in.aspect_ratio}))
    return camera_error(kCamera, "non-finite parameter");
  if (!(in.k[0] > 0))
    return camera_error(
        kCamera, "k1 = " + std::to_string(in.k[0]) +
                     " must be positive (the polynomial must increase from the optical axis)");
  if (!(in.aspect_ratio > 0)) return camera_error(kCamera, "aspect_ratio must be positive");
  return RadialPolyCamera(in, first_non_increasing_angle(in.k));
}

double RadialPolyCamera::rho(double theta) const {
  return polynomial_rho(intrinsics_.k, theta);
}

std::optional<Pixel> RadialPolyCamera::project(const Ray& ray) const {
  if (!all_finite({ray.x, ray.y, ray.z})) return std::nullopt;
  const double chi = std::hypot(ray.x, ray.y);
  if (chi == 0) {
    // On the axis: forwards is the principal point; backwards (θ = π) has no direction.
    if (ray.z > 0) return Pixel{intrinsics_.cx, intrinsics_.cy};
    return std::nullopt;
  }
  const double theta = std::atan2(chi, ray.z);
  if (theta > theta_max_) return std::nullopt;
  const double r = rho(theta);
  return Pixel{r * ray.x / chi + intrinsics_.cx,
               r * ray.y / chi * intrinsics_.aspect_ratio + intrinsics_.cy};
}

std::optional<Ray> RadialPolyCamera::unproject(const Pixel& pixel) const {
  if (!all_finite({pixel.u, pixel.v})) return std::nullopt;
  const double du = pixel.u - intrinsics_.cx;
  const double dv = (pixel.v - intrinsics_.cy) / intrinsics_.aspect_ratio;
  const double target = std::hypot(du, dv);
  if (target == 0) return Ray{0, 0, 1};
  // ρ(π) itself would be the backward axis, which has no pixel either.
  const double limit = rho_max();
  if (target > limit || (theta_max_ >= kPi && target >= limit)) return std::nullopt;

  // Newton from ρ/k1, kept inside a bracket [lo, hi] of the monotonic range; a step that
  // leaves the bracket (or a flat derivative near θ_max) falls back to bisection.
  double lo = 0, hi = theta_max_;
  double theta = std::clamp(target / intrinsics_.k[0], lo, hi);
  for (int iteration = 0; iteration < 200; ++iteration) {
    const double residual = rho(theta) - target;
    if (residual == 0) break;
    (residual > 0 ? hi : lo) = theta;
    const double slope = polynomial_rho_derivative(intrinsics_.k, theta);
    double next = slope > 0 ? theta - residual / slope : lo - 1;
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - theta) <= 1e-15 * std::max(1.0, theta)) {
      theta = next;
      break;
    }
    theta = next;
  }
  const double s = std::sin(theta);
  return Ray{s * du / target, s * dv / target, std::cos(theta)};
}

Result<RadialPolyCamera> RadialPolyCamera::resized(int width, int height) const {
  // create() rejects a non-positive size before the parameters it scaled.
  const double sx = static_cast<double>(width) / intrinsics_.width;
  const double sy = static_cast<double>(height) / intrinsics_.height;
  RadialPolyIntrinsics scaled = intrinsics_;
  for (double& k : scaled.k) k *= sx;
  scaled.cx *= sx;
  scaled.cy *= sy;
  scaled.aspect_ratio *= sy / sx;
  scaled.width = width;
  scaled.height = height;
  return create(scaled);
}

}  // namespace vkflow::io
