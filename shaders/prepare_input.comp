#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// Image preparation: interleaved 8-bit RGB or BGR (row stride in bytes) → 1×3×Hp×Wp float,
// padded by edge replication and normalised to 2*(x/255) - 1, as the RAFT code does.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(std430, binding = 0) readonly buffer Src { uint bytes[]; };
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Push {
  uint height, width, row_stride, byte_offset;
  uint pad_top, pad_left, out_h, out_w;
  uint bgr;
  uint out_offset;  // in floats: image k of a batch starts at k*3*out_h*out_w
} pc;

uint read_byte(uint index) {
  uint i = index + pc.byte_offset;
  return (bytes[i >> 2u] >> ((i & 3u) * 8u)) & 0xffu;
}

void process(uint i) {
  uint plane = pc.out_h * pc.out_w;
  uint oy = i / pc.out_w, ox = i % pc.out_w;
  int sy = clamp(int(oy) - int(pc.pad_top), 0, int(pc.height) - 1);
  int sx = clamp(int(ox) - int(pc.pad_left), 0, int(pc.width) - 1);
  uint src = uint(sy) * pc.row_stride + uint(sx) * 3u;
  for (uint c = 0u; c < 3u; ++c) {
    uint channel = pc.bgr != 0u ? 2u - c : c;
    float x = float(read_byte(src + channel)) / 255.0;
    dst[pc.out_offset + c * plane + i] = 2.0 * x - 1.0;
  }
}

void main() {
  FOR_EACH_ELEMENT(i, pc.out_h * pc.out_w) process(i);
}
