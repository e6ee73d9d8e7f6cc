// The vkflow tool's commands. Each takes the arguments after its name, writes results to
// stdout and returns the exit status; errors are thrown (UsageError for command-line
// mistakes, vkflow::Exception otherwise) and reported by main().
#pragma once

#include <span>
#include <string>
#include <string_view>

namespace vkflow::cli {

int run_flow(std::span<const std::string> args);
int run_devices(std::span<const std::string> args);
int run_golden(std::span<const std::string> args);
int run_video(std::span<const std::string> args);
int run_eval(std::span<const std::string> args);
int run_fisheye_convert(std::span<const std::string> args);
int run_flow_direction(std::span<const std::string> args);
int run_epe(std::span<const std::string> args);
int run_viz(std::span<const std::string> args);
int run_bench(std::span<const std::string> args);
int run_warmup(std::span<const std::string> args);

// The help text of a command ("" = the overview); nullptr for an unknown command.
const char* help_text(std::string_view command);

}  // namespace vkflow::cli
