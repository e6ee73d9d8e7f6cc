#version 450
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
// Counts the NaN and infinite values of a float buffer into count[slot] (atomically): the
// last check of a flow before it reaches the caller, so that a non-finite result is reported
// instead of returned as if it were a flow.
layout(local_size_x_id = 0) in;
layout(std430, binding = 0) readonly buffer Values { float values[]; };
layout(std430, binding = 1) buffer Count { uint count[]; };
layout(push_constant) uniform Push { uint n, slot; } pc;

void main() {
  uint found = 0u;
  FOR_EACH_ELEMENT(i, pc.n) {
    float v = values[i];
    if (isnan(v) || isinf(v)) ++found;
  }
  if (found > 0u) atomicAdd(count[pc.slot], found);
}
