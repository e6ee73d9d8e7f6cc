/* vkflow's C API: dense optical flow (RAFT) on Vulkan, for C and any FFI.
 *
 * ABI rules: handles are opaque pointers; enums travel as int32_t; every options struct starts
 * with `struct_size` (set it with the matching *_init function, or to sizeof the struct), so a
 * newer library reads an older caller's shorter struct and gives the missing fields their
 * defaults. Fields are only ever appended.
 *
 * Errors: every function that can fail returns a vkflow_status; VKFLOW_OK is 0. The message of
 * the most recent failure on the calling thread is vkflow_last_error_message(), and the remedy
 * that applies to it, if any, vkflow_last_error_hint(). Nothing in the library aborts, exits or
 * lets an exception escape.
 *
 * Threads: one engine serves any number of sessions; sessions may be used from different
 * threads at the same time, each session by one thread at a time (an overlapping call on the
 * same session returns VKFLOW_ERROR_BUSY).
 *
 * Handles are checked: a destroyed or unknown engine or session passed to a function that
 * returns a status gives VKFLOW_ERROR_INVALID_HANDLE (functions without a status ignore it);
 * a handle value is never reused. Destroying a handle twice is harmless.
 */
#ifndef VKFLOW_VKFLOW_H
#define VKFLOW_VKFLOW_H

#include <stddef.h>
#include <stdint.h>
#include <vulkan/vulkan.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct vkflow_engine_t* vkflow_engine;
typedef struct vkflow_session_t* vkflow_session;

/* Mirrors vkflow::ErrorCode (value = code + 1). */
typedef enum vkflow_status {
  VKFLOW_OK = 0,
  VKFLOW_ERROR_INVALID_ARGUMENT = 1,
  VKFLOW_ERROR_NO_VULKAN = 2,
  VKFLOW_ERROR_NO_DEVICE = 3,
  VKFLOW_ERROR_NO_COMPUTE_QUEUE = 4,
  VKFLOW_ERROR_OUT_OF_DEVICE_MEMORY = 5,
  VKFLOW_ERROR_OUT_OF_HOST_MEMORY = 6,
  VKFLOW_ERROR_DEVICE_LOST = 7,
  VKFLOW_ERROR_TOO_LARGE = 8,
  VKFLOW_ERROR_IO = 9,
  VKFLOW_ERROR_FORMAT = 10,
  VKFLOW_ERROR_UNSUPPORTED = 11,
  VKFLOW_ERROR_VALIDATION = 12,
  VKFLOW_ERROR_INTERNAL = 13,
  VKFLOW_ERROR_TIMEOUT = 14,        /* the device did not finish within the fence timeout */
  VKFLOW_ERROR_BUSY = 15,           /* the session is in use by another thread */
  VKFLOW_ERROR_INVALID_HANDLE = 16, /* a destroyed (or never created) engine or session */
  VKFLOW_ERROR_NON_FINITE = 17      /* the computed flow holds NaN or infinite values */
} vkflow_status;

/* Mirrors vkflow::ErrorHint: what the caller can do about the most recent failure. */
typedef enum vkflow_error_hint {
  VKFLOW_HINT_NONE = 0,
  VKFLOW_HINT_USE_ON_THE_FLY_CORRELATION = 1, /* the volume does not fit; on the fly needs less */
  VKFLOW_HINT_PASS_WEIGHTS = 2,               /* no usable default model: give a weights file */
  VKFLOW_HINT_CONVERT_CHECKPOINT = 3          /* a PyTorch checkpoint: convert it first */
} vkflow_error_hint;

/* The smallest width and height of an input image (mirrors vkflow::kMinImageSide). */
#define VKFLOW_MIN_IMAGE_SIDE 128

typedef enum vkflow_architecture {
  VKFLOW_ARCHITECTURE_ANY = 0, /* as an expectation: accept either */
  VKFLOW_ARCHITECTURE_LARGE = 1,
  VKFLOW_ARCHITECTURE_SMALL = 2
} vkflow_architecture;

typedef enum vkflow_correlation {
  VKFLOW_CORRELATION_AUTO = 0, /* the volume when it fits the device, else on the fly */
  VKFLOW_CORRELATION_VOLUME = 1,
  VKFLOW_CORRELATION_ON_THE_FLY = 2
} vkflow_correlation;

typedef enum vkflow_precision {
  VKFLOW_PRECISION_FP32 = 0,
  VKFLOW_PRECISION_FP16 = 1 /* volume and encoder activations in 16 bits; needs 16-bit storage */
} vkflow_precision;

typedef enum vkflow_padding {
  VKFLOW_PADDING_CENTERED = 0,
  VKFLOW_PADDING_KITTI_BOTTOM = 1
} vkflow_padding;

/* Input layouts, converted to RGB on the device (the same as vkflow::PixelFormat). 16-bit
 * values are native-endian and map to the 8-bit range as v / 257; NV12 is a Y plane of
 * `height` rows, then the interleaved U, V plane of height / 2 rows, both row_stride apart,
 * BT.601 limited range, even width and height. */
typedef enum vkflow_pixel_format {
  VKFLOW_PIXEL_RGB8 = 0,   /* 3 bytes a pixel */
  VKFLOW_PIXEL_BGR8 = 1,   /* 3 bytes a pixel, blue first */
  VKFLOW_PIXEL_GRAY8 = 2,  /* 1 byte a pixel, used for R, G and B */
  VKFLOW_PIXEL_RGB16 = 3,  /* 3 uint16 a pixel */
  VKFLOW_PIXEL_GRAY16 = 4, /* 1 uint16 a pixel */
  VKFLOW_PIXEL_NV12 = 5,   /* 8-bit Y plane + interleaved U, V plane at half resolution */
  VKFLOW_PIXEL_BGR16 = 6   /* 3 uint16 a pixel, blue first */
} vkflow_pixel_format;

typedef enum vkflow_resolution {
  VKFLOW_RESOLUTION_FULL = 0, /* the input size */
  VKFLOW_RESOLUTION_LOW = 1   /* the padded size / 8, RAFT's iteration grid */
} vkflow_resolution;

/* A Vulkan device owned by the caller; vkflow never destroys these handles, which must
 * outlive the engine. If lock_queue/unlock_queue are given, vkflow calls them around each of
 * its queue submissions (with user_data); otherwise the caller must not submit to `queue`
 * while a vkflow call is running. */
typedef struct vkflow_external_device {
  uint32_t struct_size;
  VkInstance instance;
  VkPhysicalDevice physical_device;
  VkDevice device;
  uint32_t queue_family;
  VkQueue queue;
  void (*lock_queue)(void* user_data);
  void (*unlock_queue)(void* user_data);
  void* user_data;
  int32_t storage_16bit_enabled; /* non-zero: device was created with storageBuffer16BitAccess */
} vkflow_external_device;

typedef struct vkflow_engine_options {
  uint32_t struct_size;
  const char* device;            /* NULL or "": automatic; an index; or a UUID */
  int32_t validation;            /* non-zero: enable the Khronos validation layer */
  uint64_t device_memory_budget; /* bytes; 0: the device's limit */
  int32_t expected_architecture; /* vkflow_architecture; fail if the weights differ */
  const vkflow_external_device* external_device; /* NULL: vkflow creates its own device */
  uint64_t fence_timeout_ms; /* one submission's limit; 0: 600 s. VKFLOW_FENCE_TIMEOUT_MS wins */
  int32_t precision;         /* vkflow_precision */
} vkflow_engine_options;

typedef struct vkflow_estimate_options {
  uint32_t struct_size;
  int32_t iterations;  /* default 12 */
  int32_t correlation; /* vkflow_correlation */
  int32_t padding;     /* vkflow_padding */
  int32_t resolution;  /* vkflow_resolution */
  int32_t warm_start;  /* non-zero: start from the previous frame's forward-splatted flow */
} vkflow_estimate_options;

/* An image in host memory in one of the vkflow_pixel_format layouts; row_stride 0 = the
 * packed row (width * bytes a pixel; width for NV12). */
typedef struct vkflow_image {
  const uint8_t* data;
  int32_t width, height;
  size_t row_stride;
  int32_t format; /* vkflow_pixel_format */
} vkflow_image;

/* An image (any vkflow_pixel_format) in a caller-owned VkBuffer on the engine's device, created
 * with VK_BUFFER_USAGE_TRANSFER_SRC_BIT; it is copied on the device. */
typedef struct vkflow_device_image {
  VkBuffer buffer;
  VkDeviceSize offset;
  int32_t width, height;
  size_t row_stride;
  int32_t format; /* vkflow_pixel_format */
} vkflow_device_image;

/* Caller memory for a flow: interleaved (u, v) float pairs, u right, v down, from image 1 to
 * image 2; rows row_stride_floats apart (0 = width * 2). */
typedef struct vkflow_flow_buffer {
  float* data;
  int32_t width, height;
  size_t row_stride_floats;
} vkflow_flow_buffer;

typedef struct vkflow_session_stats {
  uint32_t struct_size;
  uint64_t frames;
  uint64_t device_allocations; /* vkAllocateMemory calls made for this session */
  uint64_t buffers_created;
  uint64_t recordings; /* command sequences recorded */
} vkflow_session_stats;

/* A flow that stays on the device: a caller-owned VkBuffer on the engine's device, created with
 * VK_BUFFER_USAGE_TRANSFER_DST_BIT. The flow is written planar float32 from `offset`: the u
 * plane, then the v plane, width * height floats each (the input size at full resolution, the
 * padded size / 8 at low resolution). `size` is the bytes available from offset; a flow that
 * does not fit is refused (VKFLOW_ERROR_INVALID_ARGUMENT). Mirrors vkflow::DeviceFlowView. */
typedef struct vkflow_device_flow_buffer {
  VkBuffer buffer;
  VkDeviceSize offset;
  VkDeviceSize size;
  int32_t width, height;
} vkflow_device_flow_buffer;

/* The Vulkan objects an engine runs on (its own, or the caller's external device), e.g. to
 * create the buffers of vkflow_device_image inputs and vkflow_device_flow_buffer outputs on the
 * right device. vkflow owns them unless they came from an external device: never destroy them.
 * Mirrors vkflow::VulkanHandles. */
typedef struct vkflow_vulkan_handles {
  uint32_t struct_size;
  VkInstance instance;
  VkPhysicalDevice physical_device;
  VkDevice device;
  uint32_t queue_family;
} vkflow_vulkan_handles;

/* One Vulkan device as the loader reports it (mirrors vkflow::DeviceDescription). Strings are
 * NUL-terminated and stored in the struct. */
typedef struct vkflow_device_info {
  uint32_t struct_size;
  uint32_t index; /* what vkflow_engine_options.device takes, as decimal text */
  char name[VK_MAX_PHYSICAL_DEVICE_NAME_SIZE];
  char uuid[2 * VK_UUID_SIZE + 1];    /* 32 hex digits; the other way to name the device */
  int32_t type;                       /* VkPhysicalDeviceType */
  int32_t is_cpu;                     /* non-zero for a CPU implementation (lavapipe) */
  uint32_t api_version;               /* VK_MAKE_API_VERSION-encoded */
  uint32_t driver_version;            /* vendor-encoded */
  uint64_t max_storage_buffer_bytes;  /* maxStorageBufferRange */
  uint64_t max_texel_buffer_elements; /* as vkflow uses it (VKFLOW_MAX_TEXEL_ELEMENTS may lower) */
  uint64_t max_memory_allocation_bytes;
  uint64_t device_memory_bytes; /* the largest device-local memory heap */
  uint32_t max_compute_shared_memory_bytes;
  uint32_t subgroup_size;
  int32_t timestamps_supported;              /* non-zero when per-stage timings can be measured */
  int32_t storage_16bit;                     /* non-zero when VKFLOW_PRECISION_FP16 can run */
  char driver_name[VK_MAX_DRIVER_NAME_SIZE]; /* e.g. "llvmpipe"; "" before Vulkan 1.2 */
  char driver_info[VK_MAX_DRIVER_INFO_SIZE]; /* e.g. "Mesa 22.3.6" */
} vkflow_device_info;

/* The size of vkflow_stage_time.label; every label vkflow makes is shorter. */
#define VKFLOW_STAGE_LABEL_SIZE 64

/* The GPU time of one stage of an estimate: "encoders", "correlation", "iteration 1" ... "iteration
 * N", "upsampling" (full resolution only); a bidirectional estimate adds the backward pass's
 * stages, prefixed "backward ", and "consistency". A fixed layout that never grows (so arrays
 * of it need no struct_size). */
typedef struct vkflow_stage_time {
  char label[VKFLOW_STAGE_LABEL_SIZE]; /* NUL-terminated, truncated to fit */
  double milliseconds;
} vkflow_stage_time;

/* An engine's device memory, over its model and every session (mirrors
 * vkflow::DeviceMemoryStats): the blocks reserved from the driver, staging included, and the
 * bytes of them live buffers use. Blocks are kept until the engine and its sessions are gone,
 * so reserved_bytes never shrinks (it is also the peak reserved). */
typedef struct vkflow_memory_stats {
  uint32_t struct_size;
  uint64_t reserved_bytes;  /* memory blocks allocated from the device */
  uint64_t live_bytes;      /* used by buffers that exist now */
  uint64_t peak_live_bytes; /* the most live_bytes has been */
  uint64_t allocations;     /* vkAllocateMemory calls so far */
} vkflow_memory_stats;

/* The library's semantic version; any pointer may be NULL. */
void vkflow_version(int* major, int* minor, int* patch);
/* "MAJOR.MINOR.PATCH"; static storage. */
const char* vkflow_version_string(void);
/* The message of the most recent failed call on this thread ("" if none); valid until the
 * next failing call on this thread. */
const char* vkflow_last_error_message(void);
/* The vkflow_error_hint of the most recent failed call on this thread (VKFLOW_HINT_NONE if
 * none, or if no remedy applies). */
int32_t vkflow_last_error_hint(void);
/* A short name for a status ("ok", "invalid argument", ...); static storage. */
const char* vkflow_status_string(vkflow_status status);

/* Fill an options struct with its defaults and its struct_size. */
void vkflow_engine_options_init(vkflow_engine_options* options);
void vkflow_estimate_options_init(vkflow_estimate_options* options);
void vkflow_external_device_init(vkflow_external_device* device);

/* Create an engine from a vkflow safetensors weights file or its bytes (copied; the buffer
 * may be freed afterwards). options may be NULL (defaults). On success *engine is set. */
vkflow_status vkflow_engine_create_from_file(const char* path, const vkflow_engine_options* options,
                                             vkflow_engine* engine);
vkflow_status vkflow_engine_create_from_memory(const void* bytes, size_t size,
                                               const vkflow_engine_options* options,
                                               vkflow_engine* engine);
/* Create an engine from the default model: $VKFLOW_WEIGHTS if set, else the copy installed
 * with the library, else the source tree's. Fails with VKFLOW_HINT_PASS_WEIGHTS, the message
 * naming where it looked, when there is none. */
vkflow_status vkflow_engine_create_default(const vkflow_engine_options* options,
                                           vkflow_engine* engine);
/* Releases the engine; sessions created from it stay usable until they are destroyed.
 * NULL is ignored. */
void vkflow_engine_destroy(vkflow_engine engine);
/* VKFLOW_ARCHITECTURE_LARGE or _SMALL. */
int32_t vkflow_engine_architecture(vkflow_engine engine);
/* The device's name; valid while the engine lives. */
const char* vkflow_engine_device_name(vkflow_engine engine);

/* The number of Vulkan devices the loader reports; then vkflow_get_device_info for each index
 * below it (mirrors vkflow::list_devices; each call asks the loader afresh). */
vkflow_status vkflow_device_count(uint32_t* count);
/* Fills *info for device `index` (set info->struct_size first, or use sizeof; a shorter,
 * older struct gets the fields it has). VKFLOW_ERROR_INVALID_ARGUMENT past the last device. */
vkflow_status vkflow_get_device_info(uint32_t index, vkflow_device_info* info);
/* The same for the device an engine runs on. */
vkflow_status vkflow_engine_get_device_info(vkflow_engine engine, vkflow_device_info* info);
/* The engine's device memory now (set stats->struct_size first, or use sizeof). */
vkflow_status vkflow_engine_get_memory_stats(vkflow_engine engine, vkflow_memory_stats* stats);
/* The engine's Vulkan handles (set handles->struct_size first, or use sizeof). */
vkflow_status vkflow_engine_get_vulkan_handles(vkflow_engine engine,
                                               vkflow_vulkan_handles* handles);

/* One session per camera stream: its own buffers and warm-start state. */
vkflow_status vkflow_session_create(vkflow_engine engine, vkflow_session* session);
/* NULL is ignored. */
void vkflow_session_destroy(vkflow_session session);

/* Estimates the flow from image1 to image2 into `out`, which must be the input size (full
 * resolution) or the padded size / 8 (low). options may be NULL (defaults). After the first
 * call of a size and options, this allocates nothing. */
vkflow_status vkflow_session_estimate(vkflow_session session, const vkflow_image* image1,
                                      const vkflow_image* image2,
                                      const vkflow_estimate_options* options,
                                      const vkflow_flow_buffer* out);
/* The same from images already on the device. */
vkflow_status vkflow_session_estimate_device(vkflow_session session,
                                             const vkflow_device_image* image1,
                                             const vkflow_device_image* image2,
                                             const vkflow_estimate_options* options,
                                             const vkflow_flow_buffer* out);
/* The flow into a buffer on the device (no transfer through the host), from host images or,
 * for a fully on-device path, from device images. The buffer must be on the engine's device
 * (vkflow_engine_get_vulkan_handles); the call returns after the device has written it. */
vkflow_status vkflow_session_estimate_to_device(vkflow_session session, const vkflow_image* image1,
                                                const vkflow_image* image2,
                                                const vkflow_estimate_options* options,
                                                const vkflow_device_flow_buffer* out);
vkflow_status vkflow_session_estimate_device_to_device(vkflow_session session,
                                                       const vkflow_device_image* image1,
                                                       const vkflow_device_image* image2,
                                                       const vkflow_estimate_options* options,
                                                       const vkflow_device_flow_buffer* out);
/* Forward-backward consistency thresholds: p is consistent when
 * |f + b(p + f)|^2 < alpha (|f|^2 + |b(p + f)|^2) + beta (b sampled bilinearly). The
 * defaults flag wrong flow as well as occlusions; alpha 0.5, beta 4 give an occlusion mask. */
typedef struct vkflow_consistency_options {
  uint32_t struct_size;
  float alpha; /* default 0.01 */
  float beta;  /* default 0.5 (pixels^2) */
} vkflow_consistency_options;

/* Forward flow (image1 to image2) into `forward`, backward flow (image2 to image1) into
 * `backward` (both as for vkflow_session_estimate; from a cold start the backward flow is
 * bitwise what vkflow_session_estimate gives on the swapped pair), and at full resolution the
 * consistency mask into `consistent`: width * height bytes, row-major, 1 = consistent, 0 =
 * inconsistent or p + f(p) outside the image (NULL: not wanted; must be NULL at low
 * resolution). One submission shares the feature encoder. consistency may be NULL (defaults).
 * options->warm_start: each direction starts from its own previous flow (the backward one only
 * after a bidirectional call; Session::estimate_bidirectional in vkflow.hpp says how). */
vkflow_status vkflow_session_estimate_bidirectional(
    vkflow_session session, const vkflow_image* image1, const vkflow_image* image2,
    const vkflow_estimate_options* options, const vkflow_consistency_options* consistency,
    const vkflow_flow_buffer* forward, const vkflow_flow_buffer* backward, uint8_t* consistent);
/* The same from images in device buffers (as vkflow_session_estimate_device). */
vkflow_status vkflow_session_estimate_bidirectional_device(
    vkflow_session session, const vkflow_device_image* image1, const vkflow_device_image* image2,
    const vkflow_estimate_options* options, const vkflow_consistency_options* consistency,
    const vkflow_flow_buffer* forward, const vkflow_flow_buffer* backward, uint8_t* consistent);
/* The next warm-started call starts cold. NULL is ignored. */
void vkflow_session_reset_warm_start(vkflow_session session);
/* Fills *stats (set its struct_size first, or use sizeof). */
vkflow_status vkflow_session_get_stats(vkflow_session session, vkflow_session_stats* stats);
/* The per-stage GPU timings of the session's most recent estimate, in stage order (mirrors
 * vkflow::Session::last_timings): copies the first min(capacity, stages it has) into `stages`
 * and sets *count to the number it has, so stages = NULL, capacity = 0 asks for the count.
 * 0 stages before the first estimate, or where the device cannot time (see
 * vkflow_device_info.timestamps_supported). */
vkflow_status vkflow_session_get_timings(vkflow_session session, vkflow_stage_time* stages,
                                         uint32_t capacity, uint32_t* count);

#ifdef __cplusplus
}
#endif

#endif /* VKFLOW_VKFLOW_H */
