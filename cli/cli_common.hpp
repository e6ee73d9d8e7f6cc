// Pieces shared by the vkflow commands: weights lookup, opening the engine, reading input
// pairs with the checks RAFT needs, and conversions between the API's and the io library's types.
#pragma once

#include <chrono>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"
#include "vkflow/io/metrics.hpp"
#include "vkflow/vkflow.hpp"

namespace vkflow::cli {

// Exit statuses of the tool (documented in `vkflow help`).
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 1;     // a file, the weights or the device failed
inline constexpr int kExitUsage = 2;     // the command line is wrong
inline constexpr int kExitMismatch = 3;  // golden check: an output is over the tolerance

// The words --model, --corr and --precision accept, for ParsedArgs::choice.
inline constexpr std::string_view kModels[] = {"large", "small"};
inline constexpr std::string_view kCorrelationModes[] = {"auto", "volume", "onthefly"};
inline constexpr std::string_view kPrecisions[] = {"fp32", "fp16"};

// The weights to use: `explicit_path` if given, else the library's default model
// (Engine::default_weights_path). Throws with instructions for converting the official
// checkpoint when there is none.
std::filesystem::path resolve_weights(const std::optional<std::string>& explicit_path);

// The command-line remedy for a library error's hint, as lines to print after its message
// ("" for ErrorHint::kNone).
std::string advice_for(ErrorHint hint);

struct EngineRequest {
  std::filesystem::path weights;
  std::optional<Architecture> architecture;
  std::string device;
  bool validation = false;
  uint64_t memory_budget_bytes = 0;  // 0 = the device's own limit
  Precision precision = Precision::kFp32;
};
std::shared_ptr<Engine> open_engine(const EngineRequest& request);

// Reads an image and throws unless check_image_size accepts it.
io::Image read_input_image(const std::filesystem::path& path);
// Throws when the two images differ in size.
void check_same_size(const io::Image& first, const std::string& first_name, const io::Image& second,
                     const std::string& second_name);

// Checks an output path before any computation, so a bad one fails at once and nothing is
// written: a usage error unless its extension is one of `extensions` (lower case, with the
// dot; compared case-insensitively); an error unless io::check_output_path accepts it (an
// existing, writable folder; not a folder, symlink or other non-regular file itself).
void check_output_file(std::string_view option, const std::string& path,
                       std::span<const std::string_view> extensions);

ImageView view_of(const io::Image& image);
io::FlowField to_flow_field(const Flow& flow);

// Throws the Result's error with `context` in front of its message and the advice for its
// hint after it.
template <class T>
T unwrap_with(Result<T> result, const std::string& context) {
  if (!result.ok()) {
    const Error& error = result.error();
    fail(error.code, context + ": " + error.message + advice_for(error.hint), error.hint);
  }
  if constexpr (!std::is_void_v<T>) return std::move(result).value();
}

// One line: EPE, Fl-all, the <1/3/5 px shares and how many of `pixels` were scored.
void print_metrics(const io::FlowMetrics& metrics, size_t pixels);

// A rate with three significant digits at most and no exponent: 0.0412, 3.57, 42.5, 125.
std::string rate_text(double per_second);

// Progress over a known number of items: a bar with items/s and ETA when stderr is a
// terminal, the caller's log line per item otherwise.
class Progress {
 public:
  // `items` names what is counted ("pairs"), `rate_unit` what the rate is in ("frames").
  Progress(size_t total, std::string items, std::string rate_unit);
  // `done` items finished; `log_line` is printed (with a newline) when not on a terminal.
  void update(size_t done, const std::string& log_line);
  void finish() const;

 private:
  size_t total_;
  std::string items_, rate_unit_;
  bool terminal_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace vkflow::cli
