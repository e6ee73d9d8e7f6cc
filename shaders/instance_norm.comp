#version 450
// Instance norm in place: one workgroup per (image, channel) plane; biased variance over H×W,
// eps from push constants, no affine, optional ReLU. Two passes (mean, then squared
// deviations) keep the variance accurate where a sum of squares would cancel. HALF_STORAGE: the
// tensor is 16-bit floats, the sums fp32. With pc.residual set, a residual block's end comes in
// the same pass: data = relu(residual + norm(data), ReLU'd when RELU), one read and write of
// the block's output fewer than a separate add.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool RELU = false;
const uint THREADS = gl_WorkGroupSize.x;

// TEXEL_INPUT: the reads through a uniform texel view of the same buffer (binding 1), the
// writes through binding 0 (faster loads on CPU drivers); each value is read before the
// invocation that reads it last writes it.
layout(std430, binding = 0) buffer Data { STORED data[]; };
#ifdef TEXEL_INPUT
layout(binding = 1) uniform samplerBuffer data_texels;
#define LOAD(INDEX) texelFetch(data_texels, int(INDEX)).x
layout(binding = 2) uniform samplerBuffer residual_texels;
#define LOAD_RESIDUAL(INDEX) texelFetch(residual_texels, int(INDEX)).x
#else
#define LOAD(INDEX) float(data[INDEX])
layout(std430, binding = 2) readonly buffer Residual { STORED residual[]; };
#define LOAD_RESIDUAL(INDEX) float(residual[INDEX])
#endif
// residual: 0 or 1 (binding 2 is then a tensor of the same shape; otherwise unread).
layout(push_constant) uniform Push { uint plane_size; float eps; uint residual; } pc;

shared float partial[THREADS];

float workgroup_sum(float v) {
  uint t = gl_LocalInvocationID.x;
  partial[t] = v;
  barrier();
  for (uint s = THREADS / 2u; s > 0u; s >>= 1u) {
    if (t < s) partial[t] += partial[t + s];
    barrier();
  }
  float total = partial[0];
  barrier();
  return total;
}

void main() {
  uint base = gl_WorkGroupID.x * pc.plane_size;
  uint t = gl_LocalInvocationID.x;
  float n = float(pc.plane_size);

  float s = 0.0;
  for (uint i = t; i < pc.plane_size; i += THREADS) s += LOAD(base + i);
  float mean = workgroup_sum(s) / n;

  float q = 0.0;
  for (uint i = t; i < pc.plane_size; i += THREADS) {
    float d = LOAD(base + i) - mean;
    q += d * d;
  }
  float inv_std = 1.0 / sqrt(workgroup_sum(q) / n + pc.eps);

  for (uint i = t; i < pc.plane_size; i += THREADS) {
    float v = (LOAD(base + i) - mean) * inv_std;
    if (RELU) v = max(v, 0.0);
    if (pc.residual != 0u) v = max(LOAD_RESIDUAL(base + i) + v, 0.0);
    data[base + i] = STORED(v);
  }
}
