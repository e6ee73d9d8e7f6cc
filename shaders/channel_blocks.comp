#version 450
// NCHW to blocks of 4 channels, [N][C/4][H][W][4], zero past C: the layout vec4 kernels
// read with one load per 4 channels.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
#ifdef TEXEL_INPUT
layout(binding = 0) uniform samplerBuffer src;  // faster loads on CPU drivers
#define LOAD(INDEX) texelFetch(src, int(INDEX)).x
#else
layout(std430, binding = 0) readonly buffer In { float src[]; };
#define LOAD(INDEX) src[INDEX]
#endif
layout(std430, binding = 1) writeonly buffer Out { vec4 dst[]; };
layout(push_constant) uniform Push { uint channels, plane; } pc;

// A grid of pixels x blocks (N * C/4 of them): one division per invocation, not one per value.
void main() {
  uint c4_count = (pc.channels + 3u) / 4u, block = gl_GlobalInvocationID.y;
  uint n = block / c4_count, c0 = (block % c4_count) * 4u;
  uint first = (n * pc.channels + c0) * pc.plane;
  for (uint pixel = gl_GlobalInvocationID.x; pixel < pc.plane;
       pixel += gl_NumWorkGroups.x * gl_WorkGroupSize.x) {
    vec4 v = vec4(0.0);
    for (uint k = 0u; k < 4u; ++k)
      if (c0 + k < pc.channels) v[k] = LOAD(first + k * pc.plane + pixel);
    dst[block * pc.plane + pixel] = v;
  }
}
