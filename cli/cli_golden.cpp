// `vkflow golden record` and `vkflow golden check`: a recording of a model's outputs on fixed
// inputs, for checking a new device or driver against a known-good one.
//
// DIR/manifest.json (format "vkflow-golden-1") lists the cases; inputs are lossless PNGs,
// outputs Middlebury .flo files, and the weights are copied in so that DIR is self-contained.
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/io/file_bytes.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kFormat = "vkflow-golden-1";
constexpr const char* kManifest = "manifest.json";
constexpr const char* kWeightsFile = "weights.safetensors";
constexpr double kDefaultTolerance = 1e-3;  // px: far above float reordering across devices

constexpr std::string_view kCorrelationModes[] = {"auto", "volume", "onthefly"};
constexpr std::string_view kDirName[] = {"DIR"};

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
std::pair<io::Image, io::Image> synthetic_pair(int width, int height) {
  constexpr int kShiftX = 3, kShiftY = -2, kMargin = 8;
  io::Image first = io::make_image(width, height), second = io::make_image(width, height);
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
  const auto bytes = unwrap_with(io::read_file_bytes(dir / kManifest), "not a golden recording");
  json manifest = json::parse(bytes.begin(), bytes.end(), nullptr, /*allow_exceptions=*/false);
  if (manifest.is_discarded() || !manifest.is_object())
    fail(ErrorCode::kFormat, (dir / kManifest).string() + ": not valid JSON");
  if (manifest.value("format", "") != kFormat)
    fail(ErrorCode::kFormat, (dir / kManifest).string() + ": format is not " + kFormat);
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

// A recorded case, read and checked against the manifest before anything is computed.
struct RecordedCase {
  std::string name;
  io::Image image1, image2;
  io::FlowField expected_low, expected_full;
};

RecordedCase read_case(const fs::path& dir, const json& entry, const std::string& where) {
  RecordedCase c;
  c.name = field<std::string>(entry, "name", where);
  const std::string at = where + ": case \"" + c.name + "\"";
  const int width = field<int>(entry, "width", at), height = field<int>(entry, "height", at);
  const fs::path path1 = file_in(dir, field<std::string>(entry, "image1", at), at);
  const fs::path path2 = file_in(dir, field<std::string>(entry, "image2", at), at);
  const json outputs = field<json>(entry, "outputs", at);
  const fs::path low = file_in(dir, field<std::string>(outputs, "flow_low", at), at);
  const fs::path full = file_in(dir, field<std::string>(outputs, "flow_full", at), at);
  c.image1 = read_input_image(path1);
  c.image2 = read_input_image(path2);
  c.expected_low = unwrap_with(io::read_flo(low), "bad recording");
  c.expected_full = unwrap_with(io::read_flo(full), "bad recording");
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
Difference compare(const io::FlowField& actual, const io::FlowField& expected) {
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

int golden_record(std::span<const std::string> arg_list) {
  static const OptionSpec kOptions[] = {
      {"--weights", OptionKind::kValue, ""},   {"--inputs", OptionKind::kList, ""},
      {"--iters", OptionKind::kValue, ""},     {"--corr", OptionKind::kValue, ""},
      {"--kitti", OptionKind::kFlag, ""},      {"--device", OptionKind::kValue, ""},
      {"--validation", OptionKind::kFlag, ""},
  };
  const ParsedArgs args = parse_args(arg_list, kOptions);
  expect_positionals(args, kDirName);
  const fs::path dir = args.positionals[0];
  const auto& inputs = args.list("--inputs");
  if (inputs.size() % 2 != 0)
    usage_error("--inputs takes image pairs: got " + std::to_string(inputs.size()) + " images");
  EstimateOptions estimate;
  estimate.iterations = args.integer("--iters", 1, 1000).value_or(estimate.iterations);
  if (const auto mode = args.choice("--corr", kCorrelationModes))
    estimate.correlation = *parse_correlation(*mode);
  if (args.has("--kitti")) estimate.padding = PaddingMode::kKittiBottom;

  struct Case {
    std::string name;
    io::Image image1, image2;
  };
  std::vector<Case> cases;
  if (inputs.empty()) {
    for (const auto& [width, height] : {std::pair{160, 128}, std::pair{197, 130}}) {
      auto [first, second] = synthetic_pair(width, height);
      cases.push_back({"synthetic_" + std::to_string(width) + "x" + std::to_string(height),
                       std::move(first), std::move(second)});
    }
  } else {
    for (size_t i = 0; i < inputs.size(); i += 2) {
      Case c{fs::path(inputs[i]).filename().string(), read_input_image(inputs[i]),
             read_input_image(inputs[i + 1])};
      check_same_size(c.image1, inputs[i], c.image2, inputs[i + 1]);
      cases.push_back(std::move(c));
    }
  }

  EngineRequest request;
  request.weights = resolve_weights(args.value("--weights"));
  request.device = args.value("--device").value_or("");
  request.validation = args.has("--validation");
  const auto weights = unwrap_with(io::read_file_bytes(request.weights), "cannot read weights");
  const auto engine = open_engine(request);
  auto session = unwrap_with(engine->create_session(), "cannot create a session");

  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) fail(ErrorCode::kIo, "cannot create " + dir.string() + ": " + ec.message());
  unwrap_with(io::write_file_bytes(dir / kWeightsFile, weights), "cannot write the weights copy");

  json manifest_cases = json::array();
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    const std::string prefix = "case" + std::to_string(i);
    json entry = {{"name", c.name},
                  {"width", c.image1.width},
                  {"height", c.image1.height},
                  {"image1", prefix + "_image1.png"},
                  {"image2", prefix + "_image2.png"},
                  {"outputs", json::object()}};
    unwrap_with(io::write_png(dir / (prefix + "_image1.png"), c.image1), "cannot write input");
    unwrap_with(io::write_png(dir / (prefix + "_image2.png"), c.image2), "cannot write input");
    for (const auto resolution : {OutputResolution::kLow, OutputResolution::kFull}) {
      EstimateOptions options = estimate;
      options.resolution = resolution;
      const std::string output = resolution == OutputResolution::kLow ? "flow_low" : "flow_full";
      const Flow flow = unwrap_with(
          session->estimate(view_of(c.image1), view_of(c.image2), options), c.name + ": " + output);
      const std::string file = prefix + "_" + output + ".flo";
      unwrap_with(io::write_flo(dir / file, to_flow_field(flow)), "cannot write " + file);
      entry["outputs"][output] = file;
      entry["correlation_used"] = to_string(flow.correlation_used);
      std::printf("recorded %s %s (%dx%d)\n", c.name.c_str(), output.c_str(), flow.width,
                  flow.height);
    }
    manifest_cases.push_back(std::move(entry));
  }

  const json manifest = {
      {"format", kFormat},
      {"vkflow_version", version_string()},
      {"recorded_on",
       engine->device().summary.empty() ? engine->device().name : engine->device().summary},
      {"weights",
       {{"file", kWeightsFile},
        {"architecture", to_string(engine->architecture())},
        {"bytes", weights.size()},
        {"fnv1a64", fnv1a64_hex(weights)}}},
      {"options",
       {{"iterations", estimate.iterations},
        {"correlation", to_string(estimate.correlation)},
        {"padding", estimate.padding == PaddingMode::kKittiBottom ? "kitti" : "centered"}}},
      {"cases", manifest_cases},
  };
  const std::string text = manifest.dump(2) + "\n";
  unwrap_with(io::write_file_bytes(dir / kManifest,
                                   {reinterpret_cast<const uint8_t*>(text.data()), text.size()}),
              "cannot write the manifest");
  std::printf("recorded %zu cases into %s\n", cases.size(), dir.string().c_str());
  return kExitOk;
}

int golden_check(std::span<const std::string> arg_list) {
  static const OptionSpec kOptions[] = {
      {"--tolerance", OptionKind::kValue, ""},
      {"--device", OptionKind::kValue, ""},
      {"--validation", OptionKind::kFlag, ""},
  };
  const ParsedArgs args = parse_args(arg_list, kOptions);
  expect_positionals(args, kDirName);
  const double tolerance = args.real("--tolerance", 0.0, 1e6).value_or(kDefaultTolerance);
  const fs::path dir = args.positionals[0];
  const json manifest = read_manifest(dir);
  const std::string where = (dir / kManifest).string();

  const json weights_entry = field<json>(manifest, "weights", where);
  const fs::path weights_path =
      file_in(dir, field<std::string>(weights_entry, "file", where), where);
  const auto weights = unwrap_with(io::read_file_bytes(weights_path), "cannot read weights");
  if (fnv1a64_hex(weights) != field<std::string>(weights_entry, "fnv1a64", where))
    fail(ErrorCode::kFormat,
         weights_path.string() + " is not the file that was recorded (checksum differs)");

  const json options_entry = field<json>(manifest, "options", where);
  EstimateOptions estimate;
  estimate.iterations = field<int>(options_entry, "iterations", where);
  const auto mode = parse_correlation(field<std::string>(options_entry, "correlation", where));
  if (!mode || estimate.iterations < 1)
    fail(ErrorCode::kFormat, where + ": bad correlation mode or iteration count");
  estimate.correlation = *mode;
  if (field<std::string>(options_entry, "padding", where) == "kitti")
    estimate.padding = PaddingMode::kKittiBottom;

  // Every case is read and checked before the device is opened.
  std::vector<RecordedCase> cases;
  for (const json& entry : field<json>(manifest, "cases", where))
    cases.push_back(read_case(dir, entry, where));
  if (cases.empty()) fail(ErrorCode::kFormat, where + ": no cases");

  EngineRequest request;
  request.weights = weights_path;
  request.architecture =
      parse_architecture(field<std::string>(weights_entry, "architecture", where));
  request.device = args.value("--device").value_or("");
  request.validation = args.has("--validation");
  const auto engine = open_engine(request);
  auto session = unwrap_with(engine->create_session(), "cannot create a session");
  std::printf("checking %s (recorded on %s) on %s, tolerance %g px\n", dir.string().c_str(),
              manifest.value("recorded_on", "?").c_str(), engine->device().name.c_str(), tolerance);

  int checked = 0, failed = 0;
  for (const RecordedCase& c : cases) {
    const std::string& name = c.name;
    const io::Image& image1 = c.image1;
    const io::Image& image2 = c.image2;
    check_same_size(image1, "image1", image2, "image2");
    for (const auto resolution : {OutputResolution::kLow, OutputResolution::kFull}) {
      const char* output = resolution == OutputResolution::kLow ? "flow_low" : "flow_full";
      const io::FlowField& expected =
          resolution == OutputResolution::kLow ? c.expected_low : c.expected_full;
      EstimateOptions options = estimate;
      options.resolution = resolution;
      const Flow flow = unwrap_with(session->estimate(view_of(image1), view_of(image2), options),
                                    name + ": " + output);
      bool ok = false;
      if (flow.width != expected.width || flow.height != expected.height) {
        std::printf("  %-24s %-9s size %dx%d, recorded %dx%d  FAIL\n", name.c_str(), output,
                    flow.width, flow.height, expected.width, expected.height);
      } else {
        const Difference d = compare(to_flow_field(flow), expected);
        ok = d.max <= tolerance;  // false for NaN
        std::printf("  %-24s %-9s max |diff| %.3e px  mean |diff| %.3e px  %s\n", name.c_str(),
                    output, d.max, d.mean, ok ? "ok" : "FAIL");
      }
      ++checked;
      failed += ok ? 0 : 1;
    }
  }
  if (failed) {
    std::printf("golden check FAILED: %d of %d outputs over %g px\n", failed, checked, tolerance);
    std::fprintf(stderr, "vkflow golden check: %d of %d outputs over the tolerance of %g px\n",
                 failed, checked, tolerance);
    return kExitMismatch;
  }
  std::printf("golden check passed: %d outputs within %g px\n", checked, tolerance);
  return kExitOk;
}

}  // namespace

int run_golden(std::span<const std::string> args) {
  if (args.empty()) usage_error("golden needs a subcommand: record or check");
  const std::string& sub = args[0];
  if (sub == "record") return golden_record(args.subspan(1));
  if (sub == "check") return golden_check(args.subspan(1));
  usage_error("unknown golden subcommand '" + sub + "' (record or check)");
}

}  // namespace vkflow::cli
