#version 450
// All-pairs correlation volume: corr[p][q] = <f1(:, p), f2(:, q)> / sqrt(C) for two C×HW
// maps, stored p-major (one H×W plane per pixel p of the first image), as RAFT's pyramid
// expects. Each invocation computes a TILE_P × TILE_Q block of the matrix product.
//
// PACKED_FEATURES: the maps are vec4 channel blocks ([C/4][HW], texel buffers), lanes run
// over q and share their p (so the f1 loads are uniform), and one dispatch writes the rows
// [p_begin, p_begin + p_count) into a binding that starts at row p_begin: a volume larger
// than the device's storage binding is written a range of rows at a time; HALF_STORAGE: as
// 16-bit floats.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int TILE_P = 4;
layout(constant_id = 4) const int TILE_Q = 8;

#ifdef PACKED_FEATURES
layout(binding = 0) uniform samplerBuffer f1;
layout(binding = 1) uniform samplerBuffer f2;
layout(std430, binding = 2) writeonly buffer Corr { STORED corr[]; };
layout(push_constant) uniform Push { uint channels, pixels, p_begin, p_count; } pc;

void main() {
  uint q0 = gl_GlobalInvocationID.x * uint(TILE_Q);
  uint row0 = gl_WorkGroupID.y * uint(TILE_P);  // within the bound rows
  if (q0 >= pc.pixels || row0 >= pc.p_count) return;
  uint p_last = pc.p_begin + pc.p_count - 1u;

  float sums[TILE_P * TILE_Q];
  for (int k = 0; k < TILE_P * TILE_Q; ++k) sums[k] = 0.0;
  for (uint c4 = 0u; c4 < (pc.channels + 3u) / 4u; ++c4) {
    uint row = c4 * pc.pixels;
    vec4 b[TILE_Q];
    for (int j = 0; j < TILE_Q; ++j)
      b[j] = texelFetch(f2, int(row + min(q0 + uint(j), pc.pixels - 1u)));
    for (int i = 0; i < TILE_P; ++i) {
      vec4 a = texelFetch(f1, int(row + min(pc.p_begin + row0 + uint(i), p_last)));
      for (int j = 0; j < TILE_Q; ++j) sums[i * TILE_Q + j] += dot(a, b[j]);
    }
  }
  float scale = sqrt(float(pc.channels));
  for (int i = 0; i < TILE_P; ++i) {
    uint r = row0 + uint(i);
    if (r >= pc.p_count) break;
    for (int j = 0; j < TILE_Q; ++j) {
      uint q = q0 + uint(j);
      if (q < pc.pixels) corr[r * pc.pixels + q] = STORED(sums[i * TILE_Q + j] / scale);
    }
  }
}
#else
layout(std430, binding = 0) readonly buffer F1 { float f1[]; };
layout(std430, binding = 1) readonly buffer F2 { float f2[]; };
layout(std430, binding = 2) writeonly buffer Corr { float corr[]; };
layout(push_constant) uniform Push { uint channels, pixels; } pc;  // pixels = H*W

void main() {
  uint q_tiles = (pc.pixels + uint(TILE_Q) - 1u) / uint(TILE_Q);
  uint tile = gl_GlobalInvocationID.x;
  uint p0 = gl_GlobalInvocationID.y * uint(TILE_P);
  if (tile >= q_tiles || p0 >= pc.pixels) return;
  uint q0 = tile * uint(TILE_Q);

  float acc[TILE_P * TILE_Q];
  for (int k = 0; k < TILE_P * TILE_Q; ++k) acc[k] = 0.0;
  float a[TILE_P];
  float b[TILE_Q];
  for (uint c = 0u; c < pc.channels; ++c) {
    uint row = c * pc.pixels;
    for (int i = 0; i < TILE_P; ++i) a[i] = (p0 + uint(i) < pc.pixels) ? f1[row + p0 + uint(i)] : 0.0;
    for (int j = 0; j < TILE_Q; ++j) b[j] = (q0 + uint(j) < pc.pixels) ? f2[row + q0 + uint(j)] : 0.0;
    for (int i = 0; i < TILE_P; ++i)
      for (int j = 0; j < TILE_Q; ++j) acc[i * TILE_Q + j] += a[i] * b[j];
  }
  float scale = sqrt(float(pc.channels));
  for (int i = 0; i < TILE_P; ++i) {
    uint p = p0 + uint(i);
    if (p >= pc.pixels) break;
    for (int j = 0; j < TILE_Q; ++j) {
      uint q = q0 + uint(j);
      if (q < pc.pixels) corr[p * pc.pixels + q] = acc[i * TILE_Q + j] / scale;
    }
  }
}
#endif
