#version 450
// Elementwise operations on flat ranges of tensors. Offsets are in elements, so a channel
// range of a tensor (z and r of the GRU, the hidden and context halves) is addressed without
// copies.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

#define OP_ADD_RELU 0       // out = relu(a + b)
#define OP_MUL 1            // out = a * b
#define OP_GRU_UPDATE 2     // out = (1 - a) * out + a * b      (a = z, b = q, out = h)
#define OP_TANH 3           // out = tanh(a)
#define OP_RELU 4           // out = relu(a)
#define OP_UPDATE_COORDS 5  // out += a (coords1 += delta); aux = out - pixel grid (the flow)

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int OP = OP_ADD_RELU;

// TEXEL_INPUT: a and b through uniform texel buffers (faster loads on CPU drivers).
#ifdef TEXEL_INPUT
layout(binding = 0) uniform samplerBuffer a_texels;
layout(binding = 1) uniform samplerBuffer b_texels;
#define A(INDEX) texelFetch(a_texels, int(INDEX)).x
#define B(INDEX) texelFetch(b_texels, int(INDEX)).x
#else
layout(std430, binding = 0) readonly buffer A_ { float a[]; };
layout(std430, binding = 1) readonly buffer B_ { float b[]; };
#define A(INDEX) a[INDEX]
#define B(INDEX) b[INDEX]
#endif
// HALF_STORAGE: out and aux are 16-bit floats (a and b then come through texel views).
layout(std430, binding = 2) buffer Out { STORED out_data[]; };  // read by the GRU update
layout(std430, binding = 2) buffer OutWords { STORED_WORD out_words[]; };
layout(std430, binding = 3) writeonly buffer Aux { STORED_WORD aux[]; };

layout(push_constant) uniform Push {
  uint count, a_offset, b_offset, out_offset, aux_offset;
  uint width, plane_size;  // OP_UPDATE_COORDS: the grid's width and H*W
} pc;

void process(uint i) {
  uint o = pc.out_offset + i;
  if (OP == OP_ADD_RELU) {
    out_words[o] = TO_STORED(max(A(pc.a_offset + i) + B(pc.b_offset + i), 0.0));
  } else if (OP == OP_MUL) {
    out_words[o] = TO_STORED(A(pc.a_offset + i) * B(pc.b_offset + i));
  } else if (OP == OP_GRU_UPDATE) {
    float z = A(pc.a_offset + i);
    out_words[o] = TO_STORED((1.0 - z) * float(out_data[o]) + z * B(pc.b_offset + i));
  } else if (OP == OP_TANH) {
    out_words[o] = TO_STORED(safe_tanh(A(pc.a_offset + i)));
  } else if (OP == OP_RELU) {
    out_words[o] = TO_STORED(max(A(pc.a_offset + i), 0.0));
  } else if (OP == OP_UPDATE_COORDS) {
    // i runs over the two planes (x then y) of a 1×2×H×W tensor.
    float c = float(out_data[o]) + A(pc.a_offset + i);
    out_words[o] = TO_STORED(c);
    uint p = i % pc.plane_size;
    float grid = (i < pc.plane_size) ? float(p % pc.width) : float(p / pc.width);
    aux[pc.aux_offset + i] = TO_STORED(c - grid);
  }
}

void main() {
  FOR_EACH_ELEMENT(i, pc.count) process(i);
}
