#version 450
// RAFT's correlation pyramid lookup at coords1, for every level and every offset
// (dx, dy) in -R..R, bilinear with align_corners semantics at pixel coordinates, each
// out-of-range tap contributing zero. Output channel l*(2R+1)^2 + (dx+R)*(2R+1) + (dy+R).
//
// ON_THE_FLY = false: samples the precomputed volume of each level (one Hl×Wl plane per
// pixel p). ON_THE_FLY = true: no volume; each integer tap is the dot product of fmap1(p)
// with the level's pooled fmap2, which equals the pooled volume exactly in real arithmetic.
// All taps of one (p, level) share their fractional position, so the (2R+2)^2 integer
// neighbours are computed once and combined.
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;
layout(constant_id = 3) const int RADIUS = 4;
layout(constant_id = 4) const bool ON_THE_FLY = false;
const int SIDE = 2 * RADIUS + 1;
const int GRID = 2 * RADIUS + 2;

// Volume mode: bindings 0..3 are the four levels (binding 4 is unused).
// On-the-fly: binding 0 is fmap1 (C×H×W), bindings 1..4 are fmap2 pooled 0..3 times.
// TEXEL_INPUT: every level through uniform texel buffers (the faster texture path), which
// also reach past the storage binding limit; on the fly, the five maps are then blocks of 4
// channels, [C/4][H][W][4], read as vec4 texels: a quarter of the loads.
#ifdef TEXEL_INPUT
layout(binding = 0) uniform samplerBuffer level0;
layout(binding = 1) uniform samplerBuffer level1;
layout(binding = 2) uniform samplerBuffer level2;
layout(binding = 3) uniform samplerBuffer level3;
layout(binding = 4) uniform samplerBuffer level4;
#define LOAD(BUF, INDEX) texelFetch(BUF, int(INDEX)).x
#else
layout(std430, binding = 0) readonly buffer L0 { float level0[]; };
layout(std430, binding = 1) readonly buffer L1 { float level1[]; };
layout(std430, binding = 2) readonly buffer L2 { float level2[]; };
layout(std430, binding = 3) readonly buffer L3 { float level3[]; };
layout(std430, binding = 4) readonly buffer L4 { float level4[]; };
#define LOAD(BUF, INDEX) BUF[INDEX]
#endif
layout(std430, binding = 5) readonly buffer Coords { float coords[]; };  // 1×2×H×W
layout(std430, binding = 6) writeonly buffer Out { float out_data[]; };  // 1×L·SIDE²×H×W

layout(push_constant) uniform Push {
  uint h, w;              // level-0 grid (the feature map size)
  uint lh[4], lw[4];      // level sizes
  uint channels;          // on-the-fly: feature channels
  uint out_c_offset, out_c_total;
} pc;

float g[GRID * GRID];

// Fill g with the (2R+2)^2 integer taps around (cx, cy) of level L for pixel p: volume
// entries, or dot products; zero outside the level.
#define VOLUME_TAP(BUF, L)                                                                  \
  for (int gy = 0; gy < GRID; ++gy)                                                         \
    for (int gx = 0; gx < GRID; ++gx) {                                                     \
      int qy = y0 + gy, qx = x0 + gx;                                                       \
      bool inside = qy >= 0 && qy < int(pc.lh[L]) && qx >= 0 && qx < int(pc.lw[L]);         \
      g[gy * GRID + gx] = inside ? LOAD(BUF, (p * pc.lh[L] + uint(qy)) * pc.lw[L] + uint(qx)) : 0.0; \
    }

// On the fly, a feature is one channel (storage buffers) or a block of 4 (texel buffers, the
// maps in channel blocks); FEATURE_PRODUCT is their contribution to a dot product.
#ifdef TEXEL_INPUT
#define FEATURE vec4
#define FEATURE_STEPS ((pc.channels + 3u) / 4u)
#define FEATURE_AT(BUF, INDEX) texelFetch(BUF, int(INDEX))
#define FEATURE_PRODUCT(A, B) dot(A, B)
#else
#define FEATURE float
#define FEATURE_STEPS pc.channels
#define FEATURE_AT(BUF, INDEX) BUF[INDEX]
#define FEATURE_PRODUCT(A, B) ((A) * (B))
#endif
#define DOT_TAP(BUF, L)                                                                     \
  {                                                                                         \
    uint hw = pc.lh[L] * pc.lw[L];                                                          \
    for (int k = 0; k < GRID * GRID; ++k) g[k] = 0.0;                                       \
    for (uint c = 0u; c < FEATURE_STEPS; ++c) {                                             \
      FEATURE f = FEATURE_AT(level0, c * pc.h * pc.w + p);                                  \
      for (int gy = 0; gy < GRID; ++gy) {                                                   \
        int qy = y0 + gy;                                                                   \
        if (qy < 0 || qy >= int(pc.lh[L])) continue;                                        \
        for (int gx = 0; gx < GRID; ++gx) {                                                 \
          int qx = x0 + gx;                                                                 \
          if (qx < 0 || qx >= int(pc.lw[L])) continue;                                      \
          g[gy * GRID + gx] +=                                                              \
              FEATURE_PRODUCT(f, FEATURE_AT(BUF, c * hw + uint(qy) * pc.lw[L] + uint(qx))); \
        }                                                                                   \
      }                                                                                     \
    }                                                                                       \
    float scale = sqrt(float(pc.channels));                                                 \
    for (int k = 0; k < GRID * GRID; ++k) g[k] /= scale;                                    \
  }

void main() {
  uint p = gl_GlobalInvocationID.x;
  uint level = gl_GlobalInvocationID.y;
  uint pixels = pc.h * pc.w;
  if (p >= pixels || level >= 4u) return;

  float scale = 1.0 / float(1u << level);
  float cx = coords[p] * scale;
  float cy = coords[pixels + p] * scale;
  // Sample positions are (cx + dx, cy + dy); their corners are floor(c) - R + {0..2R+1}.
  float fx = floor(cx), fy = floor(cy);
  float ax = cx - fx, ay = cy - fy;
  int x0 = int(fx) - RADIUS, y0 = int(fy) - RADIUS;

  if (ON_THE_FLY) {
    if (level == 0u) DOT_TAP(level1, 0)
    else if (level == 1u) DOT_TAP(level2, 1)
    else if (level == 2u) DOT_TAP(level3, 2)
    else DOT_TAP(level4, 3)
  } else {
    if (level == 0u) VOLUME_TAP(level0, 0)
    else if (level == 1u) VOLUME_TAP(level1, 1)
    else if (level == 2u) VOLUME_TAP(level2, 2)
    else VOLUME_TAP(level3, 3)
  }

  uint base = (pc.out_c_offset + level * uint(SIDE * SIDE)) * pixels + p;
  for (int i = 0; i < SIDE; ++i) {      // dx + R: the slow index
    for (int j = 0; j < SIDE; ++j) {    // dy + R
      float v00 = g[j * GRID + i], v01 = g[j * GRID + i + 1];
      float v10 = g[(j + 1) * GRID + i], v11 = g[(j + 1) * GRID + i + 1];
      float v = (1.0 - ay) * ((1.0 - ax) * v00 + ax * v01) + ay * ((1.0 - ax) * v10 + ax * v11);
      out_data[base + uint(i * SIDE + j) * pixels] = v;
    }
  }
}
