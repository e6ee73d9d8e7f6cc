#version 450
// NCHW to blocks of 4 channels, [N][C/4][H][W][4], zero past C: the layout vec4 kernels
// read with one load per 4 channels.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(std430, binding = 0) readonly buffer In { float src[]; };
layout(std430, binding = 1) writeonly buffer Out { vec4 dst[]; };
layout(push_constant) uniform Push { uint channels, plane, blocks; } pc;  // blocks = C/4 * N

void main() {
  uint c4_count = (pc.channels + 3u) / 4u;
  FOR_EACH_ELEMENT(i, pc.blocks * pc.plane) {
    uint block = i / pc.plane, pixel = i % pc.plane;
    uint n = block / c4_count, c0 = (block % c4_count) * 4u;
    vec4 v = vec4(0.0);
    for (uint k = 0u; k < 4u; ++k)
      if (c0 + k < pc.channels) v[k] = src[(n * pc.channels + c0 + k) * pc.plane + pixel];
    dst[i] = v;
  }
}
