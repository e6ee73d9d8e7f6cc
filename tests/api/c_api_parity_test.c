/* The parts of the C API that mirror the C++ API beyond one estimate, from C: device listing
 * (checked against the Vulkan loader itself), device memory, per-stage timings, the flow written to
 * a device buffer (against the same flow in host memory, bit for bit), and the input formats (each
 * against an 8-bit RGB picture that means the same, bit for bit).
 * Usage: c_api_parity_test WEIGHTS FIXTURE (build/golden files). Exit status 0 on success,
 * 1 on a failed check, 77 when the fixtures are missing. */
#include <math.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "c_test_support.h"
#include "vkflow/vkflow.h"

enum { kWidth = 160, kHeight = 128, kIterations = 3 };
#define PLANE ((size_t)kWidth * kHeight)

static int flows_equal(const float* a, const float* b, size_t floats) {
  return memcmp(a, b, floats * sizeof(float)) == 0;
}

/* ---- device listing -------------------------------------------------------------------- */

/* What the loader says about device `index`, asked directly (the oracle for vkflow's list). */
static int loader_properties(uint32_t index, uint32_t* count, VkPhysicalDeviceProperties* props) {
  VkApplicationInfo app = {.sType = VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.apiVersion = VK_API_VERSION_1_2;
  VkInstanceCreateInfo ici = {.sType = VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ici.pApplicationInfo = &app;
  VkInstance instance = VK_NULL_HANDLE;
  if (vkCreateInstance(&ici, NULL, &instance) != VK_SUCCESS) return 0;
  VkPhysicalDevice devices[16];
  *count = 16;
  const VkResult listed = vkEnumeratePhysicalDevices(instance, count, devices);
  const int ok = (listed == VK_SUCCESS || listed == VK_INCOMPLETE) && index < *count;
  if (ok) vkGetPhysicalDeviceProperties(devices[index], props);
  vkDestroyInstance(instance, NULL);
  return ok;
}

static void check_device_listing(void) {
  uint32_t count = 0;
  CHECK(vkflow_device_count(&count) == VKFLOW_OK);
  CHECK(count >= 1);
  CHECK(vkflow_device_count(NULL) == VKFLOW_ERROR_INVALID_ARGUMENT);
  for (uint32_t i = 0; i < count; ++i) {
    vkflow_device_info info;
    memset(&info, 0x7F, sizeof info);
    info.struct_size = sizeof info;
    CHECK(vkflow_get_device_info(i, &info) == VKFLOW_OK);
    CHECK(info.struct_size == sizeof info);
    CHECK(info.index == i);
    uint32_t loader_count = 0;
    VkPhysicalDeviceProperties props;
    CHECK(loader_properties(i, &loader_count, &props));
    CHECK(loader_count == count);
    CHECK(strcmp(info.name, props.deviceName) == 0);
    CHECK(info.type == (int32_t)props.deviceType);
    CHECK(info.is_cpu == (props.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU));
    CHECK(info.api_version == props.apiVersion);
    CHECK(info.driver_version == props.driverVersion);
    CHECK(info.max_storage_buffer_bytes == props.limits.maxStorageBufferRange);
    CHECK(info.max_texel_buffer_elements <= props.limits.maxTexelBufferElements);
    CHECK(info.max_compute_shared_memory_bytes == props.limits.maxComputeSharedMemorySize);
    CHECK(info.device_memory_bytes > 0);
    CHECK(strlen(info.uuid) == 2 * VK_UUID_SIZE);
    CHECK(strspn(info.uuid, "0123456789abcdef") == 2 * VK_UUID_SIZE);
    printf("device %u: %s, uuid %s, storage buffers up to %llu MiB\n", info.index, info.name,
           info.uuid, (unsigned long long)(info.max_storage_buffer_bytes >> 20));
  }
  /* An older caller's shorter struct: only its fields are written, and struct_size says so. */
  vkflow_device_info old;
  memset(&old, 0x7F, sizeof old);
  old.struct_size = (uint32_t)offsetof(vkflow_device_info, type);
  CHECK(vkflow_get_device_info(0, &old) == VKFLOW_OK);
  CHECK(old.struct_size == offsetof(vkflow_device_info, type));
  CHECK(strlen(old.name) > 0);
  CHECK(old.type == 0x7F7F7F7F && old.max_storage_buffer_bytes == 0x7F7F7F7F7F7F7F7FULL);

  vkflow_device_info past;
  past.struct_size = sizeof past;
  CHECK(vkflow_get_device_info(count, &past) == VKFLOW_ERROR_INVALID_ARGUMENT);
  CHECK(strstr(vkflow_last_error_message(), "no device") != NULL);
  CHECK(vkflow_get_device_info(0, NULL) == VKFLOW_ERROR_INVALID_ARGUMENT);
  past.struct_size = 0;
  CHECK(vkflow_get_device_info(0, &past) == VKFLOW_ERROR_INVALID_ARGUMENT);
}

static void check_engine_device(vkflow_engine engine) {
  vkflow_device_info info;
  info.struct_size = sizeof info;
  CHECK(vkflow_engine_get_device_info(engine, &info) == VKFLOW_OK);
  CHECK(strcmp(info.name, vkflow_engine_device_name(engine)) == 0);
  vkflow_device_info listed;
  listed.struct_size = sizeof listed;
  CHECK(vkflow_get_device_info(info.index, &listed) == VKFLOW_OK);
  CHECK(strcmp(listed.uuid, info.uuid) == 0);

  vkflow_vulkan_handles handles;
  handles.struct_size = sizeof handles;
  CHECK(vkflow_engine_get_vulkan_handles(engine, &handles) == VKFLOW_OK);
  CHECK(handles.instance && handles.physical_device && handles.device);
  VkPhysicalDeviceProperties props;
  vkGetPhysicalDeviceProperties(handles.physical_device, &props);
  CHECK(strcmp(props.deviceName, info.name) == 0);
  CHECK(vkflow_engine_get_vulkan_handles(engine, NULL) == VKFLOW_ERROR_INVALID_ARGUMENT);
}

/* ---- device memory -------------------------------------------------------------------- */

static vkflow_memory_stats memory_of(vkflow_engine engine) {
  vkflow_memory_stats m;
  memset(&m, 0, sizeof m);
  m.struct_size = sizeof m;
  CHECK(vkflow_engine_get_memory_stats(engine, &m) == VKFLOW_OK);
  CHECK(m.struct_size == sizeof m);
  /* Live buffers lie in reserved blocks, and never exceed their own peak. */
  CHECK(m.live_bytes <= m.peak_live_bytes && m.peak_live_bytes <= m.reserved_bytes);
  return m;
}

/* ---- timings --------------------------------------------------------------------------- */

static void check_timings(vkflow_session session, int timestamps_supported) {
  uint32_t count = 99;
  CHECK(vkflow_session_get_timings(session, NULL, 0, &count) == VKFLOW_OK);
  if (!timestamps_supported) {
    CHECK(count == 0);
    return;
  }
  /* The stages of a full-resolution estimate, in order (include/vkflow/vkflow.h). */
  const char* expected[] = {"encoders",    "correlation", "iteration 1",
                            "iteration 2", "iteration 3", "upsampling"};
  const uint32_t stages = sizeof expected / sizeof expected[0];
  CHECK(count == stages);
  vkflow_stage_time times[8];
  memset(times, 0, sizeof times);
  uint32_t got = 0;
  CHECK(vkflow_session_get_timings(session, times, 8, &got) == VKFLOW_OK);
  CHECK(got == stages);
  double total = 0;
  for (uint32_t i = 0; i < stages && i < got; ++i) {
    CHECK(strcmp(times[i].label, expected[i]) == 0);
    CHECK(times[i].milliseconds >= 0 && isfinite(times[i].milliseconds));
    total += times[i].milliseconds;
    printf("  %-12s %8.3f ms\n", times[i].label, times[i].milliseconds);
  }
  CHECK(total > 0);
  /* Fewer slots than stages: the first ones, and the full count. */
  vkflow_stage_time first[2];
  memset(first, 0, sizeof first);
  CHECK(vkflow_session_get_timings(session, first, 2, &got) == VKFLOW_OK);
  CHECK(got == stages);
  CHECK(strcmp(first[1].label, "correlation") == 0);
  CHECK(vkflow_session_get_timings(session, NULL, 2, &got) == VKFLOW_ERROR_INVALID_ARGUMENT);
  CHECK(vkflow_session_get_timings(session, first, 2, NULL) == VKFLOW_ERROR_INVALID_ARGUMENT);
}

/* ---- the flow in a device buffer ------------------------------------------------------- */

/* A host-visible buffer on the engine's device, for the test to fill and read. */
typedef struct {
  VkDevice device;
  VkBuffer buffer;
  VkDeviceMemory memory;
  void* mapped;
} HostVisibleBuffer;

static int create_buffer(const vkflow_vulkan_handles* h, VkDeviceSize size,
                         HostVisibleBuffer* out) {
  memset(out, 0, sizeof *out);
  out->device = h->device;
  VkBufferCreateInfo bci = {.sType = VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  bci.size = size;
  bci.usage = VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;
  if (vkCreateBuffer(h->device, &bci, NULL, &out->buffer) != VK_SUCCESS) return 0;
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(h->device, out->buffer, &req);
  VkPhysicalDeviceMemoryProperties mem;
  vkGetPhysicalDeviceMemoryProperties(h->physical_device, &mem);
  const VkMemoryPropertyFlags want =
      VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
  uint32_t type = 0;
  while (type < mem.memoryTypeCount && !((req.memoryTypeBits & (1u << type)) &&
                                         (mem.memoryTypes[type].propertyFlags & want) == want))
    ++type;
  if (type == mem.memoryTypeCount) return 0;
  VkMemoryAllocateInfo mai = {.sType = VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  mai.allocationSize = req.size;
  mai.memoryTypeIndex = type;
  if (vkAllocateMemory(h->device, &mai, NULL, &out->memory) != VK_SUCCESS) return 0;
  if (vkBindBufferMemory(h->device, out->buffer, out->memory, 0) != VK_SUCCESS) return 0;
  return vkMapMemory(h->device, out->memory, 0, VK_WHOLE_SIZE, 0, &out->mapped) == VK_SUCCESS;
}

static void destroy_buffer(HostVisibleBuffer* b) {
  if (b->mapped) vkUnmapMemory(b->device, b->memory);
  if (b->buffer) vkDestroyBuffer(b->device, b->buffer, NULL);
  if (b->memory) vkFreeMemory(b->device, b->memory, NULL);
}

/* The planar (u plane, v plane) device layout against interleaved host flow. */
static int planar_equals(const unsigned char* bytes, const float* interleaved) {
  int same = 1;
  for (size_t p = 0; p < PLANE && same; ++p) {
    float u, v;
    memcpy(&u, bytes + p * sizeof(float), sizeof u);
    memcpy(&v, bytes + (PLANE + p) * sizeof(float), sizeof v);
    same = memcmp(&u, &interleaved[2 * p], sizeof u) == 0 &&
           memcmp(&v, &interleaved[2 * p + 1], sizeof v) == 0;
  }
  return same;
}

static void check_device_output(vkflow_engine engine, vkflow_session session, const vkflow_image* a,
                                const vkflow_image* b, const vkflow_estimate_options* options,
                                const float* want) {
  vkflow_vulkan_handles handles;
  handles.struct_size = sizeof handles;
  CHECK(vkflow_engine_get_vulkan_handles(engine, &handles) == VKFLOW_OK);
  const VkDeviceSize lead = 256, flow_bytes = 2 * PLANE * sizeof(float);
  HostVisibleBuffer flow, in1, in2;
  const size_t image_bytes = PLANE * 3;
  CHECK(create_buffer(&handles, lead + flow_bytes, &flow));
  CHECK(create_buffer(&handles, image_bytes, &in1));
  CHECK(create_buffer(&handles, image_bytes, &in2));
  if (!flow.mapped || !in1.mapped || !in2.mapped) return;

  /* Host images in, the flow into the device buffer after `lead` bytes it must not touch. */
  memset(flow.mapped, 0xAB, lead + flow_bytes);
  const vkflow_device_flow_buffer out = {flow.buffer, lead, flow_bytes, kWidth, kHeight};
  vkflow_status status = vkflow_session_estimate_to_device(session, a, b, options, &out);
  if (status != VKFLOW_OK) fprintf(stderr, "to device: %s\n", vkflow_last_error_message());
  CHECK(status == VKFLOW_OK);
  const unsigned char* bytes = flow.mapped;
  CHECK(planar_equals(bytes + lead, want));
  int lead_untouched = 1;
  for (VkDeviceSize i = 0; i < lead; ++i) lead_untouched = lead_untouched && bytes[i] == 0xAB;
  CHECK(lead_untouched);

  /* Device images in, device flow out: nothing passes through the host. */
  memcpy(in1.mapped, a->data, image_bytes);
  memcpy(in2.mapped, b->data, image_bytes);
  memset(flow.mapped, 0, lead + flow_bytes);
  const vkflow_device_image d1 = {in1.buffer, 0, kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_device_image d2 = {in2.buffer, 0, kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  status = vkflow_session_estimate_device_to_device(session, &d1, &d2, options, &out);
  if (status != VKFLOW_OK) fprintf(stderr, "device to device: %s\n", vkflow_last_error_message());
  CHECK(status == VKFLOW_OK);
  CHECK(planar_equals(bytes + lead, want));

  /* Refusals: a buffer too small for the flow, a null buffer, a null output. */
  const vkflow_device_flow_buffer small = {flow.buffer, lead, flow_bytes - 4, kWidth, kHeight};
  CHECK(vkflow_session_estimate_to_device(session, a, b, options, &small) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  const vkflow_device_flow_buffer null_buffer = {VK_NULL_HANDLE, 0, flow_bytes, kWidth, kHeight};
  CHECK(vkflow_session_estimate_to_device(session, a, b, options, &null_buffer) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  CHECK(vkflow_session_estimate_device_to_device(session, &d1, &d2, options, NULL) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  destroy_buffer(&flow);
  destroy_buffer(&in1);
  destroy_buffer(&in2);
}

/* ---- input formats --------------------------------------------------------------------- */

static float* estimate_of(vkflow_session session, const vkflow_image* a, const vkflow_image* b,
                          const vkflow_estimate_options* options) {
  float* flow = malloc(2 * PLANE * sizeof(float));
  const vkflow_flow_buffer out = {flow, kWidth, kHeight, 0};
  const vkflow_status status = vkflow_session_estimate(session, a, b, options, &out);
  if (status != VKFLOW_OK) {
    fprintf(stderr, "estimate: %s\n", vkflow_last_error_message());
    ++failures;
    free(flow);
    return NULL;
  }
  return flow;
}

/* Both estimates succeeded and gave the same bits; frees both. */
static int same_flow(float* got, float* want) {
  const int same = got && want && flows_equal(got, want, 2 * PLANE);
  free(got);
  free(want);
  return same;
}

static void check_input_formats(vkflow_session session, const unsigned char* rgb1,
                                const unsigned char* rgb2, const vkflow_estimate_options* options) {
  const unsigned char* rgb[2] = {rgb1, rgb2};
  unsigned char *gray[2], *gray_rgb[2], *binary_rgb[2], *nv12[2];
  uint16_t *gray16[2], *rgb16[2];
  const size_t nv12_stride = kWidth + 6; /* padded rows: the stride must be honoured */
  for (int i = 0; i < 2; ++i) {
    gray[i] = malloc(PLANE);
    gray_rgb[i] = malloc(PLANE * 3);
    binary_rgb[i] = malloc(PLANE * 3);
    gray16[i] = malloc(PLANE * sizeof(uint16_t));
    rgb16[i] = malloc(PLANE * 3 * sizeof(uint16_t));
    nv12[i] = malloc(nv12_stride * (kHeight + kHeight / 2));
    memset(nv12[i], 0x5A, nv12_stride * (kHeight + kHeight / 2));
    for (size_t p = 0; p < PLANE; ++p) {
      const unsigned char g = rgb[i][3 * p + 1]; /* the green channel as the gray picture */
      gray[i][p] = g;
      gray16[i][p] = (uint16_t)(g * 257);
      const int bright = g >= 128;
      for (int k = 0; k < 3; ++k) {
        gray_rgb[i][3 * p + k] = g;
        binary_rgb[i][3 * p + k] = bright ? 255 : 0;
        rgb16[i][3 * p + k] = (uint16_t)(rgb[i][3 * p + k] * 257);
      }
      /* BT.601 limited range: Y 16 is black and 235 white, exactly (with neutral chroma). */
      nv12[i][(p / kWidth) * nv12_stride + p % kWidth] = bright ? 235 : 16;
    }
    for (int r = 0; r < kHeight / 2; ++r) /* neutral chroma: U = V = 128 */
      memset(nv12[i] + (size_t)(kHeight + r) * nv12_stride, 128, kWidth);
  }

  /* Gray8: the flow of the RGB picture with three equal channels. */
  vkflow_image a = {gray[0], kWidth, kHeight, 0, VKFLOW_PIXEL_GRAY8};
  vkflow_image b = {gray[1], kWidth, kHeight, 0, VKFLOW_PIXEL_GRAY8};
  const vkflow_image ra = {gray_rgb[0], kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image rb = {gray_rgb[1], kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  float* gray_flow = estimate_of(session, &a, &b, options);
  float* gray_rgb_flow = estimate_of(session, &ra, &rb, options);
  CHECK(gray_flow && gray_rgb_flow && flows_equal(gray_flow, gray_rgb_flow, 2 * PLANE));
  free(gray_rgb_flow);

  /* Gray16 and RGB16: v * 257 is the 8-bit v exactly. */
  a = (vkflow_image){(const uint8_t*)gray16[0], kWidth, kHeight, 0, VKFLOW_PIXEL_GRAY16};
  b = (vkflow_image){(const uint8_t*)gray16[1], kWidth, kHeight, 0, VKFLOW_PIXEL_GRAY16};
  CHECK(same_flow(estimate_of(session, &a, &b, options), gray_flow)); /* frees both */
  a = (vkflow_image){(const uint8_t*)rgb16[0], kWidth, kHeight, 0, VKFLOW_PIXEL_RGB16};
  b = (vkflow_image){(const uint8_t*)rgb16[1], kWidth, kHeight, 0, VKFLOW_PIXEL_RGB16};
  const vkflow_image c1 = {rgb1, kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image c2 = {rgb2, kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  CHECK(same_flow(estimate_of(session, &a, &b, options), estimate_of(session, &c1, &c2, options)));

  /* NV12 with Y at 16 and 235 and neutral chroma: black and white, so the flow of the 0 / 255
   * RGB picture (the same Y bytes read as gray would give another flow). */
  a = (vkflow_image){nv12[0], kWidth, kHeight, nv12_stride, VKFLOW_PIXEL_NV12};
  b = (vkflow_image){nv12[1], kWidth, kHeight, nv12_stride, VKFLOW_PIXEL_NV12};
  const vkflow_image ba = {binary_rgb[0], kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image bb = {binary_rgb[1], kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  CHECK(same_flow(estimate_of(session, &a, &b, options), estimate_of(session, &ba, &bb, options)));

  /* Refused layouts: NV12 of odd width, a stride shorter than a row, an unknown format. */
  a.width = kWidth - 1;
  b.width = kWidth - 1;
  float* refused = malloc(2 * PLANE * sizeof(float));
  const vkflow_flow_buffer out = {refused, kWidth - 1, kHeight, 0};
  CHECK(vkflow_session_estimate(session, &a, &b, options, &out) == VKFLOW_ERROR_INVALID_ARGUMENT);
  CHECK(strstr(vkflow_last_error_message(), "even") != NULL);
  const vkflow_image short_rows = {gray[0], kWidth, kHeight, kWidth - 1, VKFLOW_PIXEL_GRAY8};
  const vkflow_flow_buffer full = {refused, kWidth, kHeight, 0};
  CHECK(vkflow_session_estimate(session, &short_rows, &short_rows, options, &full) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  const vkflow_image unknown = {gray[0], kWidth, kHeight, 0, 42};
  CHECK(vkflow_session_estimate(session, &unknown, &unknown, options, &full) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  free(refused);

  for (int i = 0; i < 2; ++i) {
    free(gray[i]);
    free(gray_rgb[i]);
    free(binary_rgb[i]);
    free(gray16[i]);
    free(rgb16[i]);
    free(nv12[i]);
  }
}

/* VKFLOW_PRECISION_FP16 through the options struct: an engine whose flow stays within the
 * C++ tests' fp16 bound of the fp32 flow (tests/api/engine_test.cpp: 0.15 px against
 * torchvision, which the fp32 flow matches to 1e-4 px), and an unknown precision refused. */
static void check_precision(const char* weights, const vkflow_image* a, const vkflow_image* b,
                            const vkflow_estimate_options* options, const float* fp32_flow,
                            int storage_16bit) {
  vkflow_engine_options engine_options;
  vkflow_engine_options_init(&engine_options);
  CHECK(engine_options.precision == VKFLOW_PRECISION_FP32);
  engine_options.precision = 7;
  vkflow_engine engine = NULL;
  CHECK(vkflow_engine_create_from_file(weights, &engine_options, &engine) ==
        VKFLOW_ERROR_INVALID_ARGUMENT);
  if (!storage_16bit) return;
  engine_options.precision = VKFLOW_PRECISION_FP16;
  CHECK(vkflow_engine_create_from_file(weights, &engine_options, &engine) == VKFLOW_OK);
  if (!engine) return;
  vkflow_session session = NULL;
  CHECK(vkflow_session_create(engine, &session) == VKFLOW_OK);
  float* half_flow = session ? estimate_of(session, a, b, options) : NULL;
  CHECK(half_flow != NULL);
  if (half_flow) {
    float worst = 0.f;
    for (size_t i = 0; i < 2 * PLANE; ++i) {
      const float d = fabsf(half_flow[i] - fp32_flow[i]);
      if (!(d <= worst)) worst = d;
    }
    printf("fp16 against fp32: max |diff| %g px\n", (double)worst);
    CHECK(worst <= 0.15f);
  }
  free(half_flow);
  vkflow_session_destroy(session);
  vkflow_engine_destroy(engine);
}

int main(int argc, char** argv) {
  if (argc != 3) {
    fprintf(stderr, "usage: %s WEIGHTS FIXTURE\n", argv[0]);
    return 1;
  }
  size_t fixture_size = 0;
  unsigned char* fixture = read_file(argv[2], &fixture_size);
  if (!fixture) {
    fprintf(stderr, "fixture %s missing\n", argv[2]);
    return 77;
  }
  size_t n1 = 0, n2 = 0;
  const unsigned char* image1 = tensor_data(fixture, fixture_size, "image1", &n1);
  const unsigned char* image2 = tensor_data(fixture, fixture_size, "image2", &n2);
  CHECK(image1 && image2 && n1 == PLANE * 3 && n2 == n1);
  if (failures) return 1;

  check_device_listing();

  vkflow_engine engine = NULL;
  vkflow_status status = vkflow_engine_create_from_file(argv[1], NULL, &engine);
  if (status != VKFLOW_OK) {
    fprintf(stderr, "engine: %s\n", vkflow_last_error_message());
    return 1;
  }
  check_engine_device(engine);
  /* The weights are on the device before any session. */
  const vkflow_memory_stats at_start = memory_of(engine);
  CHECK(at_start.live_bytes > 0 && at_start.allocations >= 1);
  CHECK(vkflow_engine_get_memory_stats(engine, NULL) == VKFLOW_ERROR_INVALID_ARGUMENT);
  vkflow_session session = NULL;
  CHECK(vkflow_session_create(engine, &session) == VKFLOW_OK);

  vkflow_estimate_options options;
  vkflow_estimate_options_init(&options);
  options.iterations = kIterations; /* the equalities hold bit for bit at any count */
  const vkflow_image a = {image1, kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  const vkflow_image b = {image2, kWidth, kHeight, 0, VKFLOW_PIXEL_RGB8};
  uint32_t count = 99;
  CHECK(vkflow_session_get_timings(session, NULL, 0, &count) == VKFLOW_OK && count == 0);
  float* host_flow = estimate_of(session, &a, &b, &options);
  vkflow_device_info device;
  device.struct_size = sizeof device;
  CHECK(vkflow_engine_get_device_info(engine, &device) == VKFLOW_OK);
  check_timings(session, device.timestamps_supported);
  if (host_flow) check_device_output(engine, session, &a, &b, &options, host_flow);
  check_input_formats(session, image1, image2, &options);
  if (host_flow) check_precision(argv[1], &a, &b, &options, host_flow, device.storage_16bit);

  /* A session's buffers hold at least the two images as float RGB and the full-resolution
   * flow (8 floats a pixel); destroyed, they go back to the blocks, which stay reserved. */
  const vkflow_memory_stats with_session = memory_of(engine);
  printf("device memory: %llu bytes live before the session, %llu with it, %llu reserved\n",
         (unsigned long long)at_start.live_bytes, (unsigned long long)with_session.live_bytes,
         (unsigned long long)with_session.reserved_bytes);
  CHECK(with_session.live_bytes >= at_start.live_bytes + 8 * PLANE * sizeof(float));
  /* A destroyed session's timings are refused like every other call on it. */
  vkflow_session_destroy(session);
  const vkflow_memory_stats after_session = memory_of(engine);
  CHECK(after_session.live_bytes == at_start.live_bytes);
  CHECK(after_session.reserved_bytes == with_session.reserved_bytes);
  CHECK(after_session.peak_live_bytes == with_session.peak_live_bytes);
  CHECK(vkflow_session_get_timings(session, NULL, 0, &count) == VKFLOW_ERROR_INVALID_HANDLE);
  vkflow_engine_destroy(engine);
  CHECK(vkflow_engine_get_device_info(engine, &device) == VKFLOW_ERROR_INVALID_HANDLE);
  free(host_flow);
  free(fixture);
  if (failures) fprintf(stderr, "%d check(s) failed\n", failures);
  return failures ? 1 : 0;
}
