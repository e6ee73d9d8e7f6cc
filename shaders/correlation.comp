#version 450
// All-pairs correlation volume: corr[p][q] = <f1(:, p), f2(:, q)> / sqrt(C) for two C×HW
// maps, stored p-major (one H×W plane per pixel p of the first image), as RAFT's pyramid
// expects. Each invocation computes a TILE_P × TILE_Q block of the matrix product.
//
// PACKED_FEATURES: the maps are vec4 channel blocks ([C/4][HW], texel buffers), lanes run
// over q and share their p (so the f1 loads are uniform), and one dispatch writes the rows
// [p_begin, p_begin + p_count) into a binding that starts at row p_begin: a volume larger
// than the device's storage binding is written a range of rows at a time; HALF_STORAGE: as
// 16-bit floats.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int TILE_P = 4;
layout(constant_id = 4) const int TILE_Q = 8;

#ifdef PACKED_FEATURES
// As a matrix product: lanes over q (TILE_Q columns each, `lanes` apart), the workgroup's
// rows p shared (uniform f1 loads), accumulators as vec4 over 4 rows p so that every multiply
// is a vec4 times a scalar of f2. f2 may be a pooled map (q_pixels columns): the volume of a
// pyramid level is then built directly, since pooling commutes with the product.
// SHUFFLE_ROWS (CPU devices, the workgroup whole subgroups): each lane loads ROWS_PER_LANE of
// the TILE_P rows of a channel block and the lanes exchange them by subgroupShuffle, as
// winograd.comp's products exchange their weights; large tiles then pay: on lavapipe 40 x 8
// took 160 ms for RAFT-small's level 0 against 270 ms for 8 x 8 unshuffled. The loops carry
// [[unroll]]: tiles past 64 accumulators, left as loops, ran 15x slower. With SHUFFLE_ROWS a
// lane's columns are also adjacent, and with VEC4_STORES (planes of whole vec4s, TILE_Q a
// multiple of 4) its rows are stored as vec4s: lavapipe stores lane by lane, one loop over the
// lanes per store whatever its width (RAFT-small's level 0 at 440x1024: 161 -> 145 ms). A
// constant, not a branch: lavapipe runs both sides of a branch, masked.
#ifdef SHUFFLE_ROWS
#extension GL_KHR_shader_subgroup_shuffle : require
layout(constant_id = 5) const int ROWS_PER_LANE = 1;
layout(constant_id = 6) const bool VEC4_STORES = false;
#else
const bool VEC4_STORES = false;
#endif
layout(binding = 0) uniform samplerBuffer f1;
layout(binding = 1) uniform samplerBuffer f2;
layout(std430, binding = 2) writeonly buffer Corr { STORED_WORD corr[]; };
layout(std430, binding = 2) writeonly buffer Corr4 { STORED4_WORDS corr4[]; };
layout(push_constant) uniform Push { uint channels, pixels, p_begin, p_count, q_pixels; } pc;

const int P_VECS = TILE_P / 4;
vec4 acc[P_VECS * TILE_Q];

void main() {
  uint lanes = gl_WorkGroupSize.x;
#ifdef SHUFFLE_ROWS
  uint q_first = (gl_WorkGroupID.x * lanes + gl_LocalInvocationID.x) * uint(TILE_Q), q_step = 1u;
#else
  uint q_first = gl_WorkGroupID.x * lanes * uint(TILE_Q) + gl_LocalInvocationID.x, q_step = lanes;
#endif
  uint row0 = gl_WorkGroupID.y * uint(TILE_P);  // within the bound rows
  if (row0 >= pc.p_count) return;
  uint p_last = pc.p_begin + pc.p_count - 1u;
  [[unroll]] for (int k = 0; k < P_VECS * TILE_Q; ++k) acc[k] = vec4(0.0);

  for (uint c4 = 0u; c4 < (pc.channels + 3u) / 4u; ++c4) {
    vec4 b[TILE_Q];
    [[unroll]] for (int t = 0; t < TILE_Q; ++t) {
      uint q = min(q_first + uint(t) * q_step, pc.q_pixels - 1u);  // clamped: stores are guarded
      b[t] = texelFetch(f2, int(c4 * pc.q_pixels + q));
    }
    uint row = c4 * pc.pixels + pc.p_begin + row0, last = c4 * pc.pixels + p_last;
#ifdef SHUFFLE_ROWS
    vec4 mine[ROWS_PER_LANE];  // row lane * ROWS_PER_LANE + j of the tile (clamped)
    [[unroll]] for (int j = 0; j < ROWS_PER_LANE; ++j) {
      uint r = min(gl_SubgroupInvocationID * uint(ROWS_PER_LANE) + uint(j), uint(TILE_P - 1));
      mine[j] = texelFetch(f1, int(min(row + r, last)));
    }
#endif
    [[unroll]] for (int o = 0; o < P_VECS; ++o) {
      vec4 a[4];
      [[unroll]] for (int i = 0; i < 4; ++i) {
        const int r = 4 * o + i;
#ifdef SHUFFLE_ROWS
        a[i] = subgroupShuffle(mine[r % ROWS_PER_LANE], uint(r / ROWS_PER_LANE));
#else
        a[i] = texelFetch(f1, int(min(row + uint(r), last)));
#endif
      }
      vec4 u[4];  // channel k of the 4 rows
      [[unroll]] for (int k = 0; k < 4; ++k) u[k] = vec4(a[0][k], a[1][k], a[2][k], a[3][k]);
      [[unroll]] for (int t = 0; t < TILE_Q; ++t)
        [[unroll]] for (int k = 0; k < 4; ++k) acc[o * TILE_Q + t] += u[k] * b[t][k];
    }
  }
  float scale = sqrt(float(pc.channels));
  if (VEC4_STORES) {
    [[unroll]] for (int o = 0; o < P_VECS; ++o)
      [[unroll]] for (int i = 0; i < 4; ++i) {
        uint r = row0 + uint(4 * o + i);
        [[unroll]] for (int t = 0; t < TILE_Q; t += 4) {
          uint q = q_first + uint(t);  // a multiple of 4, as the plane's start
          const int k = o * TILE_Q + t;
          if (r < pc.p_count && q < pc.q_pixels)
            corr4[(r * pc.q_pixels + q) / 4u] = TO_STORED4(
                vec4(acc[k][i], acc[k + 1][i], acc[k + 2][i], acc[k + 3][i]) / scale);
        }
      }
    return;
  }
  [[unroll]] for (int o = 0; o < P_VECS; ++o)
    [[unroll]] for (int i = 0; i < 4; ++i) {
      uint r = row0 + uint(4 * o + i);
      [[unroll]] for (int t = 0; t < TILE_Q; ++t) {
        uint q = q_first + uint(t) * q_step;
        if (r < pc.p_count && q < pc.q_pixels)
          corr[r * pc.q_pixels + q] = TO_STORED(acc[o * TILE_Q + t][i] / scale);
      }
    }
}
#else
layout(std430, binding = 0) readonly buffer F1 { float f1[]; };
layout(std430, binding = 1) readonly buffer F2 { float f2[]; };
layout(std430, binding = 2) writeonly buffer Corr { float corr[]; };
layout(push_constant) uniform Push { uint channels, pixels; } pc;  // pixels = H*W

void main() {
  uint q_tiles = (pc.pixels + uint(TILE_Q) - 1u) / uint(TILE_Q);
  uint tile = gl_GlobalInvocationID.x;
  uint p0 = gl_GlobalInvocationID.y * uint(TILE_P);
  if (tile >= q_tiles || p0 >= pc.pixels) return;
  uint q0 = tile * uint(TILE_Q);

  float acc[TILE_P * TILE_Q];
  for (int k = 0; k < TILE_P * TILE_Q; ++k) acc[k] = 0.0;
  float a[TILE_P];
  float b[TILE_Q];
  for (uint c = 0u; c < pc.channels; ++c) {
    uint row = c * pc.pixels;
    for (int i = 0; i < TILE_P; ++i) a[i] = (p0 + uint(i) < pc.pixels) ? f1[row + p0 + uint(i)] : 0.0;
    for (int j = 0; j < TILE_Q; ++j) b[j] = (q0 + uint(j) < pc.pixels) ? f2[row + q0 + uint(j)] : 0.0;
    for (int i = 0; i < TILE_P; ++i)
      for (int j = 0; j < TILE_Q; ++j) acc[i * TILE_Q + j] += a[i] * b[j];
  }
  float scale = sqrt(float(pc.channels));
  for (int i = 0; i < TILE_P; ++i) {
    uint p = p0 + uint(i);
    if (p >= pc.pixels) break;
    for (int j = 0; j < TILE_Q; ++j) {
      uint q = q0 + uint(j);
      if (q < pc.pixels) corr[p * pc.pixels + q] = acc[i * TILE_Q + j] / scale;
    }
  }
}
#endif
