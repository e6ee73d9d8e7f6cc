#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// Full-resolution flow from the 1/8 flow. CONVEX: RAFT-large's learned upsampling, a softmax
// over 9 neighbours of the mask (already scaled by 0.25) weighting 8*flow of the 3×3
// neighbourhood, zero outside. BILINEAR: RAFT-small's 8 * bilinear resize, align_corners.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const bool CONVEX = true;

layout(std430, binding = 0) readonly buffer Flow { float flow[]; };  // 1×2×H×W
layout(std430, binding = 1) readonly buffer Mask { float mask[]; };  // 1×576×H×W
layout(std430, binding = 2) writeonly buffer Out { float out_data[]; };  // 1×2×8H×8W
layout(push_constant) uniform Push { uint h, w; } pc;

void process(uint i) {
  uint oh = 8u * pc.h, ow = 8u * pc.w;
  uint oy = i / ow, ox = i % ow;
  uint plane = pc.h * pc.w;
  float u = 0.0, v = 0.0;
  if (CONVEX) {
    uint y = oy / 8u, x = ox / 8u, a = oy % 8u, b = ox % 8u;
    float logits[9];
    float m = -1e30;
    for (int k = 0; k < 9; ++k) {
      logits[k] = mask[(uint(k) * 64u + a * 8u + b) * plane + y * pc.w + x];
      m = max(m, logits[k]);
    }
    float denom = 0.0;
    for (int k = 0; k < 9; ++k) {
      logits[k] = exp(logits[k] - m);
      denom += logits[k];
    }
    for (int k = 0; k < 9; ++k) {
      int ny = int(y) + k / 3 - 1, nx = int(x) + k % 3 - 1;
      if (ny < 0 || ny >= int(pc.h) || nx < 0 || nx >= int(pc.w)) continue;
      float wgt = logits[k] / denom;
      uint q = uint(ny) * pc.w + uint(nx);
      u += wgt * (8.0 * flow[q]);
      v += wgt * (8.0 * flow[plane + q]);
    }
  } else {
    // torch's align_corners source index: scale = (in - 1) / (out - 1), src = scale * dst.
    float sy = oh > 1u ? float(pc.h - 1u) / float(oh - 1u) : 0.0;
    float sx = ow > 1u ? float(pc.w - 1u) / float(ow - 1u) : 0.0;
    float fy = sy * float(oy), fx = sx * float(ox);
    uint y0 = uint(fy), x0 = uint(fx);
    uint y1 = min(y0 + 1u, pc.h - 1u), x1 = min(x0 + 1u, pc.w - 1u);
    float ly = fy - float(y0), lx = fx - float(x0);
    for (uint c = 0u; c < 2u; ++c) {
      uint base = c * plane;
      float top = (1.0 - lx) * flow[base + y0 * pc.w + x0] + lx * flow[base + y0 * pc.w + x1];
      float bot = (1.0 - lx) * flow[base + y1 * pc.w + x0] + lx * flow[base + y1 * pc.w + x1];
      float r = 8.0 * ((1.0 - ly) * top + ly * bot);
      if (c == 0u) u = r; else v = r;
    }
  }
  out_data[i] = u;
  out_data[oh * ow + i] = v;
}

void main() {
  FOR_EACH_ELEMENT(i, 64u * pc.h * pc.w) process(i);
}
