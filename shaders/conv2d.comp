#version 450
// 2-D convolution, NCHW, zero padding, over the channel concatenation of up to three input
// buffers (each a channel range of a larger tensor), writing into a channel range of the
// output. Fused bias and activation. HALF_STORAGE: the output as 16-bit floats (16-bit inputs
// are read through texel views, TEXEL_INPUT).
//
// One invocation computes PIXELS consecutive output pixels of one row for 4*OC_VECS output
// channels; weights are repacked on the host as vec4 over four output channels, zero past
// C_out. Two ways to spread the work over the lanes of a workgroup:
//  - lanes over pixel tiles (default): every lane of a workgroup shares its output channels,
//    so weight loads are uniform; weights[((oc_block * C_in + ic) * KH + ky) * KW + kx].
//  - OC_LANES: one pixel tile per workgroup, lanes over output-channel blocks, so the input
//    row loads are uniform (scalar loads on CPU drivers) and each lane reads its own weights;
//    weights[((ic * KH + ky) * KW + kx) * oc_groups + oc_block], OC_VECS = 1.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int KH = 3;
layout(constant_id = 4) const int KW = 3;
layout(constant_id = 5) const int STRIDE = 1;
// ACT_RELU stands for "none or ReLU, by pc.relu": the two share one pipeline, since every
// variant costs lavapipe about 0.3 s of LLVM compilation at its first use.
layout(constant_id = 6) const int ACTIVATION = ACT_RELU;
layout(constant_id = 7) const int PIXELS = 8;    // output pixels per invocation along x
layout(constant_id = 8) const int OC_VECS = 1;   // groups of 4 output channels per invocation
// Input buffers in use, 1 to 3: the unused ones' loops are compiled out, a third of the code
// each (most convs read one input, and LLVM's compile time on lavapipe follows the code size).
layout(constant_id = 9) const int INPUTS = 3;
// Rows read four samples per load, from vec4 texel views of the inputs (TEXEL_INPUT, input
// width and PIXELS multiples of 4; with STRIDE 2 the odd samples are loaded and skipped): a
// 1x1 conv is a matrix product whose scalar loads cost lavapipe more than its multiplies, and
// a 3x3 conv's row of 18 samples takes 6 texel loads instead of 18 gathers. The loads start at
// a multiple of 4, ROW_LEAD samples before a tile's first tap (the x padding, mod 4).
layout(constant_id = 10) const bool VEC4_ROWS = false;
layout(constant_id = 13) const int ROW_LEAD = 0;  // 0 without VEC4_ROWS
// Output channels in use of each block of 4, below 4 for a conv with fewer outputs (the flow
// heads' 2): the unused components take no multiplies, which were half of a head's.
layout(constant_id = 14) const int OC_USED = 4;
// The end of a residual block in the same pass: out = relu(residual + act(conv)), the residual
// (binding 6) of the output tensor's shape.
layout(constant_id = 11) const bool RESIDUAL = false;
// Four consecutive pixels of a channel per store (output width and PIXELS multiples of 4, so
// each group of 4 is wholly inside or outside the row): on lavapipe every store is a loop
// over the lanes, and with scalar ones the stores of 4 output blocks took most of a 1x1
// conv's 1 s of LLVM compilation.
layout(constant_id = 12) const bool VEC4_STORES = false;

// The multiply loops carry [[unroll]]: lavapipe then ran the motion encoder's 7x7 convs over
// the 2 flow channels 2x faster (RAFT-small 81 -> 45 ms per frame, RAFT-large 164 -> 80 ms),
// the other convs as before. So does every other loop over the accumulators: left to Mesa's
// heuristics, tiles of several output blocks (OC_VECS > 1) stayed loops, their accumulators in
// memory, and ran 5x slower.
const int ROW = (PIXELS - 1) * STRIDE + KW;      // input samples one kernel row touches
const int ROW_VECS = (ROW_LEAD + ROW + 3) / 4;   // vec4 texels holding them (VEC4_ROWS)
const int ACCS = PIXELS * OC_VECS;

#ifdef TEXEL_INPUT
// Inputs and weights through the texture path (one float / one vec4 per texel).
layout(binding = 0) uniform samplerBuffer in0;
layout(binding = 1) uniform samplerBuffer in1;
layout(binding = 2) uniform samplerBuffer in2;
layout(binding = 3) uniform samplerBuffer weights;
#define LOAD_INPUT(BUF, INDEX) texelFetch(BUF, int(INDEX)).x
#define LOAD_INPUT4(BUF, INDEX4) texelFetch(BUF, int(INDEX4))
#define LOAD_WEIGHT(INDEX) texelFetch(weights, int(INDEX))
layout(binding = 6) uniform samplerBuffer residual;
#define LOAD_RESIDUAL(INDEX) texelFetch(residual, int(INDEX)).x
#else
layout(std430, binding = 0) readonly buffer In0 { float in0[]; };
layout(std430, binding = 1) readonly buffer In1 { float in1[]; };
layout(std430, binding = 2) readonly buffer In2 { float in2[]; };
layout(std430, binding = 3) readonly buffer Weights { vec4 weights[]; };
#define LOAD_INPUT(BUF, INDEX) BUF[INDEX]
#define LOAD_INPUT4(BUF, INDEX4) vec4(0.0)  // VEC4_ROWS needs TEXEL_INPUT
#define LOAD_WEIGHT(INDEX) weights[INDEX]
layout(std430, binding = 6) readonly buffer Residual { float residual[]; };
#define LOAD_RESIDUAL(INDEX) residual[INDEX]
#endif
layout(std430, binding = 4) readonly buffer Bias { vec4 bias[]; };
layout(std430, binding = 5) writeonly buffer Out { STORED_WORD out_data[]; };
layout(std430, binding = 5) writeonly buffer Out4 { STORED4_WORDS out_data4[]; };  // VEC4_STORES

layout(push_constant) uniform Push {
  uint in_h, in_w, out_h, out_w;
  int pad_y, pad_x;
  uint out_c, out_c_offset, out_c_total;
  uint c0, c1, c2;           // channels taken from each input (0 = unused)
  uint off0, off1, off2;     // first channel taken from each input
  uint tot0, tot1, tot2;     // channel count of each input tensor
  uint oc_groups;            // vec4 blocks of output channels in the weights (padded)
  uint relu;                 // with ACTIVATION == ACT_RELU: 1 applies it, 0 is no activation
} pc;

vec4 acc[ACCS];
// Kernel rows loaded together, so that each accumulator takes all their taps at once: lavapipe
// keeps the accumulators in memory, and one load and store per group instead of per tap ran
// RAFT-small's 8-24-channel encoder convs 1.4-1.6x faster. 3x3 kernels as one group; larger
// ones a row at a time (the 7x7 stems 1.45x faster than before, slower with all rows).
const int KY_GROUP = KH * KW <= 9 ? KH : 1;
const int ROW_SLOTS = 4 * ROW_VECS;
float row[KY_GROUP * ROW_SLOTS];

#ifdef OC_LANES
#define WEIGHT_INDEX(v, gic, ky, kx) \
  (((gic) * uint(KH) + uint(ky)) * uint(KW) + uint(kx)) * pc.oc_groups + ocb0 + uint(v)
#else
#define WEIGHT_INDEX(v, gic, ky, kx) \
  ((((ocb0 + uint(v)) * c_in + (gic)) * uint(KH) + uint(ky)) * uint(KW) + uint(kx))
#endif

// acc += w * x over the OC_USED components in use.
#define MULTIPLY_ADD(ACC, W, X)                     \
  if (OC_USED == 4) ACC += (W) * (X);               \
  else if (OC_USED == 3) ACC.xyz += (W).xyz * (X);  \
  else if (OC_USED == 2) ACC.xy += (W).xy * (X);    \
  else ACC.x += (W).x * (X);

// The taps of kernel rows [ky0, ky0 + KY_GROUP) for one input channel (plane, gic). Rows
// outside the input are read as zeros rather than skipped, so that the group stays unrolled;
// each accumulator still takes its taps in the order (ky, kx), as before.
#define ROW_GROUP(BUF, ky0)                                                              \
  {                                                                                      \
    [[unroll]] for (int g = 0; g < KY_GROUP; ++g) {                                      \
      int iy = int(oy) * STRIDE - pc.pad_y + (ky0) + g;                                  \
      bool inside = iy >= 0 && iy < int(pc.in_h);                                        \
      uint line = plane + uint(clamp(iy, 0, int(pc.in_h) - 1)) * pc.in_w;                \
      if (VEC4_ROWS) {                                                                   \
        [[unroll]] for (int j = 0; j < ROW_VECS; ++j) {                                   \
          int ix = ix0 - ROW_LEAD + 4 * j;                                               \
          vec4 r4 = inside && ix >= 0 && ix < int(pc.in_w) ? LOAD_INPUT4(BUF, (line + uint(ix)) / 4u) \
                                                           : vec4(0.0);                 \
          [[unroll]] for (int k = 0; k < 4; ++k) row[g * ROW_SLOTS + 4 * j + k] = r4[k];  \
        }                                                                                \
      } else {                                                                           \
        [[unroll]] for (int j = 0; j < ROW; ++j) {                                       \
          int ix = ix0 + j;                                                              \
          row[g * ROW_SLOTS + j] =                                                       \
              inside && ix >= 0 && ix < int(pc.in_w) ? LOAD_INPUT(BUF, line + uint(ix)) : 0.0; \
        }                                                                                \
      }                                                                                  \
    }                                                                                    \
    [[unroll]] for (int v = 0; v < OC_VECS; ++v) {                                       \
      vec4 w[KY_GROUP * KW];                                                             \
      [[unroll]] for (int k = 0; k < KY_GROUP * KW; ++k)                                 \
        w[k] = LOAD_WEIGHT(WEIGHT_INDEX(v, gic, (ky0) + k / KW, k % KW));                \
      [[unroll]] for (int p = 0; p < PIXELS; ++p)                                        \
        [[unroll]] for (int k = 0; k < KY_GROUP * KW; ++k)                               \
          MULTIPLY_ADD(acc[v * PIXELS + p], w[k], row[(k / KW) * ROW_SLOTS + ROW_LEAD + p * STRIDE + k % KW]); \
    }                                                                                    \
  }

// Accumulates `count` channels of one input. BUF is the buffer array, IC_BASE the index of its
// first channel in the concatenated input. One group of rows is unrolled; a loop over single
// rows keeps 7x7 kernels compact (unrolled, the stem ran 20 -> 25 ms).
#define ACCUMULATE(BUF, COUNT, OFFSET, TOTAL, IC_BASE)                                   \
  for (uint ic = 0u; ic < COUNT; ++ic) {                                                 \
    uint plane = ((n * TOTAL + OFFSET + ic) * pc.in_h) * pc.in_w;                        \
    uint gic = IC_BASE + ic;                                                             \
    if (KY_GROUP == KH) ROW_GROUP(BUF, 0)                                                \
    else for (int ky = 0; ky < KH; ++ky) ROW_GROUP(BUF, ky)                              \
  }

void main() {
  uint tiles_per_row = (pc.out_w + uint(PIXELS) - 1u) / uint(PIXELS);
#ifdef OC_LANES
  uint tile = gl_WorkGroupID.x;
  uint ocb0 = gl_WorkGroupID.y * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
#else
  uint tile = gl_GlobalInvocationID.x;
  if (tile >= tiles_per_row * pc.out_h) return;
  uint ocb0 = gl_WorkGroupID.y * uint(OC_VECS);   // first vec4 block of output channels
#endif
  uint oy = tile / tiles_per_row;
  uint ox0 = (tile % tiles_per_row) * uint(PIXELS);
  uint n = gl_WorkGroupID.z;
  uint c_in = pc.c0 + pc.c1 + pc.c2;
  int ix0 = int(ox0) * STRIDE - pc.pad_x;

  [[unroll]] for (int v = 0; v < OC_VECS; ++v) {
    vec4 b = bias[ocb0 + uint(v)];
    [[unroll]] for (int p = 0; p < PIXELS; ++p) acc[v * PIXELS + p] = b;
  }

  ACCUMULATE(in0, pc.c0, pc.off0, pc.tot0, 0u)
  if (INPUTS >= 2) ACCUMULATE(in1, pc.c1, pc.off1, pc.tot1, pc.c0)
  if (INPUTS >= 3) ACCUMULATE(in2, pc.c2, pc.off2, pc.tot2, pc.c0 + pc.c1)

  uint plane_size = pc.out_h * pc.out_w;
  [[unroll]] for (int i = 0; i < ACCS; ++i) {
    if (ACTIVATION != ACT_RELU) acc[i] = activate(acc[i], ACTIVATION);
    else if (pc.relu != 0u) acc[i] = max(acc[i], vec4(0.0));
  }
  [[unroll]] for (int v = 0; v < OC_VECS; ++v) {
    [[unroll]] for (int k = 0; k < 4; ++k) {
      uint oc = (ocb0 + uint(v)) * 4u + uint(k);
      if (oc >= pc.out_c) continue;
      uint row_start = (n * pc.out_c_total + pc.out_c_offset + oc) * plane_size + oy * pc.out_w;
      if (VEC4_STORES) {
        [[unroll]] for (int g = 0; g < PIXELS / 4; ++g) {
          uint ox = ox0 + uint(4 * g);
          if (ox >= pc.out_w) continue;
          uint index = row_start + ox;
          vec4 r;
          [[unroll]] for (int j = 0; j < 4; ++j) {
            r[j] = acc[v * PIXELS + 4 * g + j][k];
            if (RESIDUAL) r[j] = max(LOAD_RESIDUAL(index + uint(j)) + r[j], 0.0);
          }
          out_data4[index / 4u] = TO_STORED4(r);
        }
      } else {
        [[unroll]] for (int p = 0; p < PIXELS; ++p) {
          uint ox = ox0 + uint(p);
          if (ox >= pc.out_w) continue;
          uint index = row_start + ox;
          float r = acc[v * PIXELS + p][k];
          out_data[index] = TO_STORED(RESIDUAL ? max(LOAD_RESIDUAL(index) + r, 0.0) : r);
        }
      }
    }
  }
}
