#include "cli/cli_args.hpp"

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace vkflow::cli {

namespace {

// A bound as people write it: 0.001, 1e+06, 5 (not 0.001000 or 1000000.000000).
std::string shortest(double value) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", value);
  return text;
}

}  // namespace

std::optional<std::string> ParsedArgs::value(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end() || it->second.empty()) return std::nullopt;
  return it->second.front();
}

const std::vector<std::string>& ParsedArgs::list(const std::string& name) const {
  static const std::vector<std::string> kEmpty;
  const auto it = values_.find(name);
  return it == values_.end() ? kEmpty : it->second;
}

std::optional<int> ParsedArgs::integer(const std::string& name, int min, int max) const {
  const auto text = value(name);
  if (!text) return std::nullopt;
  int parsed = 0;
  const char* end = text->data() + text->size();
  const auto [ptr, ec] = std::from_chars(text->data(), end, parsed);
  const std::string range = std::to_string(min) + " and " + std::to_string(max);
  if (ec != std::errc() || ptr != end)
    usage_error(name + " expects an integer (a whole number between " + range + "), got '" + *text +
                "'");
  if (parsed < min || parsed > max)
    usage_error(name + " must be between " + range + " (a whole number), got " + *text);
  return parsed;
}

std::optional<double> ParsedArgs::real(const std::string& name, double min, double max) const {
  const auto text = value(name);
  if (!text) return std::nullopt;
  char* end = nullptr;
  const double parsed = std::strtod(text->c_str(), &end);
  const std::string range = shortest(min) + " and " + shortest(max);
  if (text->empty() || end != text->c_str() + text->size() || !std::isfinite(parsed))
    usage_error(name + " expects a number (between " + range + "), got '" + *text + "'");
  if (parsed < min || parsed > max)
    usage_error(name + " must be between " + range + ", got " + *text);
  return parsed;
}

std::optional<std::string> ParsedArgs::choice(const std::string& name,
                                              std::span<const std::string_view> choices) const {
  const auto text = value(name);
  if (!text) return std::nullopt;
  std::string allowed;
  for (const auto c : choices) {
    if (c == *text) return text;
    if (!allowed.empty()) allowed += '|';
    allowed += c;
  }
  usage_error(name + " must be one of " + allowed + ", got '" + *text + "'");
}

void ParsedArgs::add(const std::string& name, std::vector<std::string> values) {
  values_[name] = std::move(values);
}

namespace {

const OptionSpec* find_spec(std::string_view name, std::span<const OptionSpec> specs) {
  for (const auto& spec : specs)
    if (spec.name == name || (!spec.short_name.empty() && spec.short_name == name)) return &spec;
  return nullptr;
}

// "-" alone is a positional (stdin-style names), as is anything after "--". A negative number
// ("-3", "-.5") is a value, so that `--iters -3` is reported as out of range, not as missing.
bool looks_like_option(const std::string& arg) {
  if (arg.size() < 2 || arg[0] != '-') return false;
  const auto next = static_cast<unsigned char>(arg[1]);
  return !(std::isdigit(next) || (next == '.' && arg.size() > 2));
}

}  // namespace

ParsedArgs parse_args(std::span<const std::string> args, std::span<const OptionSpec> specs) {
  ParsedArgs parsed;
  bool options_ended = false;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (options_ended || !looks_like_option(arg)) {
      parsed.positionals.push_back(arg);
      continue;
    }
    if (arg == "--") {
      options_ended = true;
      continue;
    }
    const size_t equals = arg.find('=');
    const std::string name = arg.substr(0, equals);
    const OptionSpec* spec = find_spec(name, specs);
    if (!spec) usage_error("unknown option '" + name + "'");
    if (parsed.has(spec->name)) usage_error("option " + spec->name + " given twice");

    std::vector<std::string> values;
    if (spec->kind == OptionKind::kFlag) {
      if (equals != std::string::npos) usage_error("option " + spec->name + " takes no value");
    } else if (equals != std::string::npos) {
      values.push_back(arg.substr(equals + 1));
    } else if (spec->kind == OptionKind::kValue) {
      if (i + 1 >= args.size() || looks_like_option(args[i + 1]))
        usage_error("option " + spec->name + " needs a value");
      values.push_back(args[++i]);
    }
    if (spec->kind == OptionKind::kList) {
      while (i + 1 < args.size() && !looks_like_option(args[i + 1])) values.push_back(args[++i]);
      if (values.empty()) usage_error("option " + spec->name + " needs at least one value");
    }
    parsed.add(spec->name, std::move(values));
  }
  return parsed;
}

void expect_positionals(const ParsedArgs& args, std::span<const std::string_view> names) {
  const auto& given = args.positionals;
  if (given.size() < names.size()) {
    std::string missing;
    for (size_t i = given.size(); i < names.size(); ++i) {
      if (!missing.empty()) missing += ", ";
      missing += names[i];
    }
    usage_error("missing argument" + std::string(names.size() - given.size() > 1 ? "s " : " ") +
                missing);
  }
  if (given.size() > names.size()) usage_error("unexpected argument '" + given[names.size()] + "'");
}

std::pair<int, int> parse_size(std::string_view option, const std::string& text) {
  const size_t x = text.find('x');
  int width = 0, height = 0;
  const auto parse = [](std::string_view part, int& value) {
    const auto [ptr, ec] = std::from_chars(part.data(), part.data() + part.size(), value);
    return ec == std::errc() && ptr == part.data() + part.size();
  };
  if (x == std::string::npos || !parse(std::string_view(text).substr(0, x), width) ||
      !parse(std::string_view(text).substr(x + 1), height))
    usage_error(std::string(option) + " expects WIDTHxHEIGHT, e.g. 1280x966, got '" + text + "'");
  if (width <= 0 || height <= 0)
    usage_error(std::string(option) + " sides must be positive, got " + text);
  return {width, height};
}

}  // namespace vkflow::cli
