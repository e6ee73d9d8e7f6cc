// Command-line parsing for the vkflow tool: options declared up front, anything else an error.
#pragma once

#include <map>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "vkflow/error.hpp"

namespace vkflow::cli {

// A mistake on the command line (exit status 2, with a pointer to --help). Kept apart from
// other errors so that main() can tell the two apart.
class UsageError : public Exception {
 public:
  explicit UsageError(std::string message)
      : Exception(Error{ErrorCode::kInvalidArgument, std::move(message)}) {}
};

[[noreturn]] inline void usage_error(std::string message) {
  throw UsageError(std::move(message));
}

enum class OptionKind {
  kFlag,   // --name
  kValue,  // --name VALUE or --name=VALUE
  kList,   // --name A B C ...: every following argument up to the next option
};

struct OptionSpec {
  std::string name;  // with dashes: "--iters"
  OptionKind kind = OptionKind::kFlag;
  std::string short_name;  // optional: "-o"
};

class ParsedArgs {
 public:
  std::vector<std::string> positionals;

  bool has(const std::string& name) const { return values_.count(name) != 0; }
  std::optional<std::string> value(const std::string& name) const;
  const std::vector<std::string>& list(const std::string& name) const;

  // Throw UsageError for an unparsable number or one outside [min, max].
  std::optional<int> integer(const std::string& name, int min, int max) const;
  std::optional<double> real(const std::string& name, double min, double max) const;
  // The value must be one of `choices`.
  std::optional<std::string> choice(const std::string& name,
                                    std::span<const std::string_view> choices) const;

  void add(const std::string& name, std::vector<std::string> values);

 private:
  std::map<std::string, std::vector<std::string>> values_;
};

// Throws UsageError for an unknown option, a missing value or a repeated option.
ParsedArgs parse_args(std::span<const std::string> args, std::span<const OptionSpec> specs);

// "WIDTHxHEIGHT" with both sides positive; UsageError naming `option` otherwise.
std::pair<int, int> parse_size(std::string_view option, const std::string& text);

// Exactly `count` positionals, named in the message when some are missing or extra.
void expect_positionals(const ParsedArgs& args, std::span<const std::string_view> names);

}  // namespace vkflow::cli
