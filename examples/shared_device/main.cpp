// An application that owns its Vulkan device lends it to vkflow: vkflow uses the given queue,
// taking the application's queue lock around each submission, and never destroys the handles.
//   shared_device WEIGHTS
#include <vkflow/vkflow.hpp>

#include <cstdio>
#include <mutex>
#include <vector>

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: %s WEIGHTS\n", argv[0]);
    return 2;
  }
  // The application's own instance, device and compute queue.
  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_2;
  VkInstanceCreateInfo ici{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ici.pApplicationInfo = &app;
  VkInstance instance = VK_NULL_HANDLE;
  if (vkCreateInstance(&ici, nullptr, &instance) != VK_SUCCESS) return 1;
  uint32_t count = 0;
  vkEnumeratePhysicalDevices(instance, &count, nullptr);
  std::vector<VkPhysicalDevice> physical(count);
  vkEnumeratePhysicalDevices(instance, &count, physical.data());
  if (count == 0) return 1;
  uint32_t families = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(physical[0], &families, nullptr);
  std::vector<VkQueueFamilyProperties> props(families);
  vkGetPhysicalDeviceQueueFamilyProperties(physical[0], &families, props.data());
  uint32_t family = 0;
  while (family < families && !(props[family].queueFlags & VK_QUEUE_COMPUTE_BIT)) ++family;
  if (family == families) return 1;
  const float priority = 1.f;
  VkDeviceQueueCreateInfo qci{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  qci.queueFamilyIndex = family;
  qci.queueCount = 1;
  qci.pQueuePriorities = &priority;
  VkDeviceCreateInfo dci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  dci.queueCreateInfoCount = 1;
  dci.pQueueCreateInfos = &qci;
  VkDevice device = VK_NULL_HANDLE;
  if (vkCreateDevice(physical[0], &dci, nullptr, &device) != VK_SUCCESS) return 1;
  VkQueue queue = VK_NULL_HANDLE;
  vkGetDeviceQueue(device, family, 0, &queue);

  std::mutex queue_mutex;  // the application's rule for its queue
  int status = 1;
  {
    vkflow::ExternalDevice shared;
    shared.instance = instance;
    shared.physical_device = physical[0];
    shared.device = device;
    shared.queue_family = family;
    shared.queue = queue;
    shared.lock_queue = [&] { queue_mutex.lock(); };
    shared.unlock_queue = [&] { queue_mutex.unlock(); };
    auto engine = vkflow::Engine::create(std::filesystem::path(argv[1]), shared);
    if (!engine.ok()) {
      std::fprintf(stderr, "vkflow: %s\n", engine.error().message.c_str());
    } else if (auto session = (*engine)->create_session(); session.ok()) {
      // A synthetic pair: a gradient and the same gradient two pixels to the right.
      const int w = 160, h = 128;
      std::vector<uint8_t> a(size_t(w) * h * 3), b(a.size());
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
          for (int c = 0; c < 3; ++c) {
            a[(size_t(y) * w + x) * 3 + c] = uint8_t((x * 3 + y * 5 + c * 40) % 256);
            b[(size_t(y) * w + x) * 3 + c] = uint8_t(((x - 2) * 3 + y * 5 + c * 40) % 256);
          }
      std::vector<float> flow(size_t(w) * h * 2);
      vkflow::EstimateOptions options;
      options.iterations = 4;
      const vkflow::Status st = (*session)->estimate_into({a.data(), w, h}, {b.data(), w, h},
                                                          options, {flow.data(), w, h});
      if (st.ok()) {
        std::printf("flow on the application's device (%s): first pixel (%.3f, %.3f)\n",
                    (*engine)->device().name.c_str(), flow[0], flow[1]);
        status = 0;
      } else {
        std::fprintf(stderr, "vkflow: %s\n", st.error().message.c_str());
      }
    } else {
      std::fprintf(stderr, "vkflow: %s\n", session.error().message.c_str());
    }
  }  // vkflow is done with the device here
  vkDestroyDevice(device, nullptr);
  vkDestroyInstance(instance, nullptr);
  return status;
}
