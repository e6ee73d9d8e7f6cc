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
// ROW_STEP 2 or 4: the input viewed as vec4 texels (in_w a multiple of 2 * ROW_STEP), each
// invocation pools an output row, ROW_STEP outputs from ROW_STEP texel loads (one vec4 store
// at 4), instead of an output from four scalar loads and two divisions per invocation (0):
// 4x faster on lavapipe.
layout(constant_id = 3) const uint ROW_STEP = 0u;
#else
layout(std430, binding = 0) readonly buffer In { float src[]; };
#define LOAD(INDEX) src[INDEX]
const uint ROW_STEP = 0u;
#endif
layout(std430, binding = 1) writeonly buffer Out { STORED_WORD dst[]; };
layout(std430, binding = 1) writeonly buffer Out4 { STORED4_WORDS dst4[]; };  // ROW_STEP 4
// first_plane: the input plane that the output binding's first plane comes from.
layout(push_constant) uniform Push { uint planes, in_h, in_w, out_h, out_w, first_plane; } pc;

void process(uint i) {
  uint out_plane = pc.out_h * pc.out_w;
  uint plane = pc.first_plane + i / out_plane;
  uint r = i % out_plane;
  uint y = r / pc.out_w, x = r % pc.out_w;
  uint base = plane * pc.in_h * pc.in_w + (2u * y) * pc.in_w + 2u * x;
  float s = LOAD(base) + LOAD(base + 1u) + LOAD(base + pc.in_w) + LOAD(base + pc.in_w + 1u);
  dst[i] = TO_STORED(s * 0.25);
}

#ifdef TEXEL_INPUT
vec2 pool_texels(vec4 top, vec4 bottom) {  // summed in the order process() sums
  return vec2(top.x + top.y + bottom.x + bottom.y, top.z + top.w + bottom.z + bottom.w) * 0.25;
}

// Output row `row` of the bound planes; a row per invocation keeps the divisions (a loop over
// lanes on CPU drivers) out of the loop.
void pool_row(uint row) {
  uint plane = pc.first_plane + row / pc.out_h;
  uint y = row % pc.out_h;
  uint top_row = (plane * pc.in_h + 2u * y) * pc.in_w / 4u, bottom_row = top_row + pc.in_w / 4u;
  uint first = row * pc.out_w;
  for (uint x = 0u; x < pc.out_w; x += ROW_STEP) {
    uint t = top_row + x / 2u, b = bottom_row + x / 2u;
    vec2 left = pool_texels(texelFetch(src, int(t)), texelFetch(src, int(b)));
    if (ROW_STEP == 4u) {
      vec2 right = pool_texels(texelFetch(src, int(t + 1u)), texelFetch(src, int(b + 1u)));
      dst4[(first + x) / 4u] = TO_STORED4(vec4(left, right));
    } else {
      dst[first + x] = TO_STORED(left.x);
      dst[first + x + 1u] = TO_STORED(left.y);
    }
  }
}
#endif

void main() {
#ifdef TEXEL_INPUT
  if (ROW_STEP > 0u) {
    FOR_EACH_ELEMENT(row, pc.planes * pc.out_h) pool_row(row);
    return;
  }
#endif
  FOR_EACH_ELEMENT(i, pc.planes * pc.out_h * pc.out_w) process(i);
}
