// `vkflow epe` and `vkflow viz`: look at flow files that already exist (a ground truth, an
// estimate from another tool) without opening the device.
#include <cstdio>
#include <optional>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/io/flow_viz.hpp"
#include "vkflow/io/metrics.hpp"

namespace vkflow::cli {

namespace {

const OptionSpec kEpeOptions[] = {{"--valid", OptionKind::kValue, ""}};
const OptionSpec kVizOptions[] = {{"--output", OptionKind::kValue, "-o"},
                                  {"--max-flow", OptionKind::kValue, ""}};

constexpr std::string_view kEpeNames[] = {"FLOW", "GT"};
constexpr std::string_view kFlowName[] = {"FLOW"};

std::string size_of(const io::FlowField& flow) {
  return std::to_string(flow.width) + "x" + std::to_string(flow.height);
}

// Pixels where the mask image is black become invalid in `ground_truth`.
void apply_mask(io::FlowField& ground_truth, const std::string& mask_path) {
  const io::Image mask = unwrap(io::read_image(mask_path));
  if (mask.width != ground_truth.width || mask.height != ground_truth.height)
    fail(ErrorCode::kInvalidArgument, "--valid " + mask_path + " is " + std::to_string(mask.width) +
                                          "x" + std::to_string(mask.height) +
                                          ", the ground truth is " + size_of(ground_truth));
  for (size_t i = 0; i < ground_truth.valid.size(); ++i) {
    const uint8_t* rgb = &mask.rgb[3 * i];
    if (rgb[0] == 0 && rgb[1] == 0 && rgb[2] == 0) ground_truth.valid[i] = 0;
  }
}

}  // namespace

int run_epe(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kEpeOptions);
  expect_positionals(args, kEpeNames);
  const std::string& flow_path = args.positionals[0];
  const std::string& truth_path = args.positionals[1];
  // The readers' messages name the file and what is wrong with it.
  const io::FlowField estimate = unwrap(io::read_flow(flow_path));
  io::FlowField truth = unwrap(io::read_flow(truth_path));
  if (estimate.width != truth.width || estimate.height != truth.height)
    fail(ErrorCode::kInvalidArgument, "the flows differ in size: " + flow_path + " is " +
                                          size_of(estimate) + ", " + truth_path + " is " +
                                          size_of(truth));
  if (const auto mask = args.value("--valid")) apply_mask(truth, *mask);

  const io::FlowMetrics m = unwrap_with(io::evaluate_flow(estimate, truth),
                                        "cannot score " + flow_path + " against " + truth_path);
  print_metrics(m, size_t(truth.width) * size_t(truth.height));
  return kExitOk;
}

int run_viz(std::span<const std::string> arg_list) {
  const ParsedArgs args = parse_args(arg_list, kVizOptions);
  expect_positionals(args, kFlowName);
  const auto output = args.value("--output");
  if (!output) usage_error("give the picture to write with -o OUT.png");
  constexpr std::string_view kPngExtension[] = {".png"};
  check_output_file("-o", *output, kPngExtension);
  const auto fixed_radius = args.real("--max-flow", 1e-3, 1e6);

  const io::FlowField flow = unwrap(io::read_flow(args.positionals[0]));
  const float max_radius = io::max_flow_radius(flow);
  // Without --max-flow the largest valid vector saturates (flow_to_color's own choice).
  std::optional<float> fixed;
  if (fixed_radius) fixed = static_cast<float>(*fixed_radius);
  unwrap(io::write_png(*output, io::flow_to_color(flow, fixed)));
  const float radius = fixed.value_or(max_radius);
  std::printf("%s, max |flow| %.2f px, full colour at %.2f px\n", size_of(flow).c_str(), max_radius,
              radius);
  return kExitOk;
}

}  // namespace vkflow::cli
