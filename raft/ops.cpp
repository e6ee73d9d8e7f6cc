#include "raft/ops.hpp"

#include <algorithm>
#include <cmath>

#include "runtime/transfer.hpp"
#include "vkflow_spirv.hpp"

namespace vkflow::raft {
namespace {

constexpr uint32_t kWorkgroup = 64;
// Workgroups per dispatch dimension that every Vulkan device allows (maxComputeWorkGroupCount).
constexpr size_t kMaxGroups = 65535;

uint32_t groups_for(size_t items, uint32_t per_group) {
  return static_cast<uint32_t>((items + per_group - 1) / per_group);
}

// A 1-D job of `items` invocations: at most kMaxGroups workgroups along x; the shaders stride
// over the rest (FOR_EACH_ELEMENT in shaders/common.glsl).
std::array<uint32_t, 3> flat_groups(size_t items, uint32_t per_group) {
  const size_t groups = (items + per_group - 1) / per_group;
  return {static_cast<uint32_t>(std::min(groups, kMaxGroups)), 1, 1};
}

uint32_t u32(size_t v) {
  if (v > 0xffffffffu) fail(ErrorCode::kTooLarge, "tensor index exceeds 32 bits");
  return static_cast<uint32_t>(v);
}

const rt::Pipeline& pipeline(rt::Context& ctx, const char* name, std::span<const uint32_t> spirv,
                             uint32_t bindings, uint32_t push_bytes, uint32_t workgroup,
                             std::vector<uint32_t> constants) {
  return ctx.pipelines().get(
      {name, spirv, bindings, push_bytes, {workgroup, 1, 1}, std::move(constants)});
}

// A kernel's compiled variants: storage-buffer loads, texel loads (its `texel_mask` bindings
// as uniform texel buffers), and the `_half` twins of both writing 16-bit outputs (empty where
// the build has none).
struct KernelVariants {
  std::span<const uint32_t> plain, texel, plain_half, texel_half;
};

// The pipeline `<name>[_texel][_half]` of one of them.
const rt::Pipeline& variant(rt::Context& ctx, bool texel, bool half, const std::string& name,
                            const KernelVariants& spirv, uint32_t bindings, uint32_t push_bytes,
                            uint32_t workgroup, std::vector<uint32_t> constants,
                            uint32_t texel_mask) {
  const std::span<const uint32_t> code =
      half ? (texel ? spirv.texel_half : spirv.plain_half) : (texel ? spirv.texel : spirv.plain);
  if (code.empty())
    fail(ErrorCode::kInternal, name + ": no " + (texel ? "texel-load" : "storage-load") + " " +
                                   (half ? "16-bit" : "32-bit") + " variant");
  std::string key = name;
  if (texel) key += "_texel";
  if (half) key += "_half";
  return ctx.pipelines().get({key,
                              code,
                              bindings,
                              push_bytes,
                              {workgroup, 1, 1},
                              std::move(constants),
                              texel ? texel_mask : 0u});
}

// A kernel with a texel-load variant only (fp32 outputs).
const rt::Pipeline& variant(rt::Context& ctx, bool texel, const std::string& name,
                            std::span<const uint32_t> plain, std::span<const uint32_t> texel_spirv,
                            uint32_t bindings, uint32_t push_bytes, uint32_t workgroup,
                            std::vector<uint32_t> constants, uint32_t texel_mask) {
  return variant(ctx, texel, false, name, {plain, texel_spirv, {}, {}}, bindings, push_bytes,
                 workgroup, std::move(constants), texel_mask);
}

// Weight vec4s each lane loads for an exchange of `count` of them (shuffles_weights).
uint32_t weights_per_lane(const rt::DeviceInfo& device, uint32_t count) {
  return std::max(1u, (count + device.subgroup_size - 1) / device.subgroup_size);
}

// Whether `values` floats fit one of the device's texel buffers.
bool fits_texels(const rt::Context& ctx, uint64_t values) {
  return values <= ctx.info().max_texel_buffer_elements;
}

void check(bool ok, const std::string& message) {
  if (!ok) fail(ErrorCode::kInvalidArgument, message);
}

// A tensor as a kernel input: through a texel view of its precision, or, fp32 only, as a
// storage buffer (the kernels declare their storage inputs as fp32).
rt::BufferArg read_arg(const DeviceTensor& t, bool texel) {
  check(texel || !t.half, "a 16-bit tensor is read through texel views only");
  return texel ? rt::texels(t.buffer, t.half) : rt::in(t.buffer);
}

// The dispatches of one op as one scope of a profiled recording, with the floating-point
// operations it does (rt::Sequence::begin_op): the benchmark's GFLOP/s per kind of op.
class OpScope {
 public:
  OpScope(rt::Sequence& seq, const std::string& name, double flops) : seq_(seq) {
    seq_.begin_op(name, flops);
  }
  ~OpScope() { seq_.end_op(); }
  OpScope(const OpScope&) = delete;
  OpScope& operator=(const OpScope&) = delete;

 private:
  rt::Sequence& seq_;
};

// "conv 3x3 s2 direct" and the like; flops of the direct algorithm whatever runs it.
std::string conv_op_name(const DeviceConv& conv, const char* suffix = "") {
  std::string name = "conv " + std::to_string(conv.kh) + "x" + std::to_string(conv.kw);
  if (conv.stride != 1) name += " s" + std::to_string(conv.stride);
  name += conv.tiling.algorithm == ConvAlgorithm::kWinograd ? " winograd" : " direct";
  return name + suffix;
}
double conv_flops(const DeviceConv& conv, int n, int oh, int ow) {
  return 2.0 * n * oh * ow * conv.out_c * conv.in_c * conv.kh * conv.kw;
}

}  // namespace

DeviceTensor make_tensor(rt::Context& ctx, int n, int c, int h, int w, const std::string& name,
                         rt::MemoryKind kind, bool half) {
  check(n > 0 && c > 0 && h > 0 && w > 0, "tensor '" + name + "' has an empty shape");
  if (half && !ctx.info().storage_16bit)
    fail(ErrorCode::kUnsupported, "tensor '" + name + "' is fp16, but " + ctx.info().name +
                                      " has no 16-bit storage (storageBuffer16BitAccess)");
  DeviceTensor t;
  t.n = n;
  t.c = c;
  t.h = h;
  t.w = w;
  t.half = half;
  t.buffer = ctx.allocator().create(t.elements() * t.element_bytes(), kind, name);
  return t;
}

int conv_out_size(int in, int k, int stride, int pad) {
  return (in + 2 * pad - k) / stride + 1;
}

bool winograd_kernel(int kh, int kw, int stride) {
  return (stride == 1 && ((kh == 3 && kw == 3) || (kh == 1 && kw == 5) || (kh == 5 && kw == 1))) ||
         (stride == 2 && kh == 3 && kw == 3);
}

bool shuffles_weights(const rt::DeviceInfo& device, const ConvTiling& t) {
  return t.algorithm == ConvAlgorithm::kWinograd && t.shuffle_weights && t.texel_loads &&
         device.is_cpu && device.subgroup_shuffle && device.subgroup_size > 0 &&
         t.gemm_workgroup % device.subgroup_size == 0;
}

CorrTiling default_corr_tiling(const rt::DeviceInfo& device) {
  // On lavapipe (a Zen 5 host, vkflow_micro_bench): RAFT-small's level 0 at 440x1024 took
  // 160 ms with 40 x 8 shuffled (145 once its rows were stored as vec4s), 205 unshuffled, 270
  // with 8 x 8; RAFT-large's 261 against 500.
  // 8 x 8 in workgroups of 16 keeps a GPU's registers.
  if (device.is_cpu && device.subgroup_shuffle) return {40, 8, 16, true};
  return {8, 8, 16, false};
}

bool shuffles_rows(const rt::DeviceInfo& device, const CorrTiling& t) {
  return t.shuffle_rows && device.is_cpu && device.subgroup_shuffle && device.subgroup_size > 0 &&
         t.workgroup % device.subgroup_size == 0;
}

ConvTiling default_conv_tiling(const rt::DeviceInfo& device, int kh, int kw, int stride, int in_c,
                               int out_c) {
  ConvTiling t;
  // Winograd F(4,3) against the direct kernel on lavapipe (vkflow_micro_bench, RAFT's 3x3
  // shapes), when the direct kernel read its rows sample by sample: 1.4-3.6x faster from 32
  // channels in and out on, 2x slower at 8 or at 2 outputs (the transforms cost more than the
  // multiplies they save); at stride 2 (over the input's four phases) 1.7-2.1x faster. With
  // rows through vec4 texels the direct kernel runs at 64-83 % of the FMA peak there, and on
  // CPU devices Winograd now wins from 80 channels in and out on only (64->64 at 220x512:
  // direct 102 ms against 118; 64->32 at 55x128: 3.0 against 5.1; 128->64 even; 128->80 and
  // 96->96 10 % faster through Winograd), and not at stride 2 (RAFT-large's 64->96 and 96->128:
  // direct 59 and 28 ms against 103 and 45). So on CPU devices the threshold sits just above
  // 64 channels, the largest RAFT count where direct measured faster; GPUs keep the first rule.
  const int winograd_from = device.is_cpu ? 65 : 32;
  if (winograd_kernel(kh, kw, stride) && std::min(in_c, out_c) >= winograd_from &&
      !(device.is_cpu && stride == 2))
    t.algorithm = ConvAlgorithm::kWinograd;
  // Output pixels per invocation (vkflow_micro_bench on lavapipe): 16 beat 8 by 20-25 % at
  // stride 1; on CPU devices 32 for convs with fewer outputs than a block (the flow heads, 1.2x
  // faster), whose loads outweigh their multiplies. 16 at stride 2 ran RAFT-large's 3x3 64->96
  // and 96->128 convs 1.3x faster, but the larger kernels added 0.4 s of LLVM compilation to a
  // cold first run (lavapipe compiles each variant at its first dispatch).
  t.pixels = stride == 1 ? (device.is_cpu && out_c < 4 ? 32 : 16) : 8;
  // Several blocks of 4 output channels per invocation share its input loads, which cost a CPU
  // driver more than the multiplies (vkflow_micro_bench on lavapipe, ms before -> after): the
  // 7x7 stride-2 stems 43.4 -> 31.0 (3->32) and 87.5 -> 62.7 (3->64) with 4 blocks, the 1x1
  // 324->256 conv 38.9 -> 23.8 with 4, the small 3x3 convs 8->8, 16->16, 24->24 by 20-30 %
  // with 2 (more was slower there); RAFT-small's frame at 1024x440 2 438 -> 2 095 ms with the
  // correlation's tiling. A cold first run of the example pair took 4.9 -> 6.5 s (larger
  // kernels to compile). GPUs keep one block: 4 x 16 vec4 accumulators would spill.
  const int blocks = (out_c + 3) / 4;
  const int wanted = kh * kw == 9 ? 2 : 4;
  t.oc_vecs = device.is_cpu ? uint32_t(std::min(blocks, wanted)) : 1u;
  // Winograd's products on lavapipe (a Zen 5 host, RAFT-small at 1024x440, vkflow_raft_bench
  // --profile): 4 x 4 per invocation 569 ms per frame, 8 x 4 511, 8 x 8 466 (the motion
  // encoder's 80 outputs then pad to 96); vkflow_micro_bench sweeps more shapes.
  if (device.is_cpu) t.gemm_tiles = t.gemm_oc_vecs = 8;
  // Lanes over output channels (oc_lanes) are not chosen by default. On lavapipe they made
  // single 1x1 convs 10-15 % faster in vkflow_micro_bench, but whole frames no faster (RAFT-small
  // at 1024x440: encoders 10 % slower, iterations 3 % faster; RAFT-large unchanged), and each
  // of their workgroup widths is one more pipeline: 6 for RAFT-small, 1.2 s of a cold first run.
  return t;
}

namespace {

// Winograd's filter transform G along one axis: F(4,3) (6x3), F(4,5) (8x5) or, for a kernel
// of size 1, the identity (1x1). Rows are patch positions, columns kernel taps.
std::vector<std::vector<double>> winograd_filter_transform(int k) {
  if (k == 1) return {{1.0}};
  if (k == 3)
    return {{1.0 / 4, 0, 0},
            {-1.0 / 6, -1.0 / 6, -1.0 / 6},
            {-1.0 / 6, 1.0 / 6, -1.0 / 6},
            {1.0 / 24, 1.0 / 12, 1.0 / 6},
            {1.0 / 24, -1.0 / 12, 1.0 / 6},
            {0, 0, 1}};
  // k == 5, points 0, 1, -1, 2, -2, 1/2, -1/2, infinity: row j is p^i / prod_{l != j}(p - p_l).
  const double points[7] = {0, 1, -1, 2, -2, 0.5, -0.5};
  std::vector<std::vector<double>> g(8, std::vector<double>(5, 0.0));
  for (int j = 0; j < 7; ++j) {
    double f = 1.0;
    for (int l = 0; l < 7; ++l)
      if (l != j) f *= points[j] - points[l];
    for (int i = 0; i < 5; ++i) g[j][i] = std::pow(points[j], i) / f;
  }
  g[7][4] = 1.0;
  return g;
}

// U[a][c][o] = (G_y g G_xᵀ)[a] for the kh x kw kernels g, in double, zero past in_c and out_c.
std::vector<float> winograd_weights(const std::vector<float>& weight, int out_c, int in_c, int kh,
                                    int kw, int padded_in, int padded_out) {
  const auto gy = winograd_filter_transform(kh), gx = winograd_filter_transform(kw);
  const size_t ay = gy.size(), ax = gx.size();
  std::vector<float> u(ay * ax * padded_in * padded_out, 0.f);
  std::vector<double> rows(ay * size_t(kw));  // G_y g
  for (int oc = 0; oc < out_c; ++oc)
    for (int ic = 0; ic < in_c; ++ic) {
      const float* g = &weight[(size_t(oc) * in_c + ic) * kh * kw];
      for (size_t i = 0; i < ay; ++i)
        for (int x = 0; x < kw; ++x) {
          double v = 0;
          for (int y = 0; y < kh; ++y) v += gy[i][y] * g[y * kw + x];
          rows[i * kw + x] = v;
        }
      for (size_t i = 0; i < ay; ++i)
        for (size_t j = 0; j < ax; ++j) {
          double v = 0;
          for (int x = 0; x < kw; ++x) v += rows[i * kw + x] * gx[j][x];
          u[((i * ax + j) * padded_in + ic) * padded_out + oc] = static_cast<float>(v);
        }
    }
  return u;
}

// A 3x3 stride-2 kernel padded by 1 as a 3x3 stride-1 kernel over the space-to-depth map
// (channel 4c + 2 * row parity + column parity holds input channel c's phase), padded by 1:
// tap offset d = ky - 1 reads phase d mod 2 at offset floor(d / 2). Offset +1 taps stay zero.
std::vector<float> polyphase_weights(const std::vector<float>& weight, int out_c, int in_c) {
  std::vector<float> out(size_t(out_c) * 4 * in_c * 9, 0.f);
  auto phase = [](int k) { return k == 1 ? 0 : 1; };  // parity of k - 1
  auto tap = [](int k) { return k == 0 ? 0 : 1; };    // floor((k - 1) / 2) + 1
  for (int oc = 0; oc < out_c; ++oc)
    for (int c = 0; c < in_c; ++c)
      for (int ky = 0; ky < 3; ++ky)
        for (int kx = 0; kx < 3; ++kx) {
          const int channel = 4 * c + 2 * phase(ky) + phase(kx);
          out[((size_t(oc) * 4 * in_c + channel) * 3 + tap(ky)) * 3 + tap(kx)] =
              weight[((size_t(oc) * in_c + c) * 3 + ky) * 3 + kx];
        }
  return out;
}

}  // namespace

DeviceConv make_conv(rt::Context& ctx, const std::vector<float>& weight,
                     const std::vector<float>& bias, int out_c, int in_c, int kh, int kw,
                     int stride, int pad_y, int pad_x, Activation activation,
                     const std::string& name, const ConvTiling* tiling) {
  check(out_c > 0 && in_c > 0 && kh > 0 && kw > 0 && stride > 0, name + ": empty conv shape");
  check(weight.size() == size_t(out_c) * in_c * kh * kw,
        name + ": weight has " + std::to_string(weight.size()) + " values, expected " +
            std::to_string(size_t(out_c) * in_c * kh * kw));
  check(bias.empty() || bias.size() == size_t(out_c), name + ": bias size mismatch");
  DeviceConv conv;
  conv.out_c = out_c;
  conv.in_c = in_c;
  conv.kh = kh;
  conv.kw = kw;
  conv.stride = stride;
  conv.pad_y = pad_y;
  conv.pad_x = pad_x;
  conv.activation = activation;
  conv.tiling = tiling ? *tiling : default_conv_tiling(ctx.info(), kh, kw, stride, in_c, out_c);

  // Stride 2 through Winograd rearranges the kernel for a padding of one (RAFT's).
  const bool polyphase = stride == 2 && pad_y == 1 && pad_x == 1;
  if (!tiling && stride == 2 && !polyphase) conv.tiling.algorithm = ConvAlgorithm::kDirect;
  check(
      conv.tiling.algorithm == ConvAlgorithm::kDirect ||
          (winograd_kernel(kh, kw, stride) && (stride == 1 || polyphase)),
      name + ": Winograd needs a 3x3, 1x5 or 5x1 stride-1 conv, or a 3x3 stride-2 one padded by 1");
  std::vector<float> packed_bias;
  auto pack_bias = [&](int blocks) {
    packed_bias.assign(size_t(blocks) * 4, 0.f);
    for (int oc = 0; oc < out_c && !bias.empty(); ++oc) packed_bias[oc] = bias[oc];
  };
  if (conv.tiling.algorithm == ConvAlgorithm::kWinograd) {
    // At stride 2, one block per input channel: its four phases.
    conv.input_blocks = polyphase ? in_c : (in_c + 3) / 4;
    const int per_group = static_cast<int>(conv.tiling.gemm_oc_vecs);
    conv.weight_blocks = ((out_c + 3) / 4 + per_group - 1) / per_group * per_group;
    conv.weights = rt::upload_floats(
        ctx,
        polyphase ? winograd_weights(polyphase_weights(weight, out_c, in_c), out_c, 4 * in_c, 3, 3,
                                     conv.input_blocks * 4, conv.weight_blocks * 4)
                  : winograd_weights(weight, out_c, in_c, kh, kw, conv.input_blocks * 4,
                                     conv.weight_blocks * 4),
        name + ".weight");
    pack_bias(conv.weight_blocks);
    conv.bias = rt::upload_floats(ctx, packed_bias, name + ".bias");
    return conv;
  }
  if (conv.tiling.oc_lanes) {
    conv.tiling.oc_vecs = 1;
    conv.tiling.texel_loads = true;
  }
  // Blocks of 4 output channels, padded to what one dispatch covers (zeros past out_c).
  const int per_group =
      static_cast<int>(conv.tiling.oc_lanes ? conv.tiling.workgroup : conv.tiling.oc_vecs);
  const int blocks = ((out_c + 3) / 4 + per_group - 1) / per_group * per_group;
  conv.weight_blocks = blocks;
  std::vector<float> packed(size_t(blocks) * in_c * kh * kw * 4, 0.f);
  for (int oc = 0; oc < out_c; ++oc)
    for (int ic = 0; ic < in_c; ++ic)
      for (int ky = 0; ky < kh; ++ky)
        for (int kx = 0; kx < kw; ++kx) {
          const size_t src = ((size_t(oc) * in_c + ic) * kh + ky) * kw + kx;
          const size_t tap = (size_t(ic) * kh + ky) * kw + kx;
          // Pixel lanes: [block][ic][ky][kx]; channel lanes: [ic][ky][kx][block].
          const size_t vec =
              conv.tiling.oc_lanes ? tap * blocks + oc / 4 : size_t(oc / 4) * in_c * kh * kw + tap;
          packed[vec * 4 + oc % 4] = weight[src];
        }
  pack_bias(blocks);
  conv.weights = rt::upload_floats(ctx, packed, name + ".weight");
  conv.bias = rt::upload_floats(ctx, packed_bias, name + ".bias");
  return conv;
}

namespace {

// Whether a conv reads through texel buffers: where its tiling asks for it and the weights
// (vec4 texels) and every input fit the device's texel limit.
bool conv_texel_loads(const rt::Context& ctx, const DeviceConv& conv,
                      std::initializer_list<ChannelSlice> inputs) {
  bool texel = conv.tiling.texel_loads && fits_texels(ctx, conv.weights.size() / 16);
  for (const auto& s : inputs) texel = texel && fits_texels(ctx, s.tensor->elements());
  return texel;
}

// How a Winograd conv covers its output: tiles of 4 along each axis whose kernel is longer
// than 1 (shaders/winograd.comp) and the patch positions of one tile.
struct WinogradGeometry {
  uint32_t positions = 0, tiles_x = 0, tiles_per_image = 0;
  uint64_t tiles = 0;
};

WinogradGeometry winograd_geometry(int kh, int kw, int n, int out_h, int out_w) {
  const uint32_t tile_y = kh == 1 ? 1 : 4, tile_x = kw == 1 ? 1 : 4;
  WinogradGeometry g;
  g.positions = (tile_y + u32(kh) - 1) * (tile_x + u32(kw) - 1);
  g.tiles_x = (u32(out_w) + tile_x - 1) / tile_x;
  g.tiles_per_image = g.tiles_x * ((u32(out_h) + tile_y - 1) / tile_y);
  g.tiles = uint64_t(g.tiles_per_image) * u32(n);
  return g;
}

// The transforms are compiled per kernel shape (shaders/CMakeLists.txt): 3x3, 1x5, 5x1.
int winograd_shape(int kh) {
  return kh == 3 ? 0 : kh == 1 ? 1 : 2;
}

// Tiles [tile_offset, tile_offset + count) of the map, held in V as `count` tiles per block,
// v_blocks blocks per patch position.
struct WinogradSpan {
  const rt::Buffer* v = nullptr;
  uint32_t v_offset = 0, v_blocks = 0, tile_offset = 0, count = 0;
};

// Records the input transform of the concatenated `inputs` (c4 blocks) into V's blocks from
// span.v_offset on; with `product`, of the elementwise product of the two inputs.
void winograd_input_stage(rt::Context& ctx, rt::Sequence& seq, int kh, int stride, int pad_y,
                          int pad_x, const WinogradGeometry& g,
                          std::initializer_list<ChannelSlice> inputs, uint32_t c4, bool texel,
                          const WinogradSpan& span, bool product = false) {
  const DeviceTensor& first = *inputs.begin()->tensor;
  struct {
    uint32_t in_h, in_w;
    int32_t pad_y, pad_x;
    uint32_t tiles_x, tiles_per_image, tile_offset, chunk;
    uint32_t c[3], off[3], tot[3];
    uint32_t c4, v_offset, v_blocks;
  } push{};
  push.in_h = u32(first.h);
  push.in_w = u32(first.w);
  push.pad_y = pad_y;
  push.pad_x = pad_x;
  push.tiles_x = g.tiles_x;
  push.tiles_per_image = g.tiles_per_image;
  push.tile_offset = span.tile_offset;
  push.chunk = span.count;
  push.c4 = c4;
  push.v_offset = span.v_offset;
  push.v_blocks = span.v_blocks;
  std::array<rt::BufferArg, 4> args;
  size_t i = 0;
  for (const auto& s : inputs) {
    push.c[i] = u32(s.channels());
    push.off[i] = u32(s.offset);
    push.tot[i] = u32(s.tensor->c);
    args[i++] = read_arg(*s.tensor, texel);
  }
  for (; i < 3; ++i) args[i] = read_arg(first, texel);  // unused bindings (count 0)
  args[3] = rt::out(*span.v);
  if (product) push.c[1] = 0;  // the second factor adds no channels
  using Spirv = std::span<const uint32_t> (*)();
  static constexpr Spirv kInput[4][2] = {
      {shaders::spirv_winograd_input_3x3, shaders::spirv_winograd_input_3x3_texel},
      {shaders::spirv_winograd_input_1x5, shaders::spirv_winograd_input_1x5_texel},
      {shaders::spirv_winograd_input_5x1, shaders::spirv_winograd_input_5x1_texel},
      {shaders::spirv_winograd_input_3x3_s2, shaders::spirv_winograd_input_3x3_s2_texel}};
  static constexpr const char* kInputName[4] = {"winograd_input_3x3", "winograd_input_1x5",
                                                "winograd_input_5x1", "winograd_input_3x3_s2"};
  const int shape = stride == 2 ? 3 : winograd_shape(kh);
  const auto& stage = variant(ctx, texel, kInputName[shape], kInput[shape][0](), kInput[shape][1](),
                              4, sizeof push, kWorkgroup, {product ? 1u : 0u}, 0b0111u);
  seq.dispatch(stage, args, rt::Sequence::bytes_of(push),
               {groups_for(span.count, kWorkgroup), c4, 1});
}

// Records the products with the conv's transformed weights (reading V's blocks from
// span.v_offset on) and the output transform with bias and activation into `output`.
void winograd_product_stages(rt::Context& ctx, rt::Sequence& seq, const DeviceConv& conv,
                             const WinogradGeometry& g, bool texel, const WinogradSpan& span,
                             const rt::Buffer& products, const ChannelSlice& output,
                             const ChannelSlice* gru_gate = nullptr,
                             const DeviceTensor* residual = nullptr) {
  const DeviceTensor& out = *output.tensor;
  const uint32_t c4 = u32(conv.input_blocks), o4 = u32(conv.weight_blocks);
  const ConvTiling& t = conv.tiling;
  auto vec4_arg = [&](const rt::Buffer& b) { return texel ? rt::texels4(b) : rt::in(b); };
  struct {
    uint32_t c4, o4, chunk, v_offset, v_blocks;
  } gemm_push{c4, o4, span.count, span.v_offset, span.v_blocks};
  struct {
    uint32_t out_h, out_w;
    uint32_t tiles_x, tiles_per_image, tile_offset, chunk;
    uint32_t out_c, out_c_offset, out_c_total;
    uint32_t o4;
    uint32_t activation;
    uint32_t z_c_offset, z_c_total;
  } out_push{u32(out.h),
             u32(out.w),
             g.tiles_x,
             g.tiles_per_image,
             span.tile_offset,
             span.count,
             u32(conv.out_c),
             u32(output.offset),
             u32(out.c),
             o4,
             static_cast<uint32_t>(conv.activation),
             gru_gate ? u32(gru_gate->offset) : 0u,
             gru_gate ? u32(gru_gate->tensor->c) : 0u};
  const KernelVariants kOutput[3] = {
      {shaders::spirv_winograd_output_3x3(), shaders::spirv_winograd_output_3x3_texel(),
       shaders::spirv_winograd_output_3x3_half(), shaders::spirv_winograd_output_3x3_texel_half()},
      {shaders::spirv_winograd_output_1x5(), shaders::spirv_winograd_output_1x5_texel(),
       shaders::spirv_winograd_output_1x5_half(), shaders::spirv_winograd_output_1x5_texel_half()},
      {shaders::spirv_winograd_output_5x1(), shaders::spirv_winograd_output_5x1_texel(),
       shaders::spirv_winograd_output_5x1_half(), shaders::spirv_winograd_output_5x1_texel_half()}};
  static constexpr const char* kOutputName[3] = {"winograd_output_3x3", "winograd_output_1x5",
                                                 "winograd_output_5x1"};
  const int shape = winograd_shape(conv.kh);
  const bool shuffle = texel && shuffles_weights(ctx.info(), t);
  std::vector<uint32_t> gemm_constants{t.gemm_tiles, t.gemm_oc_vecs};
  if (shuffle) gemm_constants.push_back(weights_per_lane(ctx.info(), 4 * t.gemm_oc_vecs));
  const auto& gemm = variant(
      ctx, texel, shuffle ? "winograd_gemm_shuffle" : "winograd_gemm",
      shuffle ? std::span<const uint32_t>{} : shaders::spirv_winograd_gemm(),
      shuffle ? shaders::spirv_winograd_gemm_texel_shuffle() : shaders::spirv_winograd_gemm_texel(),
      3, sizeof gemm_push, t.gemm_workgroup, std::move(gemm_constants), 0b011u);
  const auto& output_stage =
      variant(ctx, texel, out.half, kOutputName[shape], kOutput[shape], 5, sizeof out_push,
              kWorkgroup, {gru_gate ? 1u : 0u, residual ? 1u : 0u}, 0b11001u);
  seq.dispatch(
      gemm, {vec4_arg(*span.v), vec4_arg(conv.weights), rt::out(products)},
      rt::Sequence::bytes_of(gemm_push),
      {groups_for(span.count, t.gemm_workgroup * t.gemm_tiles), o4 / t.gemm_oc_vecs, g.positions});
  // Binding 3: z, the residual, or (unread) the output; binding 4: h, or unread.
  const DeviceTensor& gate = gru_gate ? *gru_gate->tensor : residual ? *residual : out;
  seq.dispatch(output_stage,
               {vec4_arg(products), rt::in(conv.bias), rt::out(out.buffer), read_arg(gate, texel),
                read_arg(out, texel)},
               rt::Sequence::bytes_of(out_push),
               {groups_for(span.count, kWorkgroup), u32((conv.out_c + 3) / 4), 1});
}

// Records a checked conv as Winograd (shaders/winograd.comp): per chunk of output tiles, the
// input transform, the products at every patch position and the output transform.
void winograd_conv(rt::Context& ctx, rt::Sequence& seq, const DeviceConv& conv,
                   std::initializer_list<ChannelSlice> inputs, const ChannelSlice& output,
                   const DeviceTensor* residual) {
  constexpr uint64_t kVec4 = 16;
  const DeviceTensor& out = *output.tensor;
  const WinogradGeometry g = winograd_geometry(conv.kh, conv.kw, out.n, out.h, out.w);
  const uint32_t c4 = u32(conv.input_blocks), o4 = u32(conv.weight_blocks);

  const rt::DeviceInfo& info = ctx.info();
  const bool texel = conv_texel_loads(ctx, conv, inputs);
  uint64_t limit = std::min<uint64_t>(conv.tiling.scratch_bytes, info.max_storage_buffer_range);
  if (texel) limit = std::min(limit, info.max_texel_buffer_elements * kVec4);
  const uint64_t tile_bytes = g.positions * std::max(c4, o4) * kVec4;
  if (tile_bytes > limit)
    fail(ErrorCode::kTooLarge, "conv2d: Winograd needs " + std::to_string(tile_bytes) +
                                   " bytes per tile, more than a scratch buffer may hold");
  const uint32_t chunk = u32(std::min<uint64_t>(g.tiles, limit / tile_bytes));
  const rt::Buffer& transformed = seq.scratch(0, g.positions * c4 * chunk * kVec4);
  const rt::Buffer& products = seq.scratch(1, g.positions * o4 * chunk * kVec4);
  for (uint64_t offset = 0; offset < g.tiles; offset += chunk) {
    const uint32_t count = u32(std::min<uint64_t>(chunk, g.tiles - offset));
    const WinogradSpan span{&transformed, 0, c4, u32(offset), count};
    winograd_input_stage(ctx, seq, conv.kh, conv.stride, conv.pad_y, conv.pad_x, g, inputs, c4,
                         texel, span);
    winograd_product_stages(ctx, seq, conv, g, texel, span, products, output, nullptr, residual);
  }
}

}  // namespace

uint64_t winograd_input_bytes(const rt::Context& ctx, const DeviceConv& conv, int n, int h, int w,
                              int blocks) {
  constexpr uint64_t kVec4 = 16;
  if (conv.tiling.algorithm != ConvAlgorithm::kWinograd || conv.stride != 1) return 0;
  const WinogradGeometry g = winograd_geometry(conv.kh, conv.kw, n, h, w);
  const uint64_t v_bytes = g.positions * uint64_t(blocks) * g.tiles * kVec4;
  const uint64_t products = g.positions * uint64_t(conv.weight_blocks) * g.tiles * kVec4;
  const rt::DeviceInfo& info = ctx.info();
  if (v_bytes > info.max_storage_buffer_range ||
      products > std::min<uint64_t>(conv.tiling.scratch_bytes, info.max_storage_buffer_range))
    return 0;
  return v_bytes;
}

namespace {

// The transform into V's blocks from block_offset on of `channels` channels of `inputs` (all
// on V's map): their concatenation, or with `product` the product of the two.
void kept_transform(rt::Context& ctx, rt::Sequence& seq, const WinogradInput& v, int block_offset,
                    std::initializer_list<ChannelSlice> inputs, int channels, bool product,
                    const std::string& what) {
  bool texel = v.texel_loads && fits_texels(ctx, v.v->size() / 16);
  for (const auto& s : inputs) {
    check(s.tensor->n == v.n && s.tensor->h == v.h && s.tensor->w == v.w,
          what + ": an input is not on V's map");
    texel = texel && fits_texels(ctx, s.tensor->elements());
  }
  const uint32_t c4 = u32((channels + 3) / 4);
  check(block_offset >= 0 && block_offset + int(c4) <= v.blocks, what + ": blocks past V's");
  const WinogradGeometry g = winograd_geometry(v.kh, v.kw, v.n, v.h, v.w);
  const OpScope op(seq, "winograd input transform, kept", 0);
  winograd_input_stage(ctx, seq, v.kh, 1, v.pad_y, v.pad_x, g, inputs, c4, texel,
                       {v.v, u32(block_offset), u32(v.blocks), 0, u32(g.tiles)}, product);
}

}  // namespace

void winograd_transform(rt::Context& ctx, rt::Sequence& seq, const WinogradInput& v,
                        int block_offset, std::initializer_list<ChannelSlice> inputs) {
  check(inputs.size() >= 1 && inputs.size() <= 3, "winograd_transform takes 1 to 3 input slices");
  int channels = 0;
  for (const auto& s : inputs) channels += s.channels();
  kept_transform(ctx, seq, v, block_offset, inputs, channels, false, "winograd_transform");
}

void winograd_transform_product(rt::Context& ctx, rt::Sequence& seq, const WinogradInput& v,
                                int block_offset, const ChannelSlice& a, const ChannelSlice& b) {
  check(a.channels() == b.channels(), "winograd_transform_product: the factors differ in channels");
  kept_transform(ctx, seq, v, block_offset, {a, b}, a.channels(), true,
                 "winograd_transform_product");
}

void winograd_conv_from(rt::Context& ctx, rt::Sequence& seq, const DeviceConv& conv,
                        const WinogradInput& v, int block_offset, const ChannelSlice& output,
                        const ChannelSlice* gru_gate) {
  check(conv.tiling.algorithm == ConvAlgorithm::kWinograd && conv.stride == 1 && conv.kh == v.kh &&
            conv.kw == v.kw,
        "winograd_conv_from: the conv is not a Winograd conv of V's kernel");
  check(block_offset >= 0 && block_offset + conv.input_blocks <= v.blocks,
        "winograd_conv_from: blocks past V's");
  const DeviceTensor& out = *output.tensor;
  check(out.n == v.n && out.h == v.h && out.w == v.w && output.offset >= 0 &&
            output.offset + conv.out_c <= out.c,
        "winograd_conv_from: the output is not on V's map");
  const WinogradGeometry g = winograd_geometry(v.kh, v.kw, v.n, v.h, v.w);
  // Its input transform is kept_transform's, recorded apart (shared with another conv).
  const OpScope op(seq, conv_op_name(conv, ", kept input"), conv_flops(conv, out.n, out.h, out.w));
  const uint64_t product_bytes = uint64_t(g.positions) * u32(conv.weight_blocks) * g.tiles * 16;
  const bool texel = v.texel_loads && fits_texels(ctx, v.v->size() / 16) &&
                     fits_texels(ctx, conv.weights.size() / 16) &&
                     fits_texels(ctx, product_bytes / 16);
  const rt::Buffer& products = seq.scratch(1, product_bytes);
  if (gru_gate)
    check(!out.half && !gru_gate->tensor->half && gru_gate->tensor->n == out.n &&
              gru_gate->tensor->h == out.h && gru_gate->tensor->w == out.w &&
              gru_gate->offset >= 0 && gru_gate->offset + conv.out_c <= gru_gate->tensor->c &&
              gru_gate->channels() == conv.out_c,
          "winograd_conv_from: the GRU gate is not an fp32 slice of the output's shape");
  winograd_product_stages(ctx, seq, conv, g, texel,
                          {v.v, u32(block_offset), u32(v.blocks), 0, u32(g.tiles)}, products,
                          output, gru_gate);
}

void conv2d(rt::Context& ctx, rt::Sequence& seq, const DeviceConv& conv,
            std::initializer_list<ChannelSlice> inputs, const ChannelSlice& output,
            const DeviceTensor* residual) {
  check(inputs.size() >= 1 && inputs.size() <= 3, "conv2d takes 1 to 3 input slices");
  const DeviceTensor& first = *inputs.begin()->tensor;
  int in_c = 0;
  for (const auto& s : inputs) {
    check(s.tensor->n == first.n && s.tensor->h == first.h && s.tensor->w == first.w,
          "conv2d inputs differ in n, h or w");
    check(s.offset >= 0 && s.offset + s.channels() <= s.tensor->c,
          "conv2d input slice out of range");
    in_c += s.channels();
  }
  check(in_c == conv.in_c, "conv2d: inputs have " + std::to_string(in_c) +
                               " channels, the conv expects " + std::to_string(conv.in_c));
  const int oh = conv_out_size(first.h, conv.kh, conv.stride, conv.pad_y);
  const int ow = conv_out_size(first.w, conv.kw, conv.stride, conv.pad_x);
  const DeviceTensor& out = *output.tensor;
  check(out.n == first.n && out.h == oh && out.w == ow,
        "conv2d output is " + std::to_string(out.h) + "x" + std::to_string(out.w) + ", expected " +
            std::to_string(oh) + "x" + std::to_string(ow));
  check(output.offset >= 0 && output.offset + conv.out_c <= out.c,
        "conv2d output slice out of range");
  if (residual)
    check(residual->n == out.n && residual->c == out.c && residual->h == out.h &&
              residual->w == out.w && residual->half == out.half && output.offset == 0 &&
              conv.out_c == out.c,
          "conv2d: the residual must match the whole output's shape and precision");
  const OpScope op(seq, conv_op_name(conv), conv_flops(conv, first.n, oh, ow));
  if (conv.tiling.algorithm == ConvAlgorithm::kWinograd) {
    winograd_conv(ctx, seq, conv, inputs, output, residual);
    return;
  }

  struct {
    uint32_t in_h, in_w, out_h, out_w;
    int32_t pad_y, pad_x;
    uint32_t out_c, out_c_offset, out_c_total;
    uint32_t c[3], off[3], tot[3];
    uint32_t oc_groups;
    uint32_t relu;
  } push{};
  push.in_h = u32(first.h);
  push.in_w = u32(first.w);
  push.out_h = u32(oh);
  push.out_w = u32(ow);
  push.pad_y = conv.pad_y;
  push.pad_x = conv.pad_x;
  push.out_c = u32(conv.out_c);
  push.out_c_offset = u32(output.offset);
  push.out_c_total = u32(out.c);
  const bool texel = conv_texel_loads(ctx, conv, inputs);
  // Four input samples per load where rows are whole vec4 texels (shaders/conv2d.comp,
  // VEC4_ROWS), the loads aligned ROW_LEAD samples before the first tap. Not for 7x7 kernels:
  // on lavapipe the stems ran 15 % faster, but the variants added 1.8 s of LLVM compilation to
  // a cold first run of the example pair (7.7 -> 9.5 s).
  const bool vec4_rows = texel && !conv.tiling.oc_lanes && conv.stride <= 2 &&
                         conv.kh * conv.kw <= 9 && first.w % 4 == 0 && conv.tiling.pixels % 4 == 0;
  const uint32_t row_lead = vec4_rows ? u32((4 - conv.pad_x % 4) % 4) : 0u;
  const auto input_arg = [&](const DeviceTensor& t) {
    return vec4_rows ? rt::texels4(t.buffer, t.half) : read_arg(t, texel);
  };
  const bool vec4_stores = ow % 4 == 0 && conv.tiling.pixels % 4 == 0;
  std::array<rt::BufferArg, 7> args;
  size_t i = 0;
  for (const auto& s : inputs) {
    push.c[i] = u32(s.channels());
    push.off[i] = u32(s.offset);
    push.tot[i] = u32(s.tensor->c);
    args[i] = input_arg(*s.tensor);
    ++i;
  }
  for (; i < 3; ++i) args[i] = input_arg(first);  // unused bindings (count 0)
  push.oc_groups = u32(conv.weight_blocks);
  // No activation and ReLU share the ReLU pipeline, switched by push.relu (shaders/conv2d.comp).
  const bool relu_pipeline =
      conv.activation == Activation::kNone || conv.activation == Activation::kRelu;
  push.relu = conv.activation == Activation::kRelu ? 1u : 0u;
  args[3] = texel ? rt::texels4(conv.weights) : rt::in(conv.weights);
  args[4] = rt::in(conv.bias);
  args[5] = rt::out(out.buffer);
  args[6] = read_arg(residual ? *residual : out, texel);  // unread without a residual

  const bool oc_lanes = conv.tiling.oc_lanes;
  // A conv with fewer than 4 outputs has one block (with lanes over pixels), partly in use.
  const uint32_t oc_used = oc_lanes ? 4u : u32(std::min(conv.out_c, 4));
  if (oc_lanes && !texel)
    fail(ErrorCode::kTooLarge,
         "conv2d: a tensor exceeds the device's texel buffer limit; "
         "build the conv with oc_lanes off");
  // Channel lanes exist with texel loads only.
  const KernelVariants spirv =
      oc_lanes ? KernelVariants{{},
                                shaders::spirv_conv2d_oc_lanes(),
                                {},
                                shaders::spirv_conv2d_oc_lanes_half()}
               : KernelVariants{shaders::spirv_conv2d(), shaders::spirv_conv2d_texel(),
                                shaders::spirv_conv2d_half(), shaders::spirv_conv2d_texel_half()};
  const auto& p =
      variant(ctx, texel, out.half, oc_lanes ? "conv2d_oc_lanes" : "conv2d", spirv, 7, sizeof push,
              conv.tiling.workgroup,
              {u32(conv.kh), u32(conv.kw), u32(conv.stride),
               static_cast<uint32_t>(relu_pipeline ? Activation::kRelu : conv.activation),
               conv.tiling.pixels, conv.tiling.oc_vecs, u32(inputs.size()), vec4_rows ? 1u : 0u,
               residual ? 1u : 0u, vec4_stores ? 1u : 0u, row_lead, oc_used},
              0b1001111u);
  const size_t tiles = size_t(oh) * ((ow + conv.tiling.pixels - 1) / conv.tiling.pixels);
  if (oc_lanes)
    seq.dispatch(p, args, rt::Sequence::bytes_of(push),
                 {u32(tiles), push.oc_groups / conv.tiling.workgroup, u32(first.n)});
  else
    seq.dispatch(p, args, rt::Sequence::bytes_of(push),
                 {groups_for(tiles, conv.tiling.workgroup), push.oc_groups / conv.tiling.oc_vecs,
                  u32(first.n)});
}

void instance_norm(rt::Context& ctx, rt::Sequence& seq, DeviceTensor& x, bool relu, float eps,
                   const DeviceTensor* residual) {
  if (residual)
    check(residual->elements() == x.elements() && residual->half == x.half,
          "instance_norm: the residual must match the tensor's size and precision");
  struct {
    uint32_t plane_size;
    float eps;
    uint32_t residual;
  } push{u32(x.plane()), eps, residual ? 1u : 0u};
  constexpr uint32_t kThreads = 256;  // power of two: the tree reduction relies on it
  // Reads through texel views (bindings 1 and 2) where the tensor fits the device's texel
  // limit. A 16-bit tensor is read through its storage binding where it does not fit one.
  const bool texel = fits_texels(ctx, x.elements());
  // Planes of a multiple of 4 values (RAFT's: a multiple of 16) are read 4 values per load.
  const bool vec4 = texel && x.plane() % 4 == 0;
  const auto& p =
      variant(ctx, texel, x.half, "instance_norm",
              {shaders::spirv_instance_norm(), shaders::spirv_instance_norm_texel(),
               shaders::spirv_instance_norm_half(), shaders::spirv_instance_norm_texel_half()},
              3, sizeof push, kThreads, {relu ? 1u : 0u, vec4 ? 1u : 0u}, 0b110u);
  const rt::Buffer& r = residual ? residual->buffer : x.buffer;  // unread without a residual
  auto view = [&](const rt::Buffer& b) {
    return !texel ? rt::in(b) : vec4 ? rt::texels4(b, x.half) : rt::texels(b, x.half);
  };
  seq.dispatch(p, {rt::inout(x.buffer), view(x.buffer), view(r)}, rt::Sequence::bytes_of(push),
               {u32(x.n * x.c), 1, 1});
}

namespace {

struct PointwisePush {
  uint32_t count, a_offset, b_offset, out_offset, aux_offset, width, plane_size;
};

// a, b: the inputs; out and aux (bindings 2 and 3), the outputs, both of `out`'s precision.
void pointwise(rt::Context& ctx, rt::Sequence& seq, Pointwise op, const DeviceTensor& a,
               const DeviceTensor& b, rt::BufferArg out, rt::BufferArg aux, bool half_out,
               const PointwisePush& push) {
  // The two inputs through texel buffers where they fit the device's texel limit.
  const bool texel = fits_texels(ctx, a.elements()) && fits_texels(ctx, b.elements());
  check(texel || !half_out, "pointwise: 16-bit outputs are written by the texel-input kernel only");
  const auto& p = variant(ctx, texel, half_out, "pointwise",
                          {shaders::spirv_pointwise(),
                           shaders::spirv_pointwise_texel(),
                           {},
                           shaders::spirv_pointwise_texel_half()},
                          4, sizeof push, kWorkgroup, {static_cast<uint32_t>(op)}, 0b11u);
  seq.dispatch(p, {read_arg(a, texel), read_arg(b, texel), out, aux}, rt::Sequence::bytes_of(push),
               flat_groups(push.count, kWorkgroup));
}

void check_span(Span1d s, size_t count, const char* what) {
  check(s.offset + count <= s.tensor->elements(), std::string(what) + ": range out of bounds");
}

void binary(rt::Context& ctx, rt::Sequence& seq, Pointwise op, Span1d a, Span1d b, Span1d out,
            size_t count, bool out_read) {
  check_span(a, count, "pointwise a");
  check_span(b, count, "pointwise b");
  check_span(out, count, "pointwise out");
  PointwisePush push{u32(count), u32(a.offset), u32(b.offset), u32(out.offset), 0, 0, 0};
  const auto& ob = out.tensor->buffer;
  // The shader declares binding 3 (aux) writable; only kUpdateCoords writes it. Bound to an
  // input it would be a write the barrier tracking never sees (one op reading what the last
  // one "wrote" unsynchronised, as the synchronization validation layer reports), so it is
  // the output again: written as far as the tracking and the layer know, never in fact.
  pointwise(ctx, seq, op, *a.tensor, *b.tensor, out_read ? rt::inout(ob) : rt::out(ob), rt::out(ob),
            out.tensor->half, push);
}

}  // namespace

void add_relu(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& a, const DeviceTensor& b,
              DeviceTensor& out) {
  check(a.elements() == b.elements() && a.elements() == out.elements(), "add_relu size mismatch");
  binary(ctx, seq, Pointwise::kAddRelu, {&a, 0}, {&b, 0}, {&out, 0}, a.elements(), false);
}

void multiply(rt::Context& ctx, rt::Sequence& seq, Span1d a, Span1d b, Span1d out, size_t count) {
  binary(ctx, seq, Pointwise::kMul, a, b, out, count, false);
}

void gru_update(rt::Context& ctx, rt::Sequence& seq, Span1d z, Span1d q, Span1d h, size_t count) {
  binary(ctx, seq, Pointwise::kGruUpdate, z, q, h, count, true);
}

void tanh_of(rt::Context& ctx, rt::Sequence& seq, Span1d a, Span1d out, size_t count) {
  binary(ctx, seq, Pointwise::kTanh, a, a, out, count, false);
}

void relu_of(rt::Context& ctx, rt::Sequence& seq, Span1d a, Span1d out, size_t count) {
  binary(ctx, seq, Pointwise::kRelu, a, a, out, count, false);
}

void update_coords(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& delta,
                   DeviceTensor& coords1, const ChannelSlice& flow_out) {
  check(delta.c == 2 && coords1.c == 2 && delta.elements() == coords1.elements(),
        "update_coords: delta and coords must both be 1x2xHxW");
  const DeviceTensor& f = *flow_out.tensor;
  check(f.h == coords1.h && f.w == coords1.w && flow_out.offset + 2 <= f.c,
        "update_coords: flow output slice mismatch");
  PointwisePush push{
      u32(coords1.elements()), 0, 0, 0, u32(size_t(flow_out.offset) * f.plane()), u32(coords1.w),
      u32(coords1.plane())};
  check(!coords1.half && !f.half, "update_coords: coords and flow are fp32");
  pointwise(ctx, seq, Pointwise::kUpdateCoords, delta, delta, rt::inout(coords1.buffer),
            rt::out(f.buffer), false, push);
}

namespace {

// Ranges of whole planes that a binding of at most `limit` bytes holds, every range starting
// at an offset aligned for a storage binding in both the input and the output.
uint64_t planes_per_binding(const rt::DeviceInfo& info, uint64_t in_plane_bytes,
                            uint64_t out_plane_bytes, uint64_t limit) {
  const uint64_t align = std::max<uint64_t>(1, info.min_storage_buffer_offset_alignment);
  uint64_t planes = limit / std::max(in_plane_bytes, out_plane_bytes);
  while (planes > 0 && ((planes * in_plane_bytes) % align || (planes * out_plane_bytes) % align))
    --planes;
  if (planes == 0) fail(ErrorCode::kTooLarge, "a volume plane does not fit a storage binding");
  return planes;
}

uint64_t binding_limit(const rt::Context& ctx, uint64_t max_binding) {
  const uint64_t device = ctx.info().max_storage_buffer_range;
  return max_binding ? std::min(max_binding, device) : device;
}

}  // namespace

void correlation_volume(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& f1,
                        const DeviceTensor& f2, DeviceTensor& corr, bool packed,
                        uint64_t max_binding, const CorrTiling* tiling) {
  check(f1.n == 1 && f2.n == 1 && f1.c == f2.c, "correlation: feature maps must both be 1xCxHxW");
  check(packed || (f1.h == f2.h && f1.w == f2.w),
        "correlation: a pooled second map needs channel blocks");
  const size_t pixels = f1.plane(), q_pixels = f2.plane();
  check(corr.elements() == pixels * q_pixels && corr.h == f2.h && corr.w == f2.w,
        "correlation: volume has the wrong size");
  check(packed || !corr.half, "correlation: a half volume is built from channel blocks only");
  const OpScope op(seq, "correlation volume", 2.0 * double(pixels) * double(q_pixels) * f1.c);
  if (!packed) {
    struct {
      uint32_t channels, pixels;
    } push{u32(f1.c), u32(pixels)};
    constexpr uint32_t kTileP = 4, kTileQ = 8;
    const auto& p = pipeline(ctx, "correlation", shaders::spirv_correlation(), 3, sizeof push,
                             kWorkgroup, {kTileP, kTileQ});
    seq.dispatch(
        p, {rt::in(f1.buffer), rt::in(f2.buffer), rt::out(corr.buffer)},
        rt::Sequence::bytes_of(push),
        {groups_for(groups_for(pixels, kTileQ), kWorkgroup), groups_for(pixels, kTileP), 1});
    return;
  }
  check(f1.c % 4 == 0, "correlation: packed features need whole channel blocks");
  const CorrTiling t = tiling ? *tiling : default_corr_tiling(ctx.info());
  check(t.rows % 4 == 0 && t.rows > 0 && t.columns > 0 && t.workgroup > 0,
        "correlation: rows per invocation must be a positive multiple of 4");
  const bool shuffle = shuffles_rows(ctx.info(), t);
  std::vector<uint32_t> constants{t.rows, t.columns};
  if (shuffle) {
    constants.push_back(weights_per_lane(ctx.info(), t.rows));
    constants.push_back(t.vec4_stores && q_pixels % 4 == 0 && t.columns % 4 == 0);
  }
  const auto& p =
      variant(ctx, true, corr.half, shuffle ? "correlation_packed_shuffle" : "correlation_packed",
              shuffle ? KernelVariants{{},
                                       shaders::spirv_correlation_packed_shuffle(),
                                       {},
                                       shaders::spirv_correlation_packed_shuffle_half()}
                      : KernelVariants{{},
                                       shaders::spirv_correlation_packed(),
                                       {},
                                       shaders::spirv_correlation_packed_half()},
              3, 5 * sizeof(uint32_t), t.workgroup, std::move(constants), 0b011u);
  const uint64_t row_bytes = q_pixels * corr.element_bytes();
  const uint64_t rows =
      planes_per_binding(ctx.info(), row_bytes, row_bytes, binding_limit(ctx, max_binding));
  for (uint64_t begin = 0; begin < pixels; begin += rows) {
    const uint64_t count = std::min<uint64_t>(rows, pixels - begin);
    struct {
      uint32_t channels, pixels, p_begin, p_count, q_pixels;
    } push{u32(f1.c), u32(pixels), u32(begin), u32(count), u32(q_pixels)};
    seq.dispatch(p,
                 {rt::texels4(f1.buffer), rt::texels4(f2.buffer),
                  rt::out_range(corr.buffer, begin * row_bytes, count * row_bytes)},
                 rt::Sequence::bytes_of(push),
                 {groups_for(q_pixels, t.workgroup * t.columns), groups_for(count, t.rows), 1});
  }
}

void avg_pool2x2(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& in, DeviceTensor& out,
                 uint64_t max_binding) {
  check(out.n * out.c == in.n * in.c && out.h == in.h / 2 && out.w == in.w / 2,
        "avg_pool2x2: output shape must be floor(input / 2)");
  check(in.half == out.half, "avg_pool2x2: input and output must have the same precision");
  // The input through a texel buffer where it fits one, else as one storage buffer; the
  // output in ranges of planes where it exceeds a binding.
  const bool texel = fits_texels(ctx, in.elements());
  check(texel || !in.half, "avg_pool2x2: a half input must fit one texel buffer");
  // A row per invocation through vec4 loads (fp32 rows of 4k values), 4 outputs per vec4 store
  // where the rows hold 8k.
  const uint32_t row_step = texel && !in.half && in.w % 4 == 0 ? (in.w % 8 == 0 ? 4 : 2) : 0;
  const auto& p = variant(ctx, texel, in.half, "avg_pool",
                          {shaders::spirv_avg_pool(),
                           shaders::spirv_avg_pool_texel(),
                           {},
                           shaders::spirv_avg_pool_texel_half()},
                          2, 6 * sizeof(uint32_t), kWorkgroup,
                          texel ? std::vector<uint32_t>{row_step} : std::vector<uint32_t>{}, 0b1u);
  const uint64_t planes = uint64_t(in.n) * in.c;
  const uint64_t in_bytes = in.plane() * in.element_bytes(),
                 out_bytes = out.plane() * out.element_bytes();
  const uint64_t limit = binding_limit(ctx, max_binding);
  check(texel || planes * in_bytes <= limit, "avg_pool2x2: the input exceeds every binding");
  const uint64_t per_range = planes * out_bytes <= limit
                                 ? planes
                                 : planes_per_binding(ctx.info(), out_bytes, out_bytes, limit);
  for (uint64_t begin = 0; begin < planes; begin += per_range) {
    const uint64_t count = std::min(per_range, planes - begin);
    const bool whole = count == planes;
    struct {
      uint32_t planes, in_h, in_w, out_h, out_w, first_plane;
    } push{u32(count), u32(in.h), u32(in.w), u32(out.h), u32(out.w), u32(begin)};
    const rt::BufferArg src = row_step ? rt::texels4(in.buffer)
                              : texel  ? rt::texels(in.buffer, in.half)
                                       : rt::in(in.buffer);
    const rt::BufferArg dst = whole
                                  ? rt::out(out.buffer)
                                  : rt::out_range(out.buffer, begin * out_bytes, count * out_bytes);
    seq.dispatch(p, {src, dst}, rt::Sequence::bytes_of(push),
                 flat_groups(count * (row_step ? out.h : out.plane()), kWorkgroup));
  }
}

namespace {

struct LookupPush {
  uint32_t h, w;
  uint32_t lh[4], lw[4];
  uint32_t channels;
  uint32_t out_c_offset, out_c_total;
};

void lookup(rt::Context& ctx, rt::Sequence& seq, bool on_the_fly, bool texel,
            std::array<rt::BufferArg, 7> args, const LookupPush& push, int radius, size_t pixels) {
  const auto& p = variant(ctx, texel, "corr_lookup", shaders::spirv_corr_lookup(),
                          shaders::spirv_corr_lookup_texel(), 7, sizeof push, kWorkgroup,
                          {u32(radius), on_the_fly ? 1u : 0u}, 0b11111u);
  const OpScope op(seq, on_the_fly ? "correlation lookup, on the fly" : "correlation lookup", 0);
  seq.dispatch(p, args, rt::Sequence::bytes_of(push), {groups_for(pixels, kWorkgroup), 4, 1});
}

void check_lookup_output(const DeviceTensor& coords, int radius, const ChannelSlice& out) {
  const int side = 2 * radius + 1;
  check(coords.n == 1 && coords.c == 2, "corr_lookup: coords must be 1x2xHxW");
  check(out.tensor->h == coords.h && out.tensor->w == coords.w &&
            out.offset + 4 * side * side <= out.tensor->c,
        "corr_lookup: output slice mismatch");
}

}  // namespace

void corr_lookup_volume(rt::Context& ctx, rt::Sequence& seq,
                        const std::array<const DeviceTensor*, 4>& pyramid,
                        const DeviceTensor& coords, int radius, const ChannelSlice& out,
                        bool texel) {
  check_lookup_output(coords, radius, out);
  LookupPush push{};
  push.h = u32(coords.h);
  push.w = u32(coords.w);
  for (int l = 0; l < 4; ++l) {
    check(pyramid[l]->n * pyramid[l]->c == coords.h * coords.w,
          "corr_lookup: a volume level does not have one plane per pixel");
    push.lh[l] = u32(pyramid[l]->h);
    push.lw[l] = u32(pyramid[l]->w);
  }
  push.out_c_offset = u32(out.offset);
  push.out_c_total = u32(out.tensor->c);
  auto level = [&](int l) {
    check(texel || !pyramid[l]->half, "corr_lookup: half volume levels are read as texels only");
    return texel ? rt::texels(pyramid[l]->buffer, pyramid[l]->half) : rt::in(pyramid[l]->buffer);
  };
  lookup(ctx, seq, false, texel,
         {level(0), level(1), level(2), level(3), level(3), rt::in(coords.buffer),
          rt::out(out.tensor->buffer)},
         push, radius, coords.plane());
}

void corr_lookup_on_the_fly(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& fmap1,
                            const std::array<const DeviceTensor*, 4>& fmap2_pyramid,
                            const DeviceTensor& coords, int radius, const ChannelSlice& out,
                            bool packed) {
  check_lookup_output(coords, radius, out);
  check(fmap1.n == 1 && fmap1.h == coords.h && fmap1.w == coords.w, "corr_lookup: fmap1 shape");
  check(!packed || fmap1.c % 4 == 0, "corr_lookup: packed features need whole channel blocks");
  LookupPush push{};
  push.h = u32(coords.h);
  push.w = u32(coords.w);
  for (int l = 0; l < 4; ++l) {
    check(fmap2_pyramid[l]->n == 1 && fmap2_pyramid[l]->c == fmap1.c,
          "corr_lookup: pooled fmap2 must be 1xCxHlxWl");
    push.lh[l] = u32(fmap2_pyramid[l]->h);
    push.lw[l] = u32(fmap2_pyramid[l]->w);
  }
  push.channels = u32(fmap1.c);
  push.out_c_offset = u32(out.offset);
  push.out_c_total = u32(out.tensor->c);
  auto map = [&](const DeviceTensor& t) {
    return packed ? rt::texels4(t.buffer) : rt::in(t.buffer);
  };
  lookup(ctx, seq, true, packed,
         {map(fmap1), map(*fmap2_pyramid[0]), map(*fmap2_pyramid[1]), map(*fmap2_pyramid[2]),
          map(*fmap2_pyramid[3]), rt::in(coords.buffer), rt::out(out.tensor->buffer)},
         push, radius, coords.plane());
}

void pack_channel_blocks(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& in,
                         DeviceTensor& out) {
  const int blocks = (in.c + 3) / 4;
  check(out.n == in.n && out.c == 4 * blocks && out.h == in.h && out.w == in.w,
        "pack_channel_blocks: output must be n x 4*ceil(c/4) x h x w");
  check(size_t(blocks) * in.n <= kMaxGroups,
        "pack_channel_blocks: more than " + std::to_string(kMaxGroups) + " channel blocks");
  struct {
    uint32_t channels, plane;
  } push{u32(in.c), u32(in.plane())};
  const bool texel = fits_texels(ctx, in.elements());
  const auto& p =
      variant(ctx, texel, "channel_blocks", shaders::spirv_channel_blocks(),
              shaders::spirv_channel_blocks_texel(), 2, sizeof push, kWorkgroup, {}, 0b1u);
  std::array<uint32_t, 3> grid = flat_groups(in.plane(), kWorkgroup);  // pixels
  grid[1] = u32(size_t(blocks) * in.n);                                // blocks
  seq.dispatch(p, {read_arg(in, texel), rt::out(out.buffer)}, rt::Sequence::bytes_of(push), grid);
}

namespace {

void upsample(rt::Context& ctx, rt::Sequence& seq, bool convex, const DeviceTensor& flow,
              const DeviceTensor& mask, DeviceTensor& out) {
  check(flow.n == 1 && flow.c == 2 && out.n == 1 && out.c == 2 && out.h == 8 * flow.h &&
            out.w == 8 * flow.w,
        "upsample: flow 1x2xHxW to 1x2x8Hx8W");
  struct {
    uint32_t h, w;
  } push{u32(flow.h), u32(flow.w)};
  const auto& p = pipeline(ctx, "upsample", shaders::spirv_upsample(), 3, sizeof push, kWorkgroup,
                           {convex ? 1u : 0u});
  seq.dispatch(p, {rt::in(flow.buffer), rt::in(mask.buffer), rt::out(out.buffer)},
               rt::Sequence::bytes_of(push), flat_groups(out.plane(), kWorkgroup));
}

}  // namespace

void convex_upsample(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& flow,
                     const DeviceTensor& mask, DeviceTensor& out) {
  check(mask.n == 1 && mask.c == 576 && mask.h == flow.h && mask.w == flow.w,
        "convex_upsample: mask must be 1x576xHxW");
  upsample(ctx, seq, true, flow, mask, out);
}

void bilinear_upsample8(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& flow,
                        DeviceTensor& out) {
  upsample(ctx, seq, false, flow, flow, out);
}

void prepare_image(rt::Context& ctx, rt::Sequence& seq, const ImageUpload& image, const Pad& pad,
                   DeviceTensor& out, int batch_index) {
  check(out.c == 3 && batch_index < out.n, "prepare_image: output must be Nx3xHxW");
  check(out.h == int(image.height) + pad.top + pad.bottom &&
            out.w == int(image.width) + pad.left + pad.right,
        "prepare_image: output size must equal the padded image size");
  unwrap(check_image_layout(image.format, int(image.width), int(image.height), image.row_stride));
  check(size_t(image.byte_offset) +
                size_t(image.row_stride) * (byte_rows(image.format, int(image.height)) - 1) +
                row_bytes(image.format, int(image.width)) <=
            image.bytes->size(),
        "prepare_image: image bytes out of range");
  struct {
    uint32_t height, width, row_stride, byte_offset, pad_top, pad_left, out_h, out_w, out_offset;
  } push{image.height,      image.width,  image.row_stride,
         image.byte_offset, u32(pad.top), u32(pad.left),
         u32(out.h),        u32(out.w),   u32(size_t(batch_index) * 3 * out.plane())};
  // One pipeline per format: the format is the shader's specialisation constant 3.
  const auto& p = pipeline(ctx, "prepare_input", shaders::spirv_prepare_input(), 2, sizeof push,
                           kWorkgroup, {uint32_t(image.format)});
  seq.dispatch(p, {rt::in(*image.bytes), rt::out(out.buffer)}, rt::Sequence::bytes_of(push),
               flat_groups(out.plane(), kWorkgroup));
}

void consistency_mask(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& forward,
                      const DeviceTensor& backward, const Pad& pad, float alpha, float beta,
                      DeviceTensor& mask) {
  check(forward.n == 1 && forward.c == 2 && backward.n == 1 && backward.c == 2 &&
            forward.h == backward.h && forward.w == backward.w,
        "consistency: flows must both be 1x2xHxW");
  const int h = forward.h - pad.top - pad.bottom, w = forward.w - pad.left - pad.right;
  check(h > 0 && w > 0 && mask.elements() == size_t(h) * w,
        "consistency: mask must hold the unpadded size");
  struct {
    uint32_t padded_h, padded_w, top, left, h, w;
    float alpha, beta;
  } push{u32(forward.h), u32(forward.w), u32(pad.top), u32(pad.left), u32(h), u32(w), alpha, beta};
  const auto& p =
      pipeline(ctx, "consistency", shaders::spirv_consistency(), 3, sizeof push, kWorkgroup, {});
  seq.dispatch(p, {rt::in(forward.buffer), rt::in(backward.buffer), rt::out(mask.buffer)},
               rt::Sequence::bytes_of(push), flat_groups(mask.elements(), kWorkgroup));
}

void count_non_finite(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& values,
                      DeviceTensor& counts, uint32_t slot) {
  check(!values.half, "count_non_finite: fp32 values only");
  check(counts.elements() > slot, "count_non_finite: no such counter");
  struct {
    uint32_t n, slot;
  } push{u32(values.elements()), slot};
  const auto& p =
      pipeline(ctx, "non_finite", shaders::spirv_non_finite(), 2, sizeof push, kWorkgroup, {});
  seq.dispatch(p, {rt::in(values.buffer), rt::inout(counts.buffer)}, rt::Sequence::bytes_of(push),
               flat_groups(values.elements(), kWorkgroup));
}

}  // namespace vkflow::raft
