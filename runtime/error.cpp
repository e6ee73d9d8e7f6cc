#include "vkflow/error.hpp"

namespace vkflow {

const char* to_string(ErrorCode code) {
  switch (code) {
    case ErrorCode::kInvalidArgument:
      return "invalid argument";
    case ErrorCode::kNoVulkan:
      return "no Vulkan";
    case ErrorCode::kNoDevice:
      return "no device";
    case ErrorCode::kNoComputeQueue:
      return "no compute queue";
    case ErrorCode::kOutOfDeviceMemory:
      return "out of device memory";
    case ErrorCode::kOutOfHostMemory:
      return "out of host memory";
    case ErrorCode::kDeviceLost:
      return "device lost";
    case ErrorCode::kTooLarge:
      return "too large";
    case ErrorCode::kIo:
      return "I/O error";
    case ErrorCode::kFormat:
      return "format error";
    case ErrorCode::kUnsupported:
      return "unsupported";
    case ErrorCode::kValidation:
      return "validation error";
    case ErrorCode::kInternal:
      return "internal error";
    case ErrorCode::kTimeout:
      return "timeout";
    case ErrorCode::kBusy:
      return "busy";
    case ErrorCode::kInvalidHandle:
      return "invalid handle";
    case ErrorCode::kNonFinite:
      return "non-finite flow";
  }
  return "unknown error";
}

}  // namespace vkflow
