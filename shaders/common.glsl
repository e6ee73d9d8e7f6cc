// Shared helpers for vkflow's kernels.

// How a kernel's output values are kept: 32-bit floats, or with HALF_STORAGE 16-bit ones
// (VK_KHR_16bit_storage; arithmetic stays fp32, values convert on store). Inputs of either kind
// read as fp32 through texel views of the matching format.
//
// Vec4 stores go through STORED4_WORDS and TO_STORED4: for 16-bit outputs four values as the
// bits of two uints, converted here rather than by the driver (lavapipe's conversion of a
// vec4 to 16 bits cost RAFT-small's volume product 45 ms per frame at 440x1024; this one,
// bit-identical, about half that).
#ifdef HALF_STORAGE
#extension GL_EXT_shader_16bit_storage : require
#define STORED float16_t
#define STORED4 f16vec4
#define STORED4_WORDS uvec2
#define TO_STORED4(V) half_words(V)
#else
#define STORED float
#define STORED4 vec4
#define STORED4_WORDS vec4
#define TO_STORED4(V) (V)
#endif

// IEEE binary16 bits of x, rounded to nearest even, without branches.
uvec4 half_bits(vec4 x) {
  uvec4 f = floatBitsToUint(x);
  uvec4 sign = (f >> 16) & 0x8000u;
  f &= 0x7fffffffu;
  // Below 2^-14 (subnormal or zero): adding 0.5 makes the FPU round the mantissa into place.
  uvec4 small = floatBitsToUint(uintBitsToFloat(f) + 0.5) - 0x3f000000u;
  // Normal: the exponent rebiased (-112 << 23), rounded to nearest even at bit 13.
  uvec4 normal = (f + 0xc8000fffu + ((f >> 13) & 1u)) >> 13;
  // From 65520 on, infinity; NaN stays a (quiet) NaN.
  uvec4 huge = mix(uvec4(0x7c00u), uvec4(0x7e00u), greaterThan(f, uvec4(0x7f800000u)));
  uvec4 h = mix(mix(normal, small, lessThan(f, uvec4(0x38800000u))), huge,
                greaterThanEqual(f, uvec4(0x47800000u)));
  return sign | h;
}

// x as four binary16 values in the two uints of their 8 bytes.
uvec2 half_words(vec4 x) {
  uvec4 h = half_bits(x);
  return uvec2(h.x | (h.y << 16), h.z | (h.w << 16));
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
