// Device tensors and one recording function per kernel family. Each function checks shapes,
// picks the pipeline variant and records one dispatch into a Sequence; nothing runs until the
// sequence is submitted.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "runtime/context.hpp"
#include "runtime/memory.hpp"
#include "runtime/sequence.hpp"
#include "vkflow/types.hpp"

namespace vkflow::raft {

// An NCHW tensor in one device buffer, of 32-bit floats or (`half`, Precision::kFp16) 16-bit
// ones.
struct DeviceTensor {
  rt::Buffer buffer;
  int n = 0, c = 0, h = 0, w = 0;
  bool half = false;
  size_t elements() const { return size_t(n) * c * h * w; }
  size_t plane() const { return size_t(h) * w; }
  size_t element_bytes() const { return half ? 2 : 4; }
};

// kDeviceRanged: a tensor that kernels bind in ranges or read as texels (may exceed the
// storage binding limit). `half` needs the device's 16-bit storage.
DeviceTensor make_tensor(rt::Context& ctx, int n, int c, int h, int w, const std::string& name,
                         rt::MemoryKind kind = rt::MemoryKind::kDevice, bool half = false);

// A channel range of a tensor, used as one part of a concatenated conv input or output.
struct ChannelSlice {
  const DeviceTensor* tensor = nullptr;
  int offset = 0;
  int count = -1;  // -1: every channel from offset on
  int channels() const { return count < 0 ? tensor->c - offset : count; }
};
inline ChannelSlice all_of(const DeviceTensor& t) {
  return {&t, 0, t.c};
}
inline ChannelSlice slice(const DeviceTensor& t, int offset, int count) {
  return {&t, offset, count};
}

enum class Activation : uint32_t { kNone = 0, kRelu = 1, kSigmoid = 2, kTanh = 3 };

// How a conv is computed: directly (any shape), or, for 3×3, 1×5 and 5×1 stride-1 convs,
// through Winograd F(4×4, 3×3) or F(4, 5) along one axis (a quarter or 2/5 of the multiplies,
// as three dispatches per chunk of tiles).
enum class ConvAlgorithm : uint32_t { kDirect = 0, kWinograd = 1 };
bool winograd_kernel(int kh, int kw, int stride);  // a shape ConvAlgorithm::kWinograd computes

// How one conv is tiled: output pixels per invocation, groups of 4 output channels per
// invocation, workgroup width. Chosen per kernel shape and device, overridable for tuning.
struct ConvTiling {
  uint32_t pixels = 8;
  uint32_t oc_vecs = 1;
  uint32_t workgroup = 64;
  // Read inputs and weights as uniform texel buffers where they fit the device's
  // maxTexelBufferElements (the storage-buffer kernel otherwise).
  bool texel_loads = true;
  // Lanes over output-channel blocks (one pixel tile per workgroup) instead of over pixel
  // tiles; `workgroup` is then the number of channel blocks per workgroup. Needs texel loads.
  bool oc_lanes = false;
  ConvAlgorithm algorithm = ConvAlgorithm::kDirect;
  // Winograd's products: tiles and groups of 4 output channels per invocation, workgroup
  // width (lanes over tiles, sharing their weight loads). 4 x 4 in workgroups of 8 (16 vec4
  // accumulators, which a GPU keeps in registers); CPU devices take 8 x 8 (default_conv_tiling).
  uint32_t gemm_tiles = 4;
  uint32_t gemm_oc_vecs = 4;
  uint32_t gemm_workgroup = 8;
  // Share the products' weight loads across the lanes by subgroupShuffle where the device
  // allows it (shuffles_weights); false forces one load per lane.
  bool shuffle_weights = true;
  // Winograd's intermediate buffers hold at most this many bytes each; larger maps run in
  // chunks of tiles.
  uint64_t scratch_bytes = 16u << 20;
};
// Whether Winograd's products under `t` load each weight once per subgroup and exchange it by
// subgroupShuffle: asked for, with texel loads, on a CPU device with compute shuffles (there a
// texel load is a call, for a uniform address too; a GPU broadcasts uniform loads itself), and
// gemm_workgroup a multiple of the subgroup size (CPU drivers run whole subgroups). The direct
// kernel's weight loads, one per 16 to 64 multiplies, gained nothing from it.
bool shuffles_weights(const rt::DeviceInfo& device, const ConvTiling& t);
ConvTiling default_conv_tiling(const rt::DeviceInfo& device, int kh, int kw, int stride, int in_c,
                               int out_c);

// Conv weights on the device, repacked as vec4 over output channels for the tiling (Winograd:
// transformed, U[36][input_blocks*4][weight_blocks]).
struct DeviceConv {
  int out_c = 0, in_c = 0, kh = 0, kw = 0, stride = 1, pad_y = 0, pad_x = 0;
  int weight_blocks = 0;  // vec4 blocks of output channels in the packed weights
  int input_blocks = 0;   // vec4 blocks of input channels (Winograd: zero past in_c)
  Activation activation = Activation::kNone;
  ConvTiling tiling;
  rt::Buffer weights, bias;
};

// weight: OIHW (out_c × in_c × kh × kw); bias: out_c values or empty.
DeviceConv make_conv(rt::Context& ctx, const std::vector<float>& weight,
                     const std::vector<float>& bias, int out_c, int in_c, int kh, int kw,
                     int stride, int pad_y, int pad_x, Activation activation,
                     const std::string& name, const ConvTiling* tiling = nullptr);

// Records out[slice] = act(conv(concat(inputs)) + bias). Inputs: 1 to 3 slices with the same
// n, h, w; their channel counts must sum to conv.in_c. With `residual` (a tensor of the whole
// output's shape and precision), the end of a residual block in the same pass:
// out = relu(residual + act(conv(...) + bias)).
void conv2d(rt::Context& ctx, rt::Sequence& seq, const DeviceConv& conv,
            std::initializer_list<ChannelSlice> inputs, const ChannelSlice& output,
            const DeviceTensor* residual = nullptr);
// Output size of a conv along one axis.
int conv_out_size(int in, int k, int stride, int pad);

// Winograd with the input transform kept (the GRU's convs share most of their inputs): V
// holds, for every output tile of one map, the transformed blocks of 4 channels of several
// inputs, each transformed once and read by every conv that takes it. Stride 1, "same"
// padding: the output map is the input map.
struct WinogradInput {
  int kh = 0, kw = 0, pad_y = 0, pad_x = 0;
  int n = 0, h = 0, w = 0;
  int blocks = 0;  // channel blocks per patch position
  bool texel_loads = false;
  const rt::Buffer* v = nullptr;
};
// The bytes V needs for `blocks` blocks over the map, or 0 when it cannot be used: V past one
// binding, or the products of `conv` (a Winograd conv of that kernel) past one scratch buffer.
uint64_t winograd_input_bytes(const rt::Context& ctx, const DeviceConv& conv, int n, int h, int w,
                              int blocks);
// Records the transform of the concatenated inputs into V's blocks from block_offset on
// (zeros past their channels, up to the next block).
void winograd_transform(rt::Context& ctx, rt::Sequence& seq, const WinogradInput& v,
                        int block_offset, std::initializer_list<ChannelSlice> inputs);
// Records the transform of the elementwise product a * b (equal channel counts, as the GRU's
// r * h) into V's blocks from block_offset on, without storing the product.
void winograd_transform_product(rt::Context& ctx, rt::Sequence& seq, const WinogradInput& v,
                                int block_offset, const ChannelSlice& a, const ChannelSlice& b);
// Records out[slice] = act(conv(V's blocks [block_offset, block_offset + conv.input_blocks))
// + bias): the conv's weights must follow V's channel order, zeros included. With `gru_gate`
// (z, conv.out_c fp32 channels on the output's map), the GRU's update instead:
// out[slice] = (1 - z) out[slice] + z act(conv(...) + bias), in place.
void winograd_conv_from(rt::Context& ctx, rt::Sequence& seq, const DeviceConv& conv,
                        const WinogradInput& v, int block_offset, const ChannelSlice& output,
                        const ChannelSlice* gru_gate = nullptr);

inline constexpr float kInstanceNormEps = 1e-5f;  // PyTorch's default

// In place; with `residual`, also the end of a residual block: x = relu(residual + norm(x)),
// norm(x) ReLU'd first when `relu`.
void instance_norm(rt::Context& ctx, rt::Sequence& seq, DeviceTensor& x, bool relu,
                   float eps = kInstanceNormEps, const DeviceTensor* residual = nullptr);

enum class Pointwise : uint32_t {
  kAddRelu = 0,
  kMul = 1,
  kGruUpdate = 2,
  kTanh = 3,
  kRelu = 4,
  kUpdateCoords = 5,
};

// A flat element range of a tensor.
struct Span1d {
  const DeviceTensor* tensor;
  size_t offset;
};

void add_relu(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& a, const DeviceTensor& b,
              DeviceTensor& out);
// out[o..o+count) = a[..] * b[..]
void multiply(rt::Context& ctx, rt::Sequence& seq, Span1d a, Span1d b, Span1d out, size_t count);
// h = (1 - z) h + z q over `count` elements.
void gru_update(rt::Context& ctx, rt::Sequence& seq, Span1d z, Span1d q, Span1d h, size_t count);
void tanh_of(rt::Context& ctx, rt::Sequence& seq, Span1d a, Span1d out, size_t count);
void relu_of(rt::Context& ctx, rt::Sequence& seq, Span1d a, Span1d out, size_t count);
// coords1 += delta; flow_out[channel slice of 2] = coords1 - pixel grid. All 1×2×H×W.
void update_coords(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& delta,
                   DeviceTensor& coords1, const ChannelSlice& flow_out);

// The packed volume's product tiling: rows p and columns q per invocation, workgroup width
// (lanes over q, sharing their rows), and whether the lanes exchange the rows by
// subgroupShuffle where the device allows it (as Winograd's products their weights).
struct CorrTiling {
  uint32_t rows = 8;
  uint32_t columns = 8;
  uint32_t workgroup = 16;
  bool shuffle_rows = false;
  // The shuffled product stores its rows as vec4s where the planes are whole vec4s (and the
  // columns per lane a multiple of 4); each choice is one more pipeline to compile.
  bool vec4_stores = true;
  bool operator==(const CorrTiling&) const = default;
};
// Per device class: large shuffled tiles on CPU devices with compute shuffles, 8 x 8 on others.
CorrTiling default_corr_tiling(const rt::DeviceInfo& device);
// Whether `t` runs the shuffled product on `device`: asked for, a CPU device with compute
// shuffles, and the workgroup whole subgroups.
bool shuffles_rows(const rt::DeviceInfo& device, const CorrTiling& t);
// corr: (H*W) × 1 × H2 × W2 planes, one per pixel of f1 over the H2 × W2 map f2. `packed`: f1
// and f2 are channel blocks (pack_channel_blocks), f2 may be smaller than f1 (a pooled map:
// the volume's pyramid level), and the volume may exceed the device's storage binding: it is
// written in ranges of planes of at most `max_binding` bytes (0: the device's
// maxStorageBufferRange); only then may `corr` be half. `tiling`: the packed product's
// (nullptr: default_corr_tiling).
void correlation_volume(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& f1,
                        const DeviceTensor& f2, DeviceTensor& corr, bool packed = false,
                        uint64_t max_binding = 0, const CorrTiling* tiling = nullptr);
// 2×2 floor average pool over the last two axes of every plane (n*c planes), the output in
// ranges of planes of at most `max_binding` bytes (0: the device's limit). Half tensors (both
// or neither) need an input that fits one texel buffer.
void avg_pool2x2(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& in, DeviceTensor& out,
                 uint64_t max_binding = 0);

// Lookup from a 4-level volume pyramid (each level: (H*W) planes of Hl×Wl). `texel`: the
// levels are read as texel buffers (each within maxTexelBufferElements, any binding size);
// half levels are read that way only.
void corr_lookup_volume(rt::Context& ctx, rt::Sequence& seq,
                        const std::array<const DeviceTensor*, 4>& pyramid,
                        const DeviceTensor& coords, int radius, const ChannelSlice& out,
                        bool texel = false);
// Lookup from fmap1 and fmap2 pooled 0..3 times (each 1×C×Hl×Wl), no volume. `packed`: the
// five maps are channel blocks (pack_channel_blocks, C a multiple of 4), read as vec4 texels.
void corr_lookup_on_the_fly(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& fmap1,
                            const std::array<const DeviceTensor*, 4>& fmap2_pyramid,
                            const DeviceTensor& coords, int radius, const ChannelSlice& out,
                            bool packed = false);
// Blocks of 4 channels: out[n][c/4][y][x][c%4] = in[n][c][y][x], zero past in.c; `out` has the
// shape n × 4·ceil(c/4) × h × w.
void pack_channel_blocks(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& in,
                         DeviceTensor& out);

void convex_upsample(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& flow,
                     const DeviceTensor& mask, DeviceTensor& out);
void bilinear_upsample8(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& flow,
                        DeviceTensor& out);

struct ImageUpload {
  const rt::Buffer* bytes;  // the pixels in `format`'s layout (types.hpp)
  uint32_t height, width, row_stride, byte_offset;
  PixelFormat format;
};
struct Pad {
  int top = 0, bottom = 0, left = 0, right = 0;
  bool operator==(const Pad&) const = default;
};
// Writes image `batch_index` of `out` (n×3×Hp×Wp).
void prepare_image(rt::Context& ctx, rt::Sequence& seq, const ImageUpload& image, const Pad& pad,
                   DeviceTensor& out, int batch_index);

// Forward-backward consistency of two planar flows (1×2×Hp×Wp, on the same padded grid) over
// the crop `pad` leaves, the input image: mask (1×1×H×W) = 1 where
// |f + b∘f|² < alpha (|f|² + |b∘f|²) + beta, b∘f the backward flow sampled bilinearly at
// p + f(p); 0 there otherwise and where p + f(p) leaves the image.
void consistency_mask(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& forward,
                      const DeviceTensor& backward, const Pad& pad, float alpha, float beta,
                      DeviceTensor& mask);

// Adds the number of NaN and infinite values of `values` (fp32) to the uint32 counter `slot`
// of `counts`.
void count_non_finite(rt::Context& ctx, rt::Sequence& seq, const DeviceTensor& values,
                      DeviceTensor& counts, uint32_t slot);

}  // namespace vkflow::raft
