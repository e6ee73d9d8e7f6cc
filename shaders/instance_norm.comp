#version 450
// Instance norm in place: one workgroup per (image, channel) plane; biased variance over H×W,
// eps from push constants, no affine, optional ReLU. One pass sums the deviations from the
// plane's first value and their squares (shifted by a value of the plane, the sum of squares
// does not cancel as a raw one would), a second normalises. HALF_STORAGE: the tensor is 16-bit
// floats, the sums fp32. With pc.residual set, a residual block's end comes in the same pass:
// data = relu(residual + norm(data), ReLU'd when RELU), one read and write of the block's
// output fewer than a separate add.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool RELU = false;
// VEC4 (TEXEL_INPUT, planes of a multiple of 4 values): bindings 1 and 2 are 4-component
// views and each invocation reads 4 values per load (a quarter of the texel loads).
layout(constant_id = 4) const bool VEC4 = false;
const uint THREADS = gl_WorkGroupSize.x;

// TEXEL_INPUT: the reads through a uniform texel view of the same buffer (binding 1), the
// writes through binding 0 (faster loads on CPU drivers); each value is read before the
// invocation that reads it last writes it.
layout(std430, binding = 0) buffer Data { STORED data[]; };
layout(std430, binding = 0) buffer Data4 { STORED4_WORDS data4[]; };  // VEC4
layout(std430, binding = 0) buffer DataWords { STORED_WORD data_words[]; };
#ifdef TEXEL_INPUT
layout(binding = 1) uniform samplerBuffer data_texels;
#define LOAD(INDEX) texelFetch(data_texels, int(INDEX)).x
#define LOAD4(INDEX4) texelFetch(data_texels, int(INDEX4))
layout(binding = 2) uniform samplerBuffer residual_texels;
#define LOAD_RESIDUAL(INDEX) texelFetch(residual_texels, int(INDEX)).x
#define LOAD_RESIDUAL4(INDEX4) texelFetch(residual_texels, int(INDEX4))
#else
#define LOAD(INDEX) float(data[INDEX])
#define LOAD4(INDEX4) vec4(0.0)  // VEC4 needs TEXEL_INPUT
layout(std430, binding = 2) readonly buffer Residual { STORED residual[]; };
#define LOAD_RESIDUAL(INDEX) float(residual[INDEX])
#define LOAD_RESIDUAL4(INDEX4) vec4(0.0)
#endif
// residual: 0 or 1 (binding 2 is then a tensor of the same shape; otherwise unread).
layout(push_constant) uniform Push { uint plane_size; float eps; uint residual; } pc;

shared vec2 partial[THREADS];

vec2 workgroup_sum(vec2 v) {
  uint t = gl_LocalInvocationID.x;
  partial[t] = v;
  barrier();
  for (uint s = THREADS / 2u; s > 0u; s >>= 1u) {
    if (t < s) partial[t] += partial[t + s];
    barrier();
  }
  vec2 total = partial[0];
  barrier();
  return total;
}

// The stored value for x, with r the residual's value (unread without one).
float normalised(float x, float r, float mean, float inv_std) {
  float v = (x - mean) * inv_std;
  if (RELU) v = max(v, 0.0);
  return pc.residual != 0u ? max(r + v, 0.0) : v;
}

void main() {
  uint base = gl_WorkGroupID.x * pc.plane_size;
  uint t = gl_LocalInvocationID.x;
  float n = float(pc.plane_size);

  float shift = VEC4 ? LOAD4(base / 4u).x : LOAD(base);
  vec2 sums = vec2(0.0);  // Σ d and Σ d², d = x - shift
  if (VEC4) {
    for (uint i = t; i < pc.plane_size / 4u; i += THREADS) {
      vec4 d = LOAD4(base / 4u + i) - shift;
      sums += vec2(d.x + d.y + d.z + d.w, dot(d, d));
    }
  } else {
    for (uint i = t; i < pc.plane_size; i += THREADS) {
      float d = LOAD(base + i) - shift;
      sums += vec2(d, d * d);
    }
  }
  sums = workgroup_sum(sums) / n;
  float mean = shift + sums.x;
  float inv_std = 1.0 / sqrt(max(sums.y - sums.x * sums.x, 0.0) + pc.eps);

  if (VEC4) {
    for (uint i = t; i < pc.plane_size / 4u; i += THREADS) {
      vec4 x = LOAD4(base / 4u + i);
      vec4 r = pc.residual != 0u ? LOAD_RESIDUAL4(base / 4u + i) : vec4(0.0);
      vec4 v;
      for (int k = 0; k < 4; ++k) v[k] = normalised(x[k], r[k], mean, inv_std);
      data4[base / 4u + i] = TO_STORED4(v);  // one store: lavapipe stores lane by lane
    }
  } else {
    for (uint i = t; i < pc.plane_size; i += THREADS) {
      float r = pc.residual != 0u ? LOAD_RESIDUAL(base + i) : 0.0;
      data_words[base + i] = TO_STORED(normalised(LOAD(base + i), r, mean, inv_std));
    }
  }
}
