// Shared helpers for vkflow's kernels.

// How a kernel's output values are kept: 32-bit floats, or with HALF_STORAGE 16-bit ones
// (VK_KHR_16bit_storage; arithmetic stays fp32, values convert on store). Inputs of either kind
// read as fp32 through texel views of the matching format.
//
// Writes go through STORED_WORD / TO_STORED (scalars) and STORED4_WORDS / TO_STORED4 (vec4s):
// for 16-bit outputs the bits of each value, converted here rather than by the driver (lavapipe's
// conversion to 16 bits cost RAFT-small's volume product 45 ms per frame at 440x1024; this one,
// bit-identical, about half that), four of them as the two uints of a vec4's 8 bytes; and every
// device rounds alike (Vulkan lets a driver's conversion round towards zero).
#ifdef HALF_STORAGE
#extension GL_EXT_shader_16bit_storage : require
#define STORED float16_t
#define STORED_WORD uint16_t
#define TO_STORED(X) uint16_t(half_bits(X))
#define STORED4_WORDS uvec2
#define TO_STORED4(V) half_words(V)
#else
#define STORED float
#define STORED_WORD float
#define TO_STORED(X) (X)
#define STORED4_WORDS vec4
#define TO_STORED4(V) (V)
#endif

// IEEE binary16 bits of x, rounded to nearest even, without branches.
uint half_bits(float x) {
  uint f = floatBitsToUint(x);
  uint sign = (f >> 16) & 0x8000u;
  f &= 0x7fffffffu;
  // Below 2^-14 (subnormal or zero): adding 0.5 makes the FPU round the mantissa into place.
  uint small = floatBitsToUint(uintBitsToFloat(f) + 0.5) - 0x3f000000u;
  // Normal: the exponent rebiased (-112 << 23), rounded to nearest even at bit 13.
  uint normal = (f + 0xc8000fffu + ((f >> 13) & 1u)) >> 13;
  // From 65520 on, infinity; NaN stays a (quiet) NaN.
  uint huge = f > 0x7f800000u ? 0x7e00u : 0x7c00u;
  return sign | (f >= 0x47800000u ? huge : f < 0x38800000u ? small : normal);
}

// x as four binary16 values in the two uints of their 8 bytes.
uvec2 half_words(vec4 x) {
  return uvec2(half_bits(x.x) | (half_bits(x.y) << 16), half_bits(x.z) | (half_bits(x.w) << 16));
}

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
