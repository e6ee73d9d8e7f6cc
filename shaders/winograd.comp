#version 450
// Convolutions through Winograd's minimal filtering: each output tile comes from an input
// patch, and the per-channel-pair multiplies of the tile become one per patch position in the
// transformed domain. Kernels (KY × KX, stride 1, one variant each): 3×3 as F(4×4, 3×3) (6×6
// patches, 36 positions for 144 multiplies), 1×5 as F(1×4, 1×5) and 5×1 as F(4×1, 5×1) (8
// positions for 20), and 3×3 stride 2 (POLYPHASE) as F(4×4, 3×3) over the four phases of the
// input. Three stages, one per STAGE define, run in order on a chunk of tiles:
//  - INPUT:  V[a][c4][t] = Bᵀ d B for the patch d of tile t, 4 input channels per vec4;
//            reads NCHW over the concatenation of up to three channel slices, zero padding.
//  - GEMM:   M[a][o4][t] = Σ_c U[a][c][o4] · V[a][c/4][t].c%4, for every position a;
//            U = G g Gᵀ is transformed on the host in double precision.
//  - OUTPUT: y = Aᵀ M A + bias, activated, written as a tile of 4 output channels into a
//            channel range of an NCHW tensor (HALF_STORAGE: of 16-bit floats).
// Tiles are numbered over (image, tile row, tile column); a dispatch covers tiles
// [tile_offset, tile_offset + chunk), and V and M hold one chunk.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

#if defined(STAGE_INPUT) || defined(STAGE_OUTPUT)
// The kernel shape is a define (one variant per shape): the patch stays in registers only
// when every index into it is known to glslc.
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
const int ALPHA = 6;        // patch side, both axes
#else
const int ALPHA = 8;        // patch length along the kernel's axis
const bool ALONG_Y = WINOGRAD_KY == 5;
#endif
const int TILE = 4;         // outputs per tile along each transformed axis

// F(4,5) at the points 0, ±1, ±2, ±1/2, ∞: Bᵀ (8×8) and Aᵀ (4×8), exact in binary.
const float BT8[64] = float[](
    -1.0, 0.0, 5.25, 0.0, -5.25, 0.0, 1.0, 0.0,
    0.0, 1.0, 1.0, -4.25, -4.25, 1.0, 1.0, 0.0,
    0.0, -1.0, 1.0, 4.25, -4.25, -1.0, 1.0, 0.0,
    0.0, 0.5, 0.25, -2.5, -1.25, 2.0, 1.0, 0.0,
    0.0, -0.5, 0.25, 2.5, -1.25, -2.0, 1.0, 0.0,
    0.0, 2.0, 4.0, -2.5, -5.0, 0.5, 1.0, 0.0,
    0.0, -2.0, 4.0, 2.5, -5.0, -0.5, 1.0, 0.0,
    0.0, -1.0, 0.0, 5.25, 0.0, -5.25, 0.0, 1.0);
const float AT8[32] = float[](
    1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.0,
    0.0, 1.0, -1.0, 2.0, -2.0, 0.5, -0.5, 0.0,
    0.0, 1.0, 1.0, 4.0, 4.0, 0.25, 0.25, 0.0,
    0.0, 1.0, -1.0, 8.0, -8.0, 0.125, -0.125, 1.0);

// Bᵀ x for one line of the patch.
void input_line(inout vec4 x[ALPHA]) {
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3  // F(4,3), written out: most of Bᵀ is zero
  vec4 r0 = 4.0 * x[0] - 5.0 * x[2] + x[4];
  vec4 r1 = -4.0 * (x[1] + x[2]) + x[3] + x[4];
  vec4 r2 = 4.0 * (x[1] - x[2]) - x[3] + x[4];
  vec4 r3 = 2.0 * (x[3] - x[1]) - x[2] + x[4];
  vec4 r4 = 2.0 * (x[1] - x[3]) - x[2] + x[4];
  vec4 r5 = 4.0 * x[1] - 5.0 * x[3] + x[5];
  x[0] = r0; x[1] = r1; x[2] = r2; x[3] = r3; x[4] = r4; x[5] = r5;
#else
  vec4 r[8];
  for (int i = 0; i < 8; ++i) {
    r[i] = vec4(0.0);
    for (int j = 0; j < 8; ++j)
      if (BT8[i * 8 + j] != 0.0) r[i] += BT8[i * 8 + j] * x[j];
  }
  x = r;
#endif
}

// Aᵀ x: one line of the patch becomes its first TILE values.
void output_line(inout vec4 x[ALPHA]) {
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
  vec4 y0 = x[0] + x[1] + x[2] + x[3] + x[4];
  vec4 y1 = x[1] - x[2] + 2.0 * (x[3] - x[4]);
  vec4 y2 = x[1] + x[2] + 4.0 * (x[3] + x[4]);
  vec4 y3 = x[1] - x[2] + 8.0 * (x[3] - x[4]) + x[5];
  x[0] = y0; x[1] = y1; x[2] = y2; x[3] = y3;
#else
  vec4 r[4];
  for (int i = 0; i < 4; ++i) {
    r[i] = vec4(0.0);
    for (int j = 0; j < 8; ++j)
      if (AT8[i * 8 + j] != 0.0) r[i] += AT8[i * 8 + j] * x[j];
  }
  for (int i = 0; i < 4; ++i) x[i] = r[i];
#endif
}
#endif

#ifdef TEXEL_INPUT
#define READ_SCALAR(BUF, INDEX) texelFetch(BUF, int(INDEX)).x
#define READ_VEC4(BUF, INDEX) texelFetch(BUF, int(INDEX))
#define SCALAR_INPUT(B, NAME) layout(binding = B) uniform samplerBuffer NAME
#define VEC4_INPUT(B, NAME) layout(binding = B) uniform samplerBuffer NAME
#else
#define READ_SCALAR(BUF, INDEX) BUF.v[INDEX]
#define READ_VEC4(BUF, INDEX) BUF.v[INDEX]
#define SCALAR_INPUT(B, NAME) layout(std430, binding = B) readonly buffer NAME##_block { float v[]; } NAME
#define VEC4_INPUT(B, NAME) layout(std430, binding = B) readonly buffer NAME##_block { vec4 v[]; } NAME
#endif

#if defined(STAGE_INPUT)
// ---- input transform: one invocation per (tile, block of 4 input channels) -------------------
SCALAR_INPUT(0, in0);
SCALAR_INPUT(1, in1);
SCALAR_INPUT(2, in2);
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
// V's vec4 blocks written one channel (component) at a time.
layout(std430, binding = 3) writeonly buffer Transformed { float transformed[]; };
#else
layout(std430, binding = 3) writeonly buffer Transformed { vec4 transformed[]; };
#endif

layout(push_constant) uniform Push {
  uint in_h, in_w;
  int pad_y, pad_x;
  uint tiles_x, tiles_per_image, tile_offset, chunk;
  uint c0, c1, c2;        // channels taken from each input (0 = unused)
  uint off0, off1, off2;  // first channel taken from each input
  uint tot0, tot1, tot2;  // channel count of each input tensor
  uint c4;                // blocks of 4 channels over the concatenation (zero past the end)
  uint v_offset, v_blocks;  // where they go among V's blocks (several convs may share V)
} pc;

// The input is the elementwise product of input 0 and input 1 (c1 = 0; off1 and tot1 place
// its second factor), as the GRU's r * h, transformed without being stored first. A constant,
// as GRU_UPDATE below: behind a push-constant branch, the update made every output stage 2.9x
// slower on lavapipe.
layout(constant_id = 3) const bool PRODUCT = false;

// Where channel `c` of the concatenated input lives: which binding (0-2; 3 = past the end,
// zero) and the first index of its plane there. The channel is the same in every lane of a
// workgroup, so the choice is made once per channel, not once per value.
uint channel_source(uint n, uint c, out uint base) {
  uint plane = pc.in_h * pc.in_w;
  base = 0u;
  if (c < pc.c0) {
    base = (n * pc.tot0 + pc.off0 + c) * plane;
    return 0u;
  }
  c -= pc.c0;
  if (c < pc.c1) {
    base = (n * pc.tot1 + pc.off1 + c) * plane;
    return 1u;
  }
  c -= pc.c1;
  if (c < pc.c2) {
    base = (n * pc.tot2 + pc.off2 + c) * plane;
    return 2u;
  }
  return 3u;
}

#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
const int PATCH = ALPHA * ALPHA;
#else
const int PATCH = ALPHA;
#endif

#ifdef POLYPHASE
const int STEP = 2;  // the patch's samples in the input plane: 2 * position + phase
#else
const int STEP = 1;
#endif

// The patch of one channel's plane in BUF (its phase PY, PX), zero outside the image.
#define GATHER_PATCH(BUF, PY, PX)                                                        \
  for (int p = 0; p < PATCH; ++p) {                                                      \
    int y = STEP * (y0 + (PATCH == ALPHA ? (ALONG_Y ? p : 0) : p / ALPHA)) + (PY);      \
    int x = STEP * (x0 + (PATCH == ALPHA ? (ALONG_Y ? 0 : p) : p % ALPHA)) + (PX);      \
    bool inside = y >= 0 && y < int(pc.in_h) && x >= 0 && x < int(pc.in_w);             \
    values[p] = inside ? READ_SCALAR(BUF, base + uint(y) * pc.in_w + uint(x)) : 0.0;      \
  }

// The patch of the product of two planes (BUF at base, in1 at base1), zero outside the image.
#define GATHER_PRODUCT(BUF, PY, PX)                                                      \
  for (int p = 0; p < PATCH; ++p) {                                                      \
    int y = STEP * (y0 + (PATCH == ALPHA ? (ALONG_Y ? p : 0) : p / ALPHA)) + (PY);      \
    int x = STEP * (x0 + (PATCH == ALPHA ? (ALONG_Y ? 0 : p) : p % ALPHA)) + (PX);      \
    bool inside = y >= 0 && y < int(pc.in_h) && x >= 0 && x < int(pc.in_w);             \
    uint at = uint(y) * pc.in_w + uint(x);                                               \
    values[p] = inside ? READ_SCALAR(BUF, base + at) * READ_SCALAR(in1, base1 + at) : 0.0; \
  }

void main() {
  uint local = gl_GlobalInvocationID.x;
  uint c4 = gl_GlobalInvocationID.y;
  if (local >= pc.chunk || c4 >= pc.c4) return;
  uint tile = pc.tile_offset + local;
  uint n = tile / pc.tiles_per_image;
  uint in_image = tile % pc.tiles_per_image;
  int ty = int(in_image / pc.tiles_x), tx = int(in_image % pc.tiles_x);
  uint stride = pc.v_blocks * pc.chunk;  // between patch positions in V
  uint first = (pc.v_offset + c4) * pc.chunk + local;
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
  const bool ALONG_Y = false;  // unused: the patch is square
  int y0 = ty * TILE - pc.pad_y, x0 = tx * TILE - pc.pad_x;
#else
  int y0 = (ALONG_Y ? ty * TILE : ty) - pc.pad_y, x0 = (ALONG_Y ? tx : tx * TILE) - pc.pad_x;
#endif
  // 3x3: one channel at a time (lane k of V's blocks), a patch of 36 live values instead of
  // 144 (16 % faster on lavapipe, although each component is stored on its own). The 8-long
  // patches of 1x5 and 5x1 are transformed for 4 channels at once and stored as vec4 (20 %
  // faster than one at a time).
  vec4 line[ALPHA];
#if WINOGRAD_KY != 3 || WINOGRAD_KX != 3
  vec4 lanes4[PATCH];  // the patch, 4 channels per value
#endif
  for (int k = 0; k < 4; ++k) {
    uint base;
#ifdef POLYPHASE
    // A stride-2 conv as a stride-1 one over the space-to-depth map: block c4 holds the four
    // phases (row parity, column parity) of input channel c4; the host rearranges the kernel.
    uint channel = c4;
    int py = k >> 1, px = k & 1;
#else
    uint channel = c4 * 4u + uint(k);
    const int py = 0, px = 0;
#endif
    uint source = channel_source(n, channel, base);
    float values[PATCH];
    if (PRODUCT && source == 0u) {
      uint base1 = (n * pc.tot1 + pc.off1 + channel) * (pc.in_h * pc.in_w);
      GATHER_PRODUCT(in0, py, px)
    } else if (source == 0u) {
      GATHER_PATCH(in0, py, px)
    } else if (source == 1u) {
      GATHER_PATCH(in1, py, px)
    } else if (source == 2u) {
      GATHER_PATCH(in2, py, px)
    } else {
      for (int p = 0; p < PATCH; ++p) values[p] = 0.0;
    }
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
    // Only .x of each line is used, and the compiler narrows the transform to it.
    for (int i = 0; i < ALPHA; ++i) {  // rows: d B
      for (int j = 0; j < ALPHA; ++j) line[j] = vec4(values[i * ALPHA + j]);
      input_line(line);
      for (int j = 0; j < ALPHA; ++j) values[i * ALPHA + j] = line[j].x;
    }
    for (int j = 0; j < ALPHA; ++j) {  // columns: Bᵀ d, stored as they come
      for (int i = 0; i < ALPHA; ++i) line[i] = vec4(values[i * ALPHA + j]);
      input_line(line);
      for (int i = 0; i < ALPHA; ++i)
        transformed[(uint(i * ALPHA + j) * stride + first) * 4u + uint(k)] = line[i].x;
    }
#else
    for (int p = 0; p < PATCH; ++p) lanes4[p][k] = values[p];
#endif
  }
#if WINOGRAD_KY != 3 || WINOGRAD_KX != 3
  line = lanes4;
  input_line(line);
  for (int i = 0; i < ALPHA; ++i) transformed[uint(i) * stride + first] = line[i];
#endif
}

#elif defined(STAGE_GEMM)
// ---- the 36 products: lanes over tiles, every lane of a workgroup on the same output channels,
// so the weight loads are uniform; TILES tiles × OC_VECS blocks of 4 channels per invocation.
// SHUFFLE_WEIGHTS (CPU devices, the workgroup whole subgroups): each lane loads
// WEIGHTS_PER_LANE of the 4 × OC_VECS weight vec4s of a block of input channels and the lanes
// of a subgroup exchange them by subgroupShuffle. On lavapipe a texel load is a call, the same
// for a uniform address, and a shuffle from a constant lane one instruction: the products took
// a third less time.
layout(constant_id = 3) const int TILES = 8;
layout(constant_id = 4) const int OC_VECS = 2;
#ifdef SHUFFLE_WEIGHTS
#extension GL_KHR_shader_subgroup_shuffle : require
layout(constant_id = 5) const int WEIGHTS_PER_LANE = 1;
#endif

VEC4_INPUT(0, transformed);
VEC4_INPUT(1, weights);  // U[a][c][o4], c over c4 * 4 channels, o4 over o4 blocks (padded)
layout(std430, binding = 2) writeonly buffer Products { vec4 products[]; };

layout(push_constant) uniform Push {
  uint c4, o4, chunk;
  uint v_offset, v_blocks;  // the conv's first block among V's blocks, and their count
} pc;

vec4 acc[TILES * OC_VECS];

void main() {
  uint a = gl_WorkGroupID.z;
  uint ob = gl_WorkGroupID.y * uint(OC_VECS);
  uint lanes = gl_WorkGroupSize.x;
  uint first = gl_WorkGroupID.x * lanes * uint(TILES) + gl_LocalInvocationID.x;
  [[unroll]] for (int i = 0; i < TILES * OC_VECS; ++i) acc[i] = vec4(0.0);

  uint v_base = (a * pc.v_blocks + pc.v_offset) * pc.chunk;
  uint u_base = a * pc.c4 * 4u * pc.o4 + ob;
  for (uint c4 = 0u; c4 < pc.c4; ++c4) {
    vec4 v[TILES];
    [[unroll]] for (int t = 0; t < TILES; ++t) {
      uint tile = min(first + uint(t) * lanes, pc.chunk - 1u);  // clamped: stores are guarded
      v[t] = READ_VEC4(transformed, v_base + c4 * pc.chunk + tile);
    }
#ifdef SHUFFLE_WEIGHTS
    vec4 mine[WEIGHTS_PER_LANE];  // weight vec4 number lane * WEIGHTS_PER_LANE + j (clamped)
    [[unroll]] for (int j = 0; j < WEIGHTS_PER_LANE; ++j) {
      uint idx = min(gl_SubgroupInvocationID * uint(WEIGHTS_PER_LANE) + uint(j),
                     uint(4 * OC_VECS - 1));
      mine[j] = READ_VEC4(weights, u_base + (c4 * 4u + idx / uint(OC_VECS)) * pc.o4 +
                                       idx % uint(OC_VECS));
    }
#endif
    [[unroll]] for (int o = 0; o < OC_VECS; ++o) {
      vec4 u[4];
      [[unroll]] for (int k = 0; k < 4; ++k) {
#ifdef SHUFFLE_WEIGHTS
        const int idx = k * OC_VECS + o;
        u[k] = subgroupShuffle(mine[idx % WEIGHTS_PER_LANE], uint(idx / WEIGHTS_PER_LANE));
#else
        u[k] = READ_VEC4(weights, u_base + (c4 * 4u + uint(k)) * pc.o4 + uint(o));
#endif
      }
      [[unroll]] for (int t = 0; t < TILES; ++t)
        [[unroll]] for (int k = 0; k < 4; ++k) acc[o * TILES + t] += u[k] * v[t][k];
    }
  }
  [[unroll]] for (int o = 0; o < OC_VECS; ++o)
    [[unroll]] for (int t = 0; t < TILES; ++t) {
      uint tile = first + uint(t) * lanes;
      if (tile < pc.chunk)
        products[(a * pc.o4 + ob + uint(o)) * pc.chunk + tile] = acc[o * TILES + t];
    }
}

#elif defined(STAGE_OUTPUT)
// ---- output transform: one invocation per (tile, block of 4 output channels) -----------------

VEC4_INPUT(0, products);
layout(std430, binding = 1) readonly buffer Bias { vec4 bias[]; };
layout(std430, binding = 2) writeonly buffer Out { STORED_WORD out_data[]; };
// GRU_UPDATE: the output is the GRU's hidden state h, updated in place as h = (1 - z) h + z q
// for this conv's activated output q: z from binding 3, h read through binding 4 (a view of
// the output; each value is read by the invocation that writes it). A constant, as PRODUCT.
layout(constant_id = 3) const bool GRU_UPDATE = false;
// RESIDUAL: the end of a residual block, out = relu(residual + act(conv)), the residual read
// through binding 3 at the output's own index (a tensor of the output's shape).
layout(constant_id = 4) const bool RESIDUAL = false;
SCALAR_INPUT(3, gate);
SCALAR_INPUT(4, previous);

layout(push_constant) uniform Push {
  uint out_h, out_w;
  uint tiles_x, tiles_per_image, tile_offset, chunk;
  uint out_c, out_c_offset, out_c_total;
  uint o4;
  uint activation;  // ACT_*: a push constant, as one pipeline compiles faster than three
  uint z_c_offset, z_c_total;  // GRU_UPDATE: z's first channel and the channels of its tensor
} pc;

// The activated tile value at (y, x) plus the block's bias b, written for every output
// channel of block ob.
void store(uint n, uint ob, vec4 b, uint y, uint x, vec4 value) {
  if (x >= pc.out_w || y >= pc.out_h) return;
  vec4 r = activate(value + b, int(pc.activation));
  uint plane = pc.out_h * pc.out_w;
  for (int k = 0; k < 4; ++k) {
    uint oc = ob * 4u + uint(k);
    if (oc >= pc.out_c) continue;
    uint at = y * pc.out_w + x, o = (n * pc.out_c_total + pc.out_c_offset + oc) * plane + at;
    float v = r[k];
    if (GRU_UPDATE) {
      float z = READ_SCALAR(gate, (n * pc.z_c_total + pc.z_c_offset + oc) * plane + at);
      v = (1.0 - z) * READ_SCALAR(previous, o) + z * v;
    }
    if (RESIDUAL) v = max(READ_SCALAR(gate, o) + v, 0.0);
    out_data[o] = TO_STORED(v);
  }
}

void main() {
  uint local = gl_GlobalInvocationID.x;
  uint ob = gl_GlobalInvocationID.y;
  if (local >= pc.chunk || ob * 4u >= pc.out_c) return;
  uint tile = pc.tile_offset + local;
  uint n = tile / pc.tiles_per_image;
  uint in_image = tile % pc.tiles_per_image;
  uint ty = in_image / pc.tiles_x, tx = in_image % pc.tiles_x;
  uint stride = pc.o4 * pc.chunk;  // between patch positions in M
  uint first = ob * pc.chunk + local;
  vec4 b = bias[ob];
  vec4 line[ALPHA];
#if WINOGRAD_KY == 3 && WINOGRAD_KX == 3
  uint y0 = ty * uint(TILE), x0 = tx * uint(TILE);
  vec4 m[ALPHA][TILE];
  for (int i = 0; i < ALPHA; ++i) {  // rows: m A
    for (int j = 0; j < ALPHA; ++j)
      line[j] = READ_VEC4(products, uint(i * ALPHA + j) * stride + first);
    output_line(line);
    for (int j = 0; j < TILE; ++j) m[i][j] = line[j];
  }
  for (int j = 0; j < TILE; ++j) {  // columns: Aᵀ m
    for (int i = 0; i < ALPHA; ++i) line[i] = m[i][j];
    output_line(line);
    for (int i = 0; i < TILE; ++i) store(n, ob, b, y0 + uint(i), x0 + uint(j), line[i]);
  }
#else
  for (int i = 0; i < ALPHA; ++i) line[i] = READ_VEC4(products, uint(i) * stride + first);
  output_line(line);
  for (int i = 0; i < TILE; ++i)
    store(n, ob, b, ALONG_Y ? ty * uint(TILE) + uint(i) : ty, ALONG_Y ? tx : tx * uint(TILE) + uint(i),
          line[i]);
#endif
}
#endif
