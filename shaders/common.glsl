// Shared helpers for vkflow's kernels.

// How a kernel's output values are kept: 32-bit floats, or with HALF_STORAGE 16-bit ones
// (VK_KHR_16bit_storage; arithmetic stays fp32, values convert on store). Inputs of either kind
// read as fp32 through texel views of the matching format.
#ifdef HALF_STORAGE
#extension GL_EXT_shader_16bit_storage : require
#define STORED float16_t
#define STORED4 f16vec4
#else
#define STORED float
#define STORED4 vec4
#endif

// Activation codes used by specialisation constants.
#define ACT_NONE 0
#define ACT_RELU 1
#define ACT_SIGMOID 2
#define ACT_TANH 3

// tanh through exp(-2|x|): finite for every input (a naive (e^x - e^-x)/(e^x + e^-x)
// overflows to inf/inf = NaN for |x| > 44).
float safe_tanh(float x) {
  float t = exp(-2.0 * abs(x));
  return sign(x) * (1.0 - t) / (1.0 + t);
}

float sigmoid(float x) { return 1.0 / (1.0 + exp(-x)); }

vec4 activate(vec4 v, int act) {
  if (act == ACT_RELU) return max(v, vec4(0.0));
  if (act == ACT_SIGMOID) return vec4(sigmoid(v.x), sigmoid(v.y), sigmoid(v.z), sigmoid(v.w));
  if (act == ACT_TANH) return vec4(safe_tanh(v.x), safe_tanh(v.y), safe_tanh(v.z), safe_tanh(v.w));
  return v;
}

// 1-D jobs larger than 65535 workgroups (Vulkan's minimum maxComputeWorkGroupCount) are
// dispatched as at most FLAT_GROUPS workgroups, each invocation striding over the elements.
// (A 2-D grid of workgroups lost elements on lavapipe 22.3 for rows y > 0.)
const uint FLAT_GROUPS = 65535u;
#define FOR_EACH_ELEMENT(i, count) \
  for (uint i = gl_GlobalInvocationID.x; i < (count); i += FLAT_GROUPS * gl_WorkGroupSize.x)
