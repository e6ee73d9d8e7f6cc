// The vkflow command-line tool: see `vkflow help`.
#include <algorithm>
#include <cstdio>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "cli/cli_args.hpp"
#include "cli/cli_commands.hpp"
#include "cli/cli_common.hpp"
#include "vkflow/vkflow.hpp"

namespace {

using namespace vkflow::cli;

bool asks_for_help(const std::vector<std::string>& args) {
  return std::any_of(args.begin(), args.end(),
                     [](const std::string& a) { return a == "--help" || a == "-h"; });
}

struct Command {
  std::string_view name;
  int (*run)(std::span<const std::string>);
};

// Every command, in the order `vkflow help` lists them.
constexpr Command kCommands[] = {
    {"flow", run_flow},
    {"epe", run_epe},
    {"viz", run_viz},
    {"video", run_video},
    {"eval", run_eval},
    {"devices", run_devices},
    {"bench", run_bench},
    {"warmup", run_warmup},
    {"golden", run_golden},
    {"fisheye-convert", run_fisheye_convert},
    {"flow-direction", run_flow_direction},
};

std::string command_names() {
  std::string names;
  for (const auto& command : kCommands)
    names.append(names.empty() ? "" : ", ").append(command.name);
  return names + ", help";
}

int print_help(const std::string& command) {
  const char* text = help_text(command);
  if (!text) {
    std::fprintf(stderr, "vkflow: no help for unknown command '%s'\n%s", command.c_str(),
                 help_text(""));
    return kExitUsage;
  }
  std::fputs(text, stdout);
  return kExitOk;
}

int dispatch(const std::string& command, const std::vector<std::string>& args) {
  for (const auto& known : kCommands)
    if (known.name == command) return known.run(args);
  usage_error("unknown command '" + command + "'; the commands are " + command_names());
}

}  // namespace

int main(int argc, char** argv) {
  const std::vector<std::string> all(argv + 1, argv + argc);
  if (all.empty()) {
    std::fputs(help_text(""), stderr);
    return kExitUsage;
  }
  const std::string& command = all[0];
  const std::vector<std::string> args(all.begin() + 1, all.end());
  if (command == "--version" || command == "version") {
    std::printf("vkflow %s\n", vkflow::version_string());
    return kExitOk;
  }
  if (command == "help" || command == "--help" || command == "-h")
    return print_help(args.empty() ? "" : args[0]);
  if (help_text(command) && asks_for_help(args)) return print_help(command);

  // Commands throw; everything is reported here as one message and an exit status.
  try {
    return dispatch(command, args);
  } catch (const UsageError& e) {
    // An unknown command has no help of its own: point to the overview.
    const std::string help = help_text(command) ? "vkflow help " + command : "vkflow help";
    std::fprintf(stderr, "vkflow %s: %s\nsee '%s'\n", command.c_str(), e.what(), help.c_str());
    return kExitUsage;
  } catch (const vkflow::Exception& e) {
    std::fprintf(stderr, "vkflow %s: error: %s\n", command.c_str(), e.what());
    return kExitError;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vkflow %s: internal error: %s\n", command.c_str(), e.what());
    return kExitError;
  }
}
