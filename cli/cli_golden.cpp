// `vkflow golden record` and `vkflow golden check`: a recording of a model's outputs on fixed
// inputs, for checking a new device or driver against a known-good one. The recording itself
// (its layout, reading, checking and comparing) is the io library's (vkflow/io/golden.hpp),
// shared with the Python package; this file parses the command line and prints.
#include <cstdio>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/golden.hpp"

namespace vkflow::cli {

namespace fs = std::filesystem;

namespace {

constexpr std::string_view kDirName[] = {"DIR"};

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

  std::vector<io::GoldenInput> cases;
  if (inputs.empty()) {
    cases = io::golden_synthetic_inputs();
  } else {
    for (size_t i = 0; i < inputs.size(); i += 2) {
      io::GoldenInput c{fs::path(inputs[i]).filename().string(), read_input_image(inputs[i]),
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
  const auto recorded = unwrap_with(
      io::record_golden(dir, *engine, *session, weights, cases, estimate), dir.string());
  for (const io::GoldenRecordedOutput& r : recorded)
    std::printf("recorded %s %s (%dx%d)\n", r.case_name.c_str(), r.output.c_str(), r.width,
                r.height);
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
  const double tolerance = args.real("--tolerance", 0.0, 1e6).value_or(io::kGoldenDefaultTolerance);
  const fs::path dir = args.positionals[0];
  // Every case is read and checked before the device is opened.
  const io::GoldenRecording recording = unwrap_with(io::read_golden(dir), dir.string());

  EngineRequest request;
  request.weights = recording.weights_file;
  request.architecture = recording.architecture;
  request.device = args.value("--device").value_or("");
  request.validation = args.has("--validation");
  const auto engine = open_engine(request);
  auto session = unwrap_with(engine->create_session(), "cannot create a session");
  std::printf("checking %s (recorded on %s) on %s, tolerance %g px\n", dir.string().c_str(),
              recording.recorded_on.c_str(), engine->device().name.c_str(), tolerance);

  const auto checks = unwrap_with(io::check_golden(recording, *session, tolerance), dir.string());
  int failed = 0;
  for (const io::GoldenOutputCheck& c : checks) {
    if (c.width != c.recorded_width || c.height != c.recorded_height)
      std::printf("  %-24s %-9s size %dx%d, recorded %dx%d  FAIL\n", c.case_name.c_str(),
                  c.output.c_str(), c.width, c.height, c.recorded_width, c.recorded_height);
    else
      std::printf("  %-24s %-9s max |diff| %.3e px  mean |diff| %.3e px  %s\n", c.case_name.c_str(),
                  c.output.c_str(), c.max_difference, c.mean_difference, c.ok ? "ok" : "FAIL");
    failed += c.ok ? 0 : 1;
  }
  const int checked = static_cast<int>(checks.size());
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
