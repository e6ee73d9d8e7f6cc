// The fisheye models behind one interface, and the pinhole camera of the source data.
#include <cmath>
#include <numbers>
#include <string>

#include "io/camera_checks.hpp"
#include "vkflow/io/camera.hpp"

namespace vkflow::io {

std::optional<Pixel> FisheyeCamera::project(const Ray& ray) const {
  return std::visit([&](const auto& camera) { return camera.project(ray); }, model_);
}

std::optional<Ray> FisheyeCamera::unproject(const Pixel& pixel) const {
  return std::visit([&](const auto& camera) { return camera.unproject(pixel); }, model_);
}

Result<FisheyeCamera> FisheyeCamera::resized(int width, int height) const {
  return std::visit(
      [&](const auto& camera) -> Result<FisheyeCamera> {
        auto scaled = camera.resized(width, height);
        if (!scaled.ok()) return scaled.error();
        return FisheyeCamera(std::move(scaled).value());
      },
      model_);
}

int FisheyeCamera::width() const {
  return std::visit([](const auto& camera) { return camera.width(); }, model_);
}

int FisheyeCamera::height() const {
  return std::visit([](const auto& camera) { return camera.height(); }, model_);
}

const char* FisheyeCamera::model_name() const {
  return std::holds_alternative<RadialPolyCamera>(model_) ? "radial_poly" : "MEI";
}

Result<PinholeCamera> PinholeCamera::from_fov(int width, int height, double horizontal_fov_deg) {
  if (Status size = check_camera_size("pinhole camera", width, height); !size.ok())
    return size.error();
  if (!(horizontal_fov_deg > 0 && horizontal_fov_deg < 180))
    return Error{ErrorCode::kInvalidArgument,
                 "pinhole field of view must lie strictly between 0 and 180 degrees, got " +
                     std::to_string(horizontal_fov_deg)};
  const double half_fov = horizontal_fov_deg * std::numbers::pi / 360;
  const double focal = 0.5 * width / std::tan(half_fov);
  return PinholeCamera{focal, focal, 0.5 * (width - 1), 0.5 * (height - 1), width, height};
}

}  // namespace vkflow::io
