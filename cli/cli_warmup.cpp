// `vkflow warmup`: compile every pipeline a frame of a given size needs, and keep what the
// driver lets us keep, so that the first real frame (or the next process) does not pay for it.
// Meant for install time or a device's first boot.
#include <cstdio>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"

namespace vkflow::cli {

namespace {

const OptionSpec kWarmupOptions[] = {
    {"--size", OptionKind::kValue, ""},      {"--weights", OptionKind::kValue, ""},
    {"--model", OptionKind::kValue, ""},     {"--iters", OptionKind::kValue, ""},
    {"--corr", OptionKind::kValue, ""},      {"--device", OptionKind::kValue, ""},
    {"--precision", OptionKind::kValue, ""},
};

}  // namespace

int run_warmup(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kWarmupOptions);
  expect_positionals(args, {});
  int width = 1024, height = 440;
  if (const auto size = args.value("--size")) std::tie(width, height) = parse_size("--size", *size);
  if (Status size = check_image_size(width, height); !size.ok())
    usage_error("--size " + std::to_string(width) + "x" + std::to_string(height) + ": " +
                size.error().message);
  EstimateOptions estimate;
  estimate.iterations = args.integer("--iters", 1, 1000).value_or(estimate.iterations);
  if (const auto mode = args.choice("--corr", kCorrelationModes))
    estimate.correlation = *parse_correlation(*mode);

  EngineRequest request;
  if (const auto model = args.choice("--model", kModels))
    request.architecture = parse_architecture(*model);
  request.device = args.value("--device").value_or("");
  if (const auto precision = args.choice("--precision", kPrecisions))
    request.precision = *parse_precision(*precision);
  request.weights = resolve_weights(args.value("--weights"));
  const auto engine = open_engine(request);
  const WarmupReport report =
      unwrap_with(engine->warmup(width, height, estimate), "warm-up failed");

  std::printf("compiled %llu pipelines for %dx%d (%s correlation, %d iterations) in %.0f ms\n",
              static_cast<unsigned long long>(report.pipelines), width, height,
              to_string(estimate.correlation == CorrelationMode::kAuto
                            ? engine->resolve_correlation(width, height)
                            : estimate.correlation),
              estimate.iterations, report.milliseconds);
  if (report.pipeline_cache_file.empty())
    std::printf("pipeline cache: not kept (no cache folder, or VKFLOW_PIPELINE_CACHE=0)\n");
  else
    std::printf("pipeline cache: %s (%llu bytes written)\n",
                report.pipeline_cache_file.string().c_str(),
                static_cast<unsigned long long>(report.pipeline_cache_bytes));
  return kExitOk;
}

}  // namespace vkflow::cli
