// Calibration files: WoodScape / SynWoodScape radial_poly JSON and KITTI-360 MEI JSON.
#include <nlohmann/json.hpp>

#include <cmath>
#include <string>

#include "vkflow/io/camera.hpp"
#include "vkflow/io/file_bytes.hpp"

namespace vkflow::io {
namespace {

using json = nlohmann::json;

// KITTI-360's fisheye images (image_02, image_03); its MEI parameters leave the size out.
constexpr int kKitti360FisheyeSide = 1400;

// Reads the fields of one JSON object; every error names the file and the field's path.
class FieldReader {
 public:
  FieldReader(const json& object, std::string file, std::string path)
      : object_(object), file_(std::move(file)), path_(std::move(path)) {}

  bool has(const std::string& key) const { return object_.contains(key); }

  const json& member(const std::string& key) const {
    const auto it = object_.find(key);
    if (it == object_.end()) problem(key, "missing field");
    return *it;
  }

  FieldReader object(const std::string& key) const {
    const json& value = member(key);
    if (!value.is_object()) problem(key, "must be an object");
    return FieldReader(value, file_, qualified(key));
  }

  double number(const std::string& key) const {
    const json& value = member(key);
    if (!value.is_number()) problem(key, "must be a number");
    const double number = value.get<double>();
    if (!std::isfinite(number)) problem(key, "must be finite");
    return number;
  }

  // Sizes are stored as 966.0 in WoodScape: any number with an integral value is accepted.
  int positive_integer(const std::string& key) const {
    const double value = number(key);
    if (!(value >= 1 && value <= kMaxFlowSide && value == std::floor(value)))
      problem(key, "must be a positive integer up to " + std::to_string(kMaxFlowSide));
    return static_cast<int>(value);
  }

  std::string string(const std::string& key) const {
    const json& value = member(key);
    if (!value.is_string()) problem(key, "must be a string");
    return value.get<std::string>();
  }

  template <size_t N>
  std::array<double, N> numbers(const std::string& key) const {
    const json& value = member(key);
    if (!value.is_array() || value.size() != N)
      problem(key, "must be an array of " + std::to_string(N) + " numbers");
    std::array<double, N> out{};
    for (size_t i = 0; i < N; ++i) {
      if (!value[i].is_number()) problem(key, "must be an array of numbers");
      out[i] = value[i].get<double>();
    }
    return out;
  }

  [[noreturn]] void problem(const std::string& key, const std::string& what) const {
    fail(ErrorCode::kFormat, file_ + ": field \"" + qualified(key) + "\": " + what);
  }

 private:
  std::string qualified(const std::string& key) const {
    return path_.empty() ? key : path_ + "." + key;
  }

  const json& object_;
  std::string file_, path_;
};

json parse_object(std::string_view text, const std::string& name) {
  json parsed = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (parsed.is_discarded()) fail(ErrorCode::kFormat, name + ": not valid JSON");
  if (!parsed.is_object()) fail(ErrorCode::kFormat, name + ": not a JSON object");
  return parsed;
}

// A calibration the models reject is a bad file, not a bad argument.
template <class Camera>
Camera accept(Result<Camera> camera, const std::string& name) {
  if (!camera.ok()) fail(ErrorCode::kFormat, name + ": " + camera.error().message);
  return std::move(camera).value();
}

WoodScapeCalibration woodscape_from(const json& document, const std::string& name) {
  const FieldReader root(document, name, "");
  const FieldReader intrinsic = root.object("intrinsic");
  const std::string model = intrinsic.string("model");
  if (model != "radial_poly")
    intrinsic.problem("model", "is \"" + model + "\", expected \"radial_poly\"");
  if (intrinsic.number("poly_order") != 4) intrinsic.problem("poly_order", "must be 4");

  RadialPolyIntrinsics in;
  in.k = {intrinsic.number("k1"), intrinsic.number("k2"), intrinsic.number("k3"),
          intrinsic.number("k4")};
  in.width = intrinsic.positive_integer("width");
  in.height = intrinsic.positive_integer("height");
  in.cx = intrinsic.number("cx_offset") + in.width / 2.0 - 0.5;
  in.cy = intrinsic.number("cy_offset") + in.height / 2.0 - 0.5;
  in.aspect_ratio = intrinsic.number("aspect_ratio");

  const FieldReader extrinsic = root.object("extrinsic");
  Extrinsics pose;
  pose.quaternion = extrinsic.numbers<4>("quaternion");
  // SynWoodScape names the translation after its CARLA frame.
  static const char* const kTranslationKeys[] = {"translation",
                                                 "translation used in CARLA (CARLA reference)"};
  bool found = false;
  for (const char* key : kTranslationKeys) {
    if (!extrinsic.has(key)) continue;
    pose.translation = extrinsic.numbers<3>(key);
    found = true;
    break;
  }
  if (!found) extrinsic.problem("translation", "missing field");

  std::string camera_name;
  if (root.has("name")) camera_name = root.string("name");
  return WoodScapeCalibration{accept(RadialPolyCamera::create(in), name), pose, camera_name};
}

MeiCamera kitti360_from(const json& document, const std::string& name) {
  const FieldReader params = FieldReader(document, name, "").object("cam_params");
  const std::string model = params.string("camera_model");
  if (model != "MEI") params.problem("camera_model", "is \"" + model + "\", expected \"MEI\"");
  MeiIntrinsics in;
  in.xi = params.number("xi");
  in.k1 = params.number("k1");
  in.k2 = params.number("k2");
  in.p1 = params.number("p1");
  in.p2 = params.number("p2");
  in.fx = params.number("fx");
  in.fy = params.number("fy");
  in.cx = params.number("cx");
  in.cy = params.number("cy");
  const bool sized = params.has("image_width") || params.has("image_height");
  in.width = sized ? params.positive_integer("image_width") : kKitti360FisheyeSide;
  in.height = sized ? params.positive_integer("image_height") : kKitti360FisheyeSide;
  return accept(MeiCamera::create(in), name);
}

Result<std::string> read_text(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes.ok()) return bytes.error();
  return std::string(bytes->begin(), bytes->end());
}

}  // namespace

Result<WoodScapeCalibration> decode_woodscape_calibration(std::string_view json_text,
                                                          std::string_view name) {
  return capture([&] {
    const std::string label(name);
    return woodscape_from(parse_object(json_text, label), label);
  });
}

Result<WoodScapeCalibration> read_woodscape_calibration(const std::filesystem::path& path) {
  const auto text = read_text(path);
  if (!text.ok()) return text.error();
  return decode_woodscape_calibration(*text, path.string());
}

Result<MeiCamera> decode_kitti360_calibration(std::string_view json_text, std::string_view name) {
  return capture([&] {
    const std::string label(name);
    return kitti360_from(parse_object(json_text, label), label);
  });
}

Result<FisheyeCamera> decode_fisheye_calibration(std::string_view json_text,
                                                 std::string_view name) {
  return capture([&] {
    const std::string label(name);
    const json document = parse_object(json_text, label);
    if (document.contains("intrinsic"))
      return FisheyeCamera(woodscape_from(document, label).camera);
    if (document.contains("cam_params")) return FisheyeCamera(kitti360_from(document, label));
    fail(ErrorCode::kFormat, label +
                                 ": neither a WoodScape calibration (no field \"intrinsic\") nor "
                                 "a KITTI-360 MEI one (no field \"cam_params\")");
  });
}

Result<FisheyeCamera> read_fisheye_calibration(const std::filesystem::path& path) {
  const auto text = read_text(path);
  if (!text.ok()) return text.error();
  return decode_fisheye_calibration(*text, path.string());
}

}  // namespace vkflow::io
