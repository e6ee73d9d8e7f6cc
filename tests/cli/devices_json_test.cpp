// `vkflow devices --json`: the schema of the list (every field, with its JSON type), and its
// values against what the Vulkan loader itself reports for each device (the oracle: asked
// here, without the library).
#include <gtest/gtest.h>
#include <vulkan/vulkan.h>

#include <algorithm>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "tool_runner.hpp"

namespace vkflow {
namespace {

// One device as the loader describes it, through core Vulkan 1.1 queries.
struct LoaderDevice {
  VkPhysicalDeviceProperties properties{};
  std::string uuid;
  uint64_t max_memory_allocation = 0;
  uint64_t largest_device_local_heap = 0;
  bool storage_16bit = false;
  std::string driver_name, driver_info;
  VkPhysicalDeviceMemoryProperties memory{};
};

std::vector<LoaderDevice> loader_devices() {
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_2;
  VkInstanceCreateInfo ici{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ici.pApplicationInfo = &app;
  VkInstance instance = VK_NULL_HANDLE;
  if (vkCreateInstance(&ici, nullptr, &instance) != VK_SUCCESS) return {};
  uint32_t count = 0;
  vkEnumeratePhysicalDevices(instance, &count, nullptr);
  std::vector<VkPhysicalDevice> handles(count);
  vkEnumeratePhysicalDevices(instance, &count, handles.data());
  std::vector<LoaderDevice> devices;
  for (VkPhysicalDevice handle : handles) {
    VkPhysicalDeviceIDProperties id{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_ID_PROPERTIES};
    VkPhysicalDeviceDriverProperties driver{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES};
    VkPhysicalDeviceProperties base{};
    vkGetPhysicalDeviceProperties(handle, &base);
    if (base.apiVersion >= VK_API_VERSION_1_2) id.pNext = &driver;
    VkPhysicalDeviceMaintenance3Properties maintenance{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES};
    maintenance.pNext = &id;
    VkPhysicalDeviceProperties2 properties{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2};
    properties.pNext = &maintenance;
    vkGetPhysicalDeviceProperties2(handle, &properties);
    LoaderDevice d;
    d.properties = properties.properties;
    for (uint8_t byte : id.deviceUUID) {
      char hex[3];
      std::snprintf(hex, sizeof hex, "%02x", byte);
      d.uuid += hex;
    }
    d.max_memory_allocation = maintenance.maxMemoryAllocationSize;
    if (base.apiVersion >= VK_API_VERSION_1_2) {
      d.driver_name = driver.driverName;
      d.driver_info = driver.driverInfo;
    }
    VkPhysicalDevice16BitStorageFeatures storage16{
        VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
    VkPhysicalDeviceFeatures2 features{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
    features.pNext = &storage16;
    if (d.properties.apiVersion >= VK_API_VERSION_1_1) {
      vkGetPhysicalDeviceFeatures2(handle, &features);
      d.storage_16bit = storage16.storageBuffer16BitAccess == VK_TRUE;
    }
    VkPhysicalDeviceMemoryProperties& memory = d.memory;
    vkGetPhysicalDeviceMemoryProperties(handle, &memory);
    for (uint32_t h = 0; h < memory.memoryHeapCount; ++h)
      if (memory.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
        d.largest_device_local_heap =
            std::max<uint64_t>(d.largest_device_local_heap, memory.memoryHeaps[h].size);
    devices.push_back(d);
  }
  vkDestroyInstance(instance, nullptr);
  return devices;
}

std::string version_text(uint32_t v) {
  return std::to_string(VK_API_VERSION_MAJOR(v)) + "." + std::to_string(VK_API_VERSION_MINOR(v)) +
         "." + std::to_string(VK_API_VERSION_PATCH(v));
}

class DevicesJson : public testing::ToolTest {};

TEST_F(DevicesJson, ListsEveryDeviceWithTheLoadersValues) {
  const auto r = run({"devices", "--json"});
  ASSERT_EQ(r.status, 0) << r.err;
  const auto report = nlohmann::json::parse(r.out);  // the whole stdout is one object
  ASSERT_TRUE(report.is_object());
  EXPECT_EQ(report.size(), 1u) << report.dump();
  const auto& devices = report.at("devices");
  ASSERT_TRUE(devices.is_array());
  const std::vector<LoaderDevice> loader = loader_devices();
  ASSERT_FALSE(loader.empty()) << "the loader reports no device";
  ASSERT_EQ(devices.size(), loader.size());

  const char* const strings[] = {
      "name", "uuid", "type", "api_version", "driver_version_text", "driver_name", "driver_info"};
  const char* const numbers[] = {"index",
                                 "driver_version",
                                 "max_storage_buffer_bytes",
                                 "max_texel_buffer_elements",
                                 "max_memory_allocation_bytes",
                                 "max_compute_shared_memory_bytes",
                                 "subgroup_size",
                                 "device_memory_bytes"};
  const char* const flags[] = {"is_cpu", "timestamps_supported", "storage_16bit"};
  for (size_t i = 0; i < devices.size(); ++i) {
    SCOPED_TRACE("device " + std::to_string(i));
    const auto& d = devices[i];
    ASSERT_TRUE(d.is_object());
    for (const char* key : strings) EXPECT_TRUE(d.at(key).is_string()) << key;
    for (const char* key : numbers) EXPECT_TRUE(d.at(key).is_number_unsigned()) << key;
    for (const char* key : flags) EXPECT_TRUE(d.at(key).is_boolean()) << key;
    EXPECT_EQ(d.size(), std::size(strings) + std::size(numbers) + std::size(flags) + 1) << d.dump();

    const LoaderDevice& want = loader[i];
    const VkPhysicalDeviceProperties& p = want.properties;
    EXPECT_EQ(d.at("index").get<size_t>(), i);
    EXPECT_EQ(d.at("name").get<std::string>(), std::string(p.deviceName));
    EXPECT_EQ(d.at("uuid").get<std::string>(), want.uuid);
    const std::string type = p.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU            ? "cpu"
                             : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU ? "discrete-gpu"
                             : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU
                                 ? "integrated-gpu"
                             : p.deviceType == VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU ? "virtual-gpu"
                                                                                   : "other";
    EXPECT_EQ(d.at("type").get<std::string>(), type);
    EXPECT_EQ(d.at("is_cpu").get<bool>(), p.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU);
    EXPECT_EQ(d.at("api_version").get<std::string>(), version_text(p.apiVersion));
    EXPECT_EQ(d.at("driver_version").get<uint32_t>(), p.driverVersion);
    EXPECT_EQ(d.at("driver_version_text").get<std::string>(), version_text(p.driverVersion));
    EXPECT_EQ(d.at("max_storage_buffer_bytes").get<uint64_t>(), p.limits.maxStorageBufferRange);
    // vkflow may use fewer (VKFLOW_MAX_TEXEL_ELEMENTS), never more.
    EXPECT_LE(d.at("max_texel_buffer_elements").get<uint64_t>(), p.limits.maxTexelBufferElements);
    EXPECT_GT(d.at("max_texel_buffer_elements").get<uint64_t>(), 0u);
    EXPECT_EQ(d.at("max_memory_allocation_bytes").get<uint64_t>(), want.max_memory_allocation);
    EXPECT_EQ(d.at("max_compute_shared_memory_bytes").get<uint32_t>(),
              p.limits.maxComputeSharedMemorySize);
    EXPECT_EQ(d.at("device_memory_bytes").get<uint64_t>(), want.largest_device_local_heap);
    EXPECT_GT(d.at("device_memory_bytes").get<uint64_t>(), 0u);
    EXPECT_EQ(d.at("storage_16bit").get<bool>(), want.storage_16bit);
    EXPECT_EQ(d.at("driver_name").get<std::string>(), want.driver_name);
    EXPECT_EQ(d.at("driver_info").get<std::string>(), want.driver_info);
    const auto& heaps = d.at("memory_heaps");
    ASSERT_EQ(heaps.size(), want.memory.memoryHeapCount);
    for (uint32_t h = 0; h < want.memory.memoryHeapCount; ++h) {
      EXPECT_EQ(heaps[h].size(), 2u) << heaps[h].dump();
      EXPECT_EQ(heaps[h].at("bytes").get<uint64_t>(), want.memory.memoryHeaps[h].size);
      EXPECT_EQ(heaps[h].at("device_local").get<bool>(),
                (want.memory.memoryHeaps[h].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT) != 0);
    }
  }
}

TEST_F(DevicesJson, TheTableNamesTheSameDevices) {
  const auto json = run({"devices", "--json"});
  const auto table = run({"devices"});
  ASSERT_EQ(json.status, 0) << json.err;
  ASSERT_EQ(table.status, 0) << table.err;
  // Held in a variable: a range-for keeps only the last temporary alive, not parse()'s.
  const auto parsed = nlohmann::json::parse(json.out);
  for (const auto& d : parsed.at("devices")) {
    EXPECT_NE(table.out.find(d.at("name").get<std::string>()), std::string::npos) << table.out;
    EXPECT_NE(table.out.find("uuid " + d.at("uuid").get<std::string>()), std::string::npos)
        << table.out;
  }
  expect_failure(run({"devices", "--jsn"}), 2, {"--jsn"});
}

}  // namespace
}  // namespace vkflow
