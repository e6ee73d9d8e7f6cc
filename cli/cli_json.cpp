// The tool's JSON objects (cli_json.hpp).
#include "cli/cli_json.hpp"

#include <string>

namespace vkflow::cli {

namespace {

// MAJOR.MINOR.PATCH of a VK_MAKE_API_VERSION / VK_MAKE_VERSION number.
std::string version_text(uint32_t version) {
  return std::to_string(VK_API_VERSION_MAJOR(version)) + "." +
         std::to_string(VK_API_VERSION_MINOR(version)) + "." +
         std::to_string(VK_API_VERSION_PATCH(version));
}

}  // namespace

nlohmann::json device_json(const DeviceDescription& device) {
  nlohmann::json heaps = nlohmann::json::array();
  for (const auto& heap : device.memory_heaps)
    heaps.push_back({{"bytes", heap.bytes}, {"device_local", heap.device_local}});
  return {
      {"index", device.index},
      {"name", device.name},
      {"uuid", device.uuid},
      {"type", device_type_name(device.type)},
      {"is_cpu", device.is_cpu},
      {"api_version", version_text(device.api_version)},
      // Vendor-encoded; driver_version_text reads it as VK_MAKE_VERSION, as most drivers mean it.
      {"driver_version", device.driver_version},
      {"driver_version_text", version_text(device.driver_version)},
      {"max_storage_buffer_bytes", device.max_storage_buffer_bytes},
      {"max_texel_buffer_elements", device.max_texel_buffer_elements},
      {"max_memory_allocation_bytes", device.max_memory_allocation_bytes},
      {"max_compute_shared_memory_bytes", device.max_compute_shared_memory_bytes},
      {"subgroup_size", device.subgroup_size},
      {"device_memory_bytes", device.device_memory_bytes},
      {"timestamps_supported", device.timestamps_supported},
      {"storage_16bit", device.storage_16bit},
      {"driver_name", device.driver_name},
      {"driver_info", device.driver_info},
      {"memory_heaps", heaps},
  };
}

}  // namespace vkflow::cli
