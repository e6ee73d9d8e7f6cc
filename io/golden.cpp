// Golden recordings (include/vkflow/io/golden.hpp): record a model's outputs on fixed inputs,
// read a recording back with every path and size checked, and compare a device against it.
// `vkflow golden` and the Python package's vkflow.golden are thin front ends over this file.
#include "vkflow/io/golden.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <system_error>
#include <type_traits>
#include <utility>

#include "vkflow/io/file_bytes.hpp"

namespace vkflow::io {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kManifest = "manifest.json";
constexpr const char* kWeightsFile = "weights.safetensors";
constexpr OutputResolution kResolutions[] = {OutputResolution::kLow, OutputResolution::kFull};

const char* output_name(OutputResolution resolution) {
  return resolution == OutputResolution::kLow ? "flow_low" : "flow_full";
}

// A failure with `context` in front of its message (its code and hint kept).
template <class T>
T unwrap_in(Result<T> result, const std::string& context) {
  if (!result.ok())
    fail(result.error().code, context + ": " + result.error().message, result.error().hint);
  if constexpr (!std::is_void_v<T>) return std::move(result).value();
}

// FNV-1a over the weights: detects a swapped or damaged weights file, not an attack.
std::string fnv1a64_hex(std::span<const uint8_t> bytes) {
  uint64_t hash = 0xcbf29ce484222325ull;
  for (const uint8_t b : bytes) hash = (hash ^ b) * 0x100000001b3ull;
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(hash));
  return text;
}

// Integer hash → [0, 1): the synthetic pair is the same on every machine and compiler.
float lattice_value(uint32_t x, uint32_t y, uint32_t channel, uint32_t octave) {
  uint32_t h = x * 0x8da6b343u ^ y * 0xd8163841u ^ channel * 0xcb1ab31fu ^ octave * 0x165667b1u;
  h ^= h >> 15;
  h *= 0x2c1b3c6du;
  h ^= h >> 12;
  h *= 0x297a2d39u;
  h ^= h >> 15;
  return static_cast<float>(h >> 8) / 16777216.f;
}

// Smooth value noise with detail at 32, 8 and 2 px, sampled at canvas pixel (x, y).
float texture_at(int x, int y, int channel) {
  constexpr int kCells[] = {32, 8, 2};
  constexpr float kWeights[] = {0.5f, 0.3f, 0.2f};
  float value = 0;
  for (int octave = 0; octave < 3; ++octave) {
    const int cell = kCells[octave];
    const int cx = x / cell, cy = y / cell;
    const float fx = static_cast<float>(x % cell) / static_cast<float>(cell);
    const float fy = static_cast<float>(y % cell) / static_cast<float>(cell);
    const auto at = [&](int dx, int dy) {
      return lattice_value(static_cast<uint32_t>(cx + dx), static_cast<uint32_t>(cy + dy),
                           static_cast<uint32_t>(channel), static_cast<uint32_t>(octave));
    };
    const float top = at(0, 0) + (at(1, 0) - at(0, 0)) * fx;
    const float bottom = at(0, 1) + (at(1, 1) - at(0, 1)) * fx;
    value += kWeights[octave] * (top + (bottom - top) * fy);
  }
  return value;
}

// A textured pair whose content moves by (3, -2) px from the first image to the second.
std::pair<Image, Image> synthetic_pair(int width, int height) {
  constexpr int kShiftX = 3, kShiftY = -2, kMargin = 8;
  Image first = make_image(width, height), second = make_image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x)
      for (int c = 0; c < 3; ++c) {
        const size_t i = (static_cast<size_t>(y) * width + x) * 3 + c;
        const auto sample = [&](int sx, int sy) {
          return static_cast<uint8_t>(std::lround(texture_at(sx, sy, c) * 255.f));
        };
        first.rgb[i] = sample(x + kMargin, y + kMargin);
        second.rgb[i] = sample(x + kMargin - kShiftX, y + kMargin - kShiftY);
      }
  return {std::move(first), std::move(second)};
}

json read_manifest(const fs::path& dir) {
  const auto bytes = unwrap_in(read_file_bytes(dir / kManifest), "not a golden recording");
  json manifest = json::parse(bytes.begin(), bytes.end(), nullptr, /*allow_exceptions=*/false);
  if (manifest.is_discarded() || !manifest.is_object())
    fail(ErrorCode::kFormat, (dir / kManifest).string() + ": not valid JSON");
  if (manifest.value("format", "") != kGoldenFormat)
    fail(ErrorCode::kFormat, (dir / kManifest).string() + ": format is not " + kGoldenFormat);
  return manifest;
}

// A manifest field, with a clear error instead of a JSON exception when it is missing.
template <class T>
T field(const json& object, const char* key, const std::string& where) {
  const auto it = object.find(key);
  if (it == object.end()) fail(ErrorCode::kFormat, where + ": missing \"" + key + "\"");
  try {
    return it->get<T>();
  } catch (const json::exception&) {
    fail(ErrorCode::kFormat, where + ": \"" + key + "\" has the wrong type");
  }
}

// A file named by the manifest, confined to the recording's folder: a relative path without
// ".." that resolves (symbolic links included) inside `dir`, so a hand-edited manifest cannot
// make the check read /etc/passwd or ../../x.png.
fs::path file_in(const fs::path& dir, const std::string& name, const std::string& where) {
  const fs::path relative(name);
  const auto refuse = [&](const std::string& why) {
    fail(ErrorCode::kFormat, where + ": refusing the path \"" + name + "\": " + why);
  };
  if (name.empty()) refuse("it is empty");
  if (relative.is_absolute() || relative.has_root_name() || relative.has_root_directory())
    refuse("absolute paths are not allowed; paths are relative to the recording's folder");
  for (const auto& part : relative)
    if (part == "..") refuse("\"..\" would leave the recording's folder");
  std::error_code ec;
  const fs::path root = fs::weakly_canonical(dir, ec);
  const fs::path resolved = ec ? fs::path() : fs::weakly_canonical(dir / relative, ec);
  if (ec) refuse("cannot resolve it: " + ec.message());
  // `root` must be a prefix of `resolved`, component by component.
  if (std::mismatch(root.begin(), root.end(), resolved.begin(), resolved.end()).first != root.end())
    refuse("it resolves outside the recording's folder");
  return dir / relative;
}

// An input image as the front ends read one: named in any error, refused below the smallest
// size before a device is opened.
Image read_input(const fs::path& path) {
  Image image = unwrap(read_image(path));  // its messages name the file
  if (Status size = check_image_size(image.width, image.height); !size.ok())
    fail(size.error().code, path.string() + ": " + size.error().message);
  return image;
}

GoldenCase read_case(const fs::path& dir, const json& entry, const std::string& where) {
  GoldenCase c;
  c.name = field<std::string>(entry, "name", where);
  const std::string at = where + ": case \"" + c.name + "\"";
  const int width = field<int>(entry, "width", at), height = field<int>(entry, "height", at);
  const fs::path path1 = file_in(dir, field<std::string>(entry, "image1", at), at);
  const fs::path path2 = file_in(dir, field<std::string>(entry, "image2", at), at);
  const json outputs = field<json>(entry, "outputs", at);
  const fs::path low = file_in(dir, field<std::string>(outputs, "flow_low", at), at);
  const fs::path full = file_in(dir, field<std::string>(outputs, "flow_full", at), at);
  c.image1 = read_input(path1);
  c.image2 = read_input(path2);
  c.expected_low = unwrap_in(read_flo(low), "bad recording");
  c.expected_full = unwrap_in(read_flo(full), "bad recording");
  const auto check_size = [&](const fs::path& file, int actual_width, int actual_height) {
    if (actual_width != width || actual_height != height)
      fail(ErrorCode::kFormat, at + ": the manifest says " + std::to_string(width) + "x" +
                                   std::to_string(height) + " but " + file.filename().string() +
                                   " is " + std::to_string(actual_width) + "x" +
                                   std::to_string(actual_height));
  };
  check_size(path1, c.image1.width, c.image1.height);
  check_size(path2, c.image2.width, c.image2.height);
  check_size(full, c.expected_full.width, c.expected_full.height);
  return c;
}

struct Difference {
  double max = 0, mean = 0;
};

// End-point difference per pixel between two flows of the same size.
Difference compare(const FlowField& actual, const FlowField& expected) {
  Difference d;
  const size_t pixels = expected.uv.size() / 2;
  double sum = 0;
  for (size_t i = 0; i < pixels; ++i) {
    const double du = double{actual.uv[2 * i]} - expected.uv[2 * i];
    const double dv = double{actual.uv[2 * i + 1]} - expected.uv[2 * i + 1];
    const double e = std::sqrt(du * du + dv * dv);
    // NaN must not compare as small: it makes the whole output fail.
    d.max = std::isnan(e) || std::isnan(d.max) ? NAN : std::max(d.max, e);
    sum += e;
  }
  d.mean = pixels ? sum / static_cast<double>(pixels) : 0;
  return d;
}

FlowField field_of(const Flow& flow) {
  FlowField field = make_flow_field(flow.width, flow.height);
  field.uv = flow.uv;
  return field;
}

ImageView view_of(const Image& image) {
  return {image.rgb.data(), image.width, image.height, 0, PixelFormat::kRgb8};
}

void require_same_size(const Image& first, const Image& second, const std::string& name) {
  if (first.width != second.width || first.height != second.height)
    fail(ErrorCode::kInvalidArgument,
         name + ": the images differ in size: image1 is " + std::to_string(first.width) + "x" +
             std::to_string(first.height) + ", image2 is " + std::to_string(second.width) + "x" +
             std::to_string(second.height));
}

}  // namespace

std::vector<GoldenInput> golden_synthetic_inputs() {
  std::vector<GoldenInput> inputs;
  for (const auto& [width, height] : {std::pair{160, 128}, std::pair{197, 130}}) {
    auto [first, second] = synthetic_pair(width, height);
    inputs.push_back({"synthetic_" + std::to_string(width) + "x" + std::to_string(height),
                      std::move(first), std::move(second)});
  }
  return inputs;
}

Result<std::vector<GoldenRecordedOutput>> record_golden(const fs::path& dir, const Engine& engine,
                                                        Session& session,
                                                        std::span<const uint8_t> weights,
                                                        std::span<const GoldenInput> inputs,
                                                        const EstimateOptions& options) {
  return capture([&] {
    if (inputs.empty()) fail(ErrorCode::kInvalidArgument, "a recording needs at least one pair");
    for (const GoldenInput& input : inputs)
      require_same_size(input.image1, input.image2, input.name);
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) fail(ErrorCode::kIo, "cannot create " + dir.string() + ": " + ec.message());
    unwrap_in(write_file_bytes(dir / kWeightsFile, weights), "cannot write the weights copy");

    std::vector<GoldenRecordedOutput> recorded;
    json manifest_cases = json::array();
    for (size_t i = 0; i < inputs.size(); ++i) {
      const GoldenInput& c = inputs[i];
      const std::string prefix = "case" + std::to_string(i);
      json entry = {{"name", c.name},
                    {"width", c.image1.width},
                    {"height", c.image1.height},
                    {"image1", prefix + "_image1.png"},
                    {"image2", prefix + "_image2.png"},
                    {"outputs", json::object()}};
      unwrap_in(write_png(dir / (prefix + "_image1.png"), c.image1), "cannot write input");
      unwrap_in(write_png(dir / (prefix + "_image2.png"), c.image2), "cannot write input");
      for (const OutputResolution resolution : kResolutions) {
        EstimateOptions o = options;
        o.resolution = resolution;
        const std::string output = output_name(resolution);
        const Flow flow = unwrap_in(session.estimate(view_of(c.image1), view_of(c.image2), o),
                                    c.name + ": " + output);
        const std::string file = prefix + "_" + output + ".flo";
        unwrap_in(write_flo(dir / file, field_of(flow)), "cannot write " + file);
        entry["outputs"][output] = file;
        entry["correlation_used"] = to_string(flow.correlation_used);
        recorded.push_back({c.name, output, flow.width, flow.height});
      }
      manifest_cases.push_back(std::move(entry));
    }

    const DeviceDescription& device = engine.device();
    const json manifest = {
        {"format", kGoldenFormat},
        {"vkflow_version", version_string()},
        {"recorded_on", device.summary.empty() ? device.name : device.summary},
        {"weights",
         {{"file", kWeightsFile},
          {"architecture", to_string(engine.architecture())},
          {"bytes", weights.size()},
          {"fnv1a64", fnv1a64_hex(weights)}}},
        {"options",
         {{"iterations", options.iterations},
          {"correlation", to_string(options.correlation)},
          {"padding", options.padding == PaddingMode::kKittiBottom ? "kitti" : "centered"}}},
        {"cases", manifest_cases},
    };
    const std::string text = manifest.dump(2) + "\n";
    unwrap_in(write_file_bytes(dir / kManifest,
                               {reinterpret_cast<const uint8_t*>(text.data()), text.size()}),
              "cannot write the manifest");
    return recorded;
  });
}

Result<GoldenRecording> read_golden(const fs::path& dir) {
  return capture([&] {
    const json manifest = read_manifest(dir);
    const std::string where = (dir / kManifest).string();
    GoldenRecording recording;
    recording.dir = dir;
    recording.recorded_on = manifest.value("recorded_on", "?");

    const json weights_entry = field<json>(manifest, "weights", where);
    recording.weights_file = file_in(dir, field<std::string>(weights_entry, "file", where), where);
    const auto weights = unwrap_in(read_file_bytes(recording.weights_file), "cannot read weights");
    if (fnv1a64_hex(weights) != field<std::string>(weights_entry, "fnv1a64", where))
      fail(ErrorCode::kFormat, recording.weights_file.string() +
                                   " is not the file that was recorded (checksum differs)");
    const auto architecture =
        parse_architecture(field<std::string>(weights_entry, "architecture", where));
    if (!architecture) fail(ErrorCode::kFormat, where + ": unknown architecture");
    recording.architecture = *architecture;

    const json options_entry = field<json>(manifest, "options", where);
    EstimateOptions& estimate = recording.options;
    estimate.iterations = field<int>(options_entry, "iterations", where);
    const auto mode = parse_correlation(field<std::string>(options_entry, "correlation", where));
    if (!mode || estimate.iterations < 1)
      fail(ErrorCode::kFormat, where + ": bad correlation mode or iteration count");
    estimate.correlation = *mode;
    if (field<std::string>(options_entry, "padding", where) == "kitti")
      estimate.padding = PaddingMode::kKittiBottom;

    for (const json& entry : field<json>(manifest, "cases", where))
      recording.cases.push_back(read_case(dir, entry, where));
    if (recording.cases.empty()) fail(ErrorCode::kFormat, where + ": no cases");
    return recording;
  });
}

Result<std::vector<GoldenOutputCheck>> check_golden(const GoldenRecording& recording,
                                                    Session& session, double tolerance) {
  return capture([&] {
    std::vector<GoldenOutputCheck> checks;
    for (const GoldenCase& c : recording.cases) {
      require_same_size(c.image1, c.image2, c.name);
      for (const OutputResolution resolution : kResolutions) {
        const FlowField& expected =
            resolution == OutputResolution::kLow ? c.expected_low : c.expected_full;
        EstimateOptions o = recording.options;
        o.resolution = resolution;
        GoldenOutputCheck check;
        check.case_name = c.name;
        check.output = output_name(resolution);
        const Flow flow = unwrap_in(session.estimate(view_of(c.image1), view_of(c.image2), o),
                                    c.name + ": " + check.output);
        check.width = flow.width;
        check.height = flow.height;
        check.recorded_width = expected.width;
        check.recorded_height = expected.height;
        if (flow.width == expected.width && flow.height == expected.height) {
          const Difference d = compare(field_of(flow), expected);
          check.max_difference = d.max;
          check.mean_difference = d.mean;
          check.ok = d.max <= tolerance;  // false for NaN
        }
        checks.push_back(std::move(check));
      }
    }
    return checks;
  });
}

}  // namespace vkflow::io
