#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// Forward-backward consistency: a pixel p is consistent when the backward flow sampled at
// p + f(p) brings it back, |f + b∘f|² < alpha (|f|² + |b∘f|²) + beta. The flows are planar
// (u plane, v plane) on a padded grid; the check runs on the crop [top, top + h) × [left,
// left + w), the input image. b∘f is bilinear over the crop (edge taps clamped, their weight is
// zero there); a p + f(p) outside [0, w - 1] × [0, h - 1] has no backward flow to compare and
// is inconsistent. Out: 1.0 consistent, 0.0 not, h × w.
layout(local_size_x_id = 0) in;
layout(std430, binding = 0) readonly buffer Forward { float fwd[]; };
layout(std430, binding = 1) readonly buffer Backward { float bwd[]; };
layout(std430, binding = 2) writeonly buffer Mask { float mask[]; };
layout(push_constant) uniform Push {
  uint padded_h, padded_w, top, left, h, w;
  float alpha, beta;
} pc;

float backward_at(uint plane, uint x, uint y) {
  return bwd[plane + (pc.top + y) * pc.padded_w + pc.left + x];
}

void process(uint i) {
  uint y = i / pc.w, x = i % pc.w;
  uint plane = pc.padded_h * pc.padded_w;
  uint at = (pc.top + y) * pc.padded_w + pc.left + x;
  float fu = fwd[at], fv = fwd[plane + at];
  float qx = float(x) + fu, qy = float(y) + fv;
  // Written with '!' so that a NaN flow is inconsistent too.
  if (!(qx >= 0.0 && qx <= float(pc.w - 1u) && qy >= 0.0 && qy <= float(pc.h - 1u))) {
    mask[i] = 0.0;
    return;
  }
  float x0f = floor(qx), y0f = floor(qy);
  uint x0 = uint(x0f), y0 = uint(y0f);
  uint x1 = min(x0 + 1u, pc.w - 1u), y1 = min(y0 + 1u, pc.h - 1u);
  float wx1 = qx - x0f, wx0 = 1.0 - wx1;
  float wy1 = qy - y0f, wy0 = 1.0 - wy1;
  float b[2];
  for (uint c = 0u; c < 2u; ++c) {
    uint p = c * plane;
    b[c] = backward_at(p, x0, y0) * (wx0 * wy0) + backward_at(p, x1, y0) * (wx1 * wy0) +
           backward_at(p, x0, y1) * (wx0 * wy1) + backward_at(p, x1, y1) * (wx1 * wy1);
  }
  float du = fu + b[0], dv = fv + b[1];
  float lhs = du * du + dv * dv;
  float rhs = pc.alpha * ((fu * fu + fv * fv) + (b[0] * b[0] + b[1] * b[1])) + pc.beta;
  mask[i] = lhs < rhs ? 1.0 : 0.0;
}

void main() {
  FOR_EACH_ELEMENT(i, pc.h * pc.w) process(i);
}
