#include "runtime/vk_check.hpp"

namespace vkflow::rt {

const char* vk_result_name(VkResult result) {
  switch (result) {
#define VKFLOW_CASE(x) \
  case x:              \
    return #x;
    VKFLOW_CASE(VK_SUCCESS)
    VKFLOW_CASE(VK_NOT_READY)
    VKFLOW_CASE(VK_TIMEOUT)
    VKFLOW_CASE(VK_INCOMPLETE)
    VKFLOW_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
    VKFLOW_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    VKFLOW_CASE(VK_ERROR_INITIALIZATION_FAILED)
    VKFLOW_CASE(VK_ERROR_DEVICE_LOST)
    VKFLOW_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    VKFLOW_CASE(VK_ERROR_LAYER_NOT_PRESENT)
    VKFLOW_CASE(VK_ERROR_EXTENSION_NOT_PRESENT)
    VKFLOW_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    VKFLOW_CASE(VK_ERROR_INCOMPATIBLE_DRIVER)
    VKFLOW_CASE(VK_ERROR_TOO_MANY_OBJECTS)
    VKFLOW_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    VKFLOW_CASE(VK_ERROR_FRAGMENTED_POOL)
    VKFLOW_CASE(VK_ERROR_OUT_OF_POOL_MEMORY)
    VKFLOW_CASE(VK_ERROR_INVALID_SHADER_NV)
#undef VKFLOW_CASE
    default:
      return "VkResult(unknown)";
  }
}

ErrorCode error_code_for(VkResult result) {
  switch (result) {
    case VK_ERROR_OUT_OF_HOST_MEMORY:
      return ErrorCode::kOutOfHostMemory;
    case VK_ERROR_OUT_OF_DEVICE_MEMORY:
    case VK_ERROR_OUT_OF_POOL_MEMORY:
    case VK_ERROR_FRAGMENTED_POOL:
      return ErrorCode::kOutOfDeviceMemory;
    case VK_ERROR_DEVICE_LOST:
    case VK_TIMEOUT:
      return ErrorCode::kDeviceLost;
    case VK_ERROR_INCOMPATIBLE_DRIVER:
    case VK_ERROR_INITIALIZATION_FAILED:
      return ErrorCode::kNoVulkan;
    case VK_ERROR_LAYER_NOT_PRESENT:
    case VK_ERROR_EXTENSION_NOT_PRESENT:
    case VK_ERROR_FEATURE_NOT_PRESENT:
    case VK_ERROR_FORMAT_NOT_SUPPORTED:
      return ErrorCode::kUnsupported;
    default:
      return ErrorCode::kInternal;
  }
}

void vk_check(VkResult result, const char* what) {
  if (result == VK_SUCCESS) return;
  std::string message = std::string(what) + " failed: " + vk_result_name(result);
  switch (error_code_for(result)) {
    case ErrorCode::kDeviceLost:
      message += " (the device was lost: driver crash, reset or a hung dispatch)";
      break;
    case ErrorCode::kOutOfDeviceMemory:
      message += " (out of device memory)";
      break;
    default:
      break;
  }
  fail(error_code_for(result), std::move(message));
}

}  // namespace vkflow::rt
