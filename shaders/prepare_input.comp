#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// Image preparation: the input's bytes in one of vkflow's pixel formats (row stride in bytes)
// → 1×3×Hp×Wp float RGB, padded by edge replication and normalised to 2*(x/255) - 1, as the RAFT
// code does. The format is a specialisation constant, so each format is its own pipeline.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
// vkflow::PixelFormat's values (include/vkflow/types.hpp).
const uint RGB8 = 0u, BGR8 = 1u, GRAY8 = 2u, RGB16 = 3u, GRAY16 = 4u, NV12 = 5u, BGR16 = 6u;
layout(constant_id = 3) const uint FORMAT = RGB8;
layout(std430, binding = 0) readonly buffer Src { uint bytes[]; };
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Push {
  uint height, width, row_stride, byte_offset;
  uint pad_top, pad_left, out_h, out_w;
  uint out_offset;  // in floats: image k of a batch starts at k*3*out_h*out_w
} pc;

uint read_byte(uint index) {
  uint i = index + pc.byte_offset;
  return (bytes[i >> 2u] >> ((i & 3u) * 8u)) & 0xffu;
}

// A little-endian uint16 (the host's native order) brought to the 8-bit range: v / 257 as
// q + r / 257 with q, r = divmod(v, 257), so v = n * 257 gives exactly n, as the 8-bit path.
float read_16_as_8(uint index) {
  uint v = read_byte(index) | (read_byte(index + 1u) << 8u);
  uint q = v / 257u;
  return float(q) + float(v - q * 257u) / 257.0;
}

// NV12, BT.601 limited range (Y in 16..235, U and V in 16..240 around 128) to RGB in 0..255:
//   R = 255/219 (Y - 16)                                  + 255/224 * 1.402 (V - 128)
//   G = 255/219 (Y - 16) - 255/224 * 1.772 * 0.114/0.587 (U - 128)
//                        - 255/224 * 1.402 * 0.299/0.587 (V - 128)
//   B = 255/219 (Y - 16) + 255/224 * 1.772 (U - 128)
// i.e. 1.1643836, 1.5960268, 0.3917623, 0.8129676, 2.0172321; clamped to 0..255, not rounded.
// Each 2×2 block of pixels takes its U, V pair as it is (nearest chroma, no interpolation).
vec3 nv12_rgb(uint sy, uint sx) {
  float y = float(read_byte(sy * pc.row_stride + sx));
  uint uv = (pc.height + sy / 2u) * pc.row_stride + (sx / 2u) * 2u;
  float u = float(read_byte(uv)) - 128.0, v = float(read_byte(uv + 1u)) - 128.0;
  float luma = 1.1643836 * (y - 16.0);
  vec3 rgb = vec3(luma + 1.5960268 * v, luma - 0.3917623 * u - 0.8129676 * v, luma + 2.0172321 * u);
  return clamp(rgb, 0.0, 255.0);
}

// The pixel at (sy, sx) as R, G, B in 0..255.
vec3 pixel_rgb(uint sy, uint sx) {
  uint row = sy * pc.row_stride;
  if (FORMAT == GRAY8) return vec3(float(read_byte(row + sx)));
  if (FORMAT == GRAY16) return vec3(read_16_as_8(row + sx * 2u));
  if (FORMAT == RGB16 || FORMAT == BGR16) {
    uint p = row + sx * 6u;
    vec3 c = vec3(read_16_as_8(p), read_16_as_8(p + 2u), read_16_as_8(p + 4u));
    return FORMAT == BGR16 ? c.zyx : c;
  }
  if (FORMAT == NV12) return nv12_rgb(sy, sx);
  uint p = row + sx * 3u;
  vec3 c = vec3(float(read_byte(p)), float(read_byte(p + 1u)), float(read_byte(p + 2u)));
  return FORMAT == BGR8 ? c.zyx : c;
}

void process(uint i) {
  uint plane = pc.out_h * pc.out_w;
  uint oy = i / pc.out_w, ox = i % pc.out_w;
  int sy = clamp(int(oy) - int(pc.pad_top), 0, int(pc.height) - 1);
  int sx = clamp(int(ox) - int(pc.pad_left), 0, int(pc.width) - 1);
  vec3 rgb = pixel_rgb(uint(sy), uint(sx));
  for (uint c = 0u; c < 3u; ++c) {
    float x = rgb[c] / 255.0;
    dst[pc.out_offset + c * plane + i] = 2.0 * x - 1.0;
  }
}

void main() {
  FOR_EACH_ELEMENT(i, pc.out_h * pc.out_w) process(i);
}
