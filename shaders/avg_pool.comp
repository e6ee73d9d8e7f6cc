#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// 2×2 average pool, stride 2, floor mode, over each H×W plane of a stack of planes (the
// correlation volume's second-image axes, or the channels of a feature map). TEXEL_INPUT:
// the input through a uniform texel buffer (faster loads on CPU drivers, and past the
// storage binding limit). HALF_STORAGE: 16-bit output (and a 16-bit texel view as input).
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
#ifdef TEXEL_INPUT
layout(binding = 0) uniform samplerBuffer src;
#define LOAD(INDEX) texelFetch(src, int(INDEX)).x
#else
layout(std430, binding = 0) readonly buffer In { float src[]; };
#define LOAD(INDEX) src[INDEX]
#endif
layout(std430, binding = 1) writeonly buffer Out { STORED dst[]; };
// first_plane: the input plane that the output binding's first plane comes from.
layout(push_constant) uniform Push { uint planes, in_h, in_w, out_h, out_w, first_plane; } pc;

void process(uint i) {
  uint out_plane = pc.out_h * pc.out_w;
  uint plane = pc.first_plane + i / out_plane;
  uint r = i % out_plane;
  uint y = r / pc.out_w, x = r % pc.out_w;
  uint base = plane * pc.in_h * pc.in_w + (2u * y) * pc.in_w + 2u * x;
  float s = LOAD(base) + LOAD(base + 1u) + LOAD(base + pc.in_w) + LOAD(base + pc.in_w + 1u);
  dst[i] = STORED(s * 0.25);
}

void main() {
  FOR_EACH_ELEMENT(i, pc.planes * pc.out_h * pc.out_w) process(i);
}
