// Error values shared by every layer of vkflow.
//
// Convention: functions at a layer's boundary return Result<T>. Deep inside the runtime and
// the RAFT graph, where every Vulkan call can fail, code throws vkflow::Exception through
// vkflow::fail(); each boundary catches it (capture()) and hands back the Error as a value.
// No exception ever leaves the public API, and nothing in the library aborts or exits.
#pragma once

#include <exception>
#include <new>
#include <string>
#include <type_traits>
#include <utility>
#include <variant>

namespace vkflow {

enum class ErrorCode {
  kInvalidArgument,    // caller passed something unusable (sizes, options)
  kNoVulkan,           // no loader, no driver, or no instance could be created
  kNoDevice,           // no physical device matches the request
  kNoComputeQueue,     // the device has no queue family with compute
  kOutOfDeviceMemory,  // an allocation failed on the device
  kOutOfHostMemory,    // an allocation failed on the host
  kDeviceLost,         // the device was lost (driver crash, reset, timeout)
  kTooLarge,           // a tensor exceeds a device limit (binding range, allocation size)
  kIo,                 // a file could not be opened, read or written
  kFormat,             // a file or buffer is malformed
  kUnsupported,        // the device or the file asks for something not implemented
  kValidation,         // the Vulkan validation layer reported a message (debug mode)
  kInternal,           // a bug in vkflow
  kTimeout,            // the device did not finish within the fence timeout (work may still run)
  kBusy,               // a session was called while another thread was using it
  kInvalidHandle,      // a C API handle that is not live (destroyed, or never created)
  kNonFinite,          // the computed flow holds NaN or infinite values (never returned silently)
};

const char* to_string(ErrorCode code);

// What the caller can do about an error, for a front end to turn into its own advice (a
// command-line flag, a dialog). Messages say what went wrong and never name a front end's
// options; the hint says which remedy applies.
enum class ErrorHint {
  kNone,
  kUseOnTheFlyCorrelation,  // the correlation volume does not fit; on-the-fly lookup needs far less
  kPassWeights,             // no usable default model: give a weights file explicitly
  kConvertCheckpoint,       // a PyTorch checkpoint: convert it with weights/convert.py first
};

struct Error {
  ErrorCode code;
  std::string message;
  ErrorHint hint = ErrorHint::kNone;
};

// The exception used internally; converted to Error at each boundary.
class Exception : public std::exception {
 public:
  explicit Exception(Error error) : error_(std::move(error)) {}
  const char* what() const noexcept override { return error_.message.c_str(); }
  const Error& error() const { return error_; }

 private:
  Error error_;
};

[[noreturn]] inline void fail(ErrorCode code, std::string message,
                              ErrorHint hint = ErrorHint::kNone) {
  throw Exception(Error{code, std::move(message), hint});
}

// Either a value or an Error. Minimal on purpose (std::expected is C++23).
template <class T>
class [[nodiscard]] Result {
 public:
  Result(T value) : state_(std::in_place_index<0>, std::move(value)) {}
  Result(Error error) : state_(std::in_place_index<1>, std::move(error)) {}

  bool ok() const { return state_.index() == 0; }
  explicit operator bool() const { return ok(); }
  T& value() & { return std::get<0>(state_); }
  const T& value() const& { return std::get<0>(state_); }
  T&& value() && { return std::get<0>(std::move(state_)); }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  const Error& error() const { return std::get<1>(state_); }

 private:
  std::variant<T, Error> state_;
};

template <>
class [[nodiscard]] Result<void> {
 public:
  Result() = default;
  Result(Error error) : error_(std::move(error)), ok_(false) {}
  bool ok() const { return ok_; }
  explicit operator bool() const { return ok_; }
  const Error& error() const { return error_; }

 private:
  Error error_{ErrorCode::kInternal, ""};
  bool ok_ = true;
};

using Status = Result<void>;

// Runs fn and turns any exception it throws into an Error value.
template <class Fn>
auto capture(Fn&& fn) noexcept -> Result<std::invoke_result_t<Fn>> {
  using T = std::invoke_result_t<Fn>;
  try {
    if constexpr (std::is_void_v<T>) {
      fn();
      return {};
    } else {
      return fn();
    }
  } catch (const Exception& e) {
    return e.error();
  } catch (const std::bad_alloc&) {
    return Error{ErrorCode::kOutOfHostMemory, "out of host memory"};
  } catch (const std::exception& e) {
    return Error{ErrorCode::kInternal, std::string("internal error: ") + e.what()};
  } catch (...) {
    return Error{ErrorCode::kInternal, "internal error: unknown exception"};
  }
}

// Unwraps a Result inside throwing code.
template <class T>
T unwrap(Result<T> result) {
  if (!result.ok()) throw Exception(result.error());
  if constexpr (!std::is_void_v<T>) return std::move(result).value();
}

}  // namespace vkflow
