#include "raft/estimator.hpp"

#include <cstring>
#include <functional>
#include <tuple>
#include <type_traits>

#include "runtime/transfer.hpp"

namespace vkflow::raft {

const char* to_string(CorrMode mode) {
  switch (mode) {
    case CorrMode::kAuto:
      return "auto";
    case CorrMode::kVolume:
      return "volume";
    case CorrMode::kOnTheFly:
      return "onthefly";
  }
  return "?";
}

Pad padding_for(int height, int width, PadMode mode) {
  const int pad_h = (8 - height % 8) % 8, pad_w = (8 - width % 8) % 8;
  Pad p;
  p.left = pad_w / 2;
  p.right = pad_w - p.left;
  if (mode == PadMode::kKittiBottom) {
    p.top = 0;
    p.bottom = pad_h;
  } else {
    p.top = pad_h / 2;
    p.bottom = pad_h - p.top;
  }
  return p;
}

namespace {

// A device tensor the host fills or reads every frame. On unified memory the device buffer is
// mapped; otherwise a staging buffer is copied inside the recorded sequence.
struct HostLink {
  DeviceTensor device;
  rt::Buffer staging;
  void* host() const { return device.buffer.mapped() ? device.buffer.mapped() : staging.mapped(); }
};

HostLink make_link(rt::Context& ctx, int n, int c, int h, int w, const std::string& name) {
  HostLink link;
  link.device = make_tensor(ctx, n, c, h, w, name);
  if (!link.device.buffer.mapped())
    link.staging = ctx.allocator().create(link.device.buffer.size(), rt::MemoryKind::kStaging,
                                          name + ".staging");
  return link;
}

uint64_t volume_bytes(int h8, int w8) {
  const uint64_t pixels = uint64_t(h8) * w8;
  return pixels * pixels * sizeof(float);
}

}  // namespace

struct Estimator::Workspace {
  int height = 0, width = 0;  // input size
  Pad pad;
  int padded_h = 0, padded_w = 0, h8 = 0, w8 = 0;
  CorrMode mode = CorrMode::kVolume;
  std::optional<RecordKey> recorded;

  // Raw 8-bit images (rows tightly packed, padded to a whole number of 32-bit words).
  HostLink image_bytes[2];
  // Coords1 and flow at the start of the loop (zero or warm start), written by the host.
  HostLink init_coords, init_flow;
  HostLink flow_low_out, flow_up_out;

  std::map<std::string, DeviceTensor> tensors;
  rt::Sequence* seq = nullptr;
  std::unique_ptr<rt::Sequence> sequence;

  DeviceTensor& tensor(rt::Context& ctx, const std::string& name, int n, int c, int h, int w) {
    auto it = tensors.find(name);
    if (it != tensors.end()) {
      const DeviceTensor& t = it->second;
      if (t.n == n && t.c == c && t.h == h && t.w == w) return it->second;
      tensors.erase(it);
    }
    return tensors.emplace(name, make_tensor(ctx, n, c, h, w, name)).first->second;
  }
};

Estimator::Estimator(std::shared_ptr<const Model> model) : model_(std::move(model)) {}
Estimator::~Estimator() = default;

CorrMode Estimator::resolve_corr_mode(int height, int width, CorrMode requested) const {
  if (requested != CorrMode::kAuto) return requested;
  const int h8 = (height + 7) / 8, w8 = (width + 7) / 8;
  const auto& info = model_->context().info();
  const uint64_t bytes = volume_bytes(h8, w8);
  // The volume must fit one storage binding, and all four levels (≈ 4/3 of level 0) should
  // leave most of the device's memory to everything else.
  const bool fits =
      bytes <= info.max_storage_buffer_range &&
      (info.device_local_heap_bytes == 0 || bytes * 4 / 3 <= info.device_local_heap_bytes / 4);
  return fits ? CorrMode::kVolume : CorrMode::kOnTheFly;
}

void Estimator::prepare(int height, int width, const EstimateOptions& options, CorrMode mode) {
  rt::Context& ctx = model_->context();
  const Pad pad = padding_for(height, width, options.pad);
  if (ws_ && ws_->height == height && ws_->width == width && ws_->mode == mode && ws_->pad == pad)
    return;
  if (mode == CorrMode::kVolume) {
    const int h8 = (height + 7) / 8, w8 = (width + 7) / 8;
    const uint64_t bytes = volume_bytes(h8, w8);
    const uint64_t limit = ctx.info().max_storage_buffer_range;
    if (bytes > limit)
      fail(ErrorCode::kTooLarge,
           "a " + std::to_string(width) + "x" + std::to_string(height) +
               " input needs a correlation volume of " + std::to_string(bytes >> 20) +
               " MiB but the device binds at most " + std::to_string(limit >> 20) +
               " MiB per buffer; use on-the-fly correlation (--corr onthefly)");
  }
  auto ws = std::make_unique<Workspace>();
  ws->height = height;
  ws->width = width;
  ws->mode = mode;
  ws->pad = pad;
  ws->padded_h = height + ws->pad.top + ws->pad.bottom;
  ws->padded_w = width + ws->pad.left + ws->pad.right;
  ws->h8 = ws->padded_h / 8;
  ws->w8 = ws->padded_w / 8;
  const int words = (width * 3 * height + 3) / 4;
  for (int i = 0; i < 2; ++i)
    ws->image_bytes[i] = make_link(ctx, 1, 1, 1, words, "image" + std::to_string(i + 1) + ".bytes");
  ws->init_coords = make_link(ctx, 1, 2, ws->h8, ws->w8, "coords1.init");
  ws->init_flow = make_link(ctx, 1, 2, ws->h8, ws->w8, "flow.init");
  ws->flow_low_out = make_link(ctx, 1, 2, ws->h8, ws->w8, "flow_low");
  ws->flow_up_out = make_link(ctx, 1, 2, ws->padded_h, ws->padded_w, "flow_up");
  ws->sequence = std::make_unique<rt::Sequence>(ctx);
  ws_ = std::move(ws);
}

namespace {

// Records one encoder: stem, three stages of two residual blocks, final 1×1.
class EncoderRecorder {
 public:
  EncoderRecorder(rt::Context& ctx, rt::Sequence& seq,
                  std::function<DeviceTensor&(const std::string&, int, int, int, int)> tensor)
      : ctx_(ctx), seq_(seq), tensor_(std::move(tensor)) {}

  // conv, then (instance norm + optional ReLU) when the encoder normalises that way.
  DeviceTensor& conv_norm(const Encoder& e, const DeviceConv& conv, const DeviceTensor& x,
                          const std::string& name, bool relu) {
    const int oh = conv_out_size(x.h, conv.kh, conv.stride, conv.pad_y);
    const int ow = conv_out_size(x.w, conv.kw, conv.stride, conv.pad_x);
    DeviceTensor& y = tensor_(name, x.n, conv.out_c, oh, ow);
    conv2d(ctx_, seq_, conv, {all_of(x)}, all_of(y));
    if (e.norm == EncoderNorm::kInstance) instance_norm(ctx_, seq_, y, relu);
    return y;
  }

  // Temporaries are named by role and shape, not by block, so the blocks of a stage share
  // them (the sequence orders the reuse with barriers); block outputs alternate between two
  // buffers because each block reads the previous one's.
  static std::string role(const std::string& prefix, const std::string& what, int c, int h, int w) {
    return prefix + "." + what + "@" + std::to_string(c) + "x" + std::to_string(h) + "x" +
           std::to_string(w);
  }

  // `output` names the result; the temporaries are named by `prefix`, so two runs of one
  // encoder (one image each) share them.
  DeviceTensor& run(const Encoder& e, const DeviceTensor& image, const std::string& prefix,
                    const std::string& output) {
    const DeviceTensor* x = &conv_norm(e, e.stem, image, prefix + ".stem", true);
    for (size_t b = 0; b < e.blocks.size(); ++b) {
      const ResidualBlock& block = e.blocks[b];
      const DeviceTensor* y = x;
      for (size_t c = 0; c < block.convs.size(); ++c) {
        const DeviceConv& conv = block.convs[c];
        const int oh = conv_out_size(y->h, conv.kh, conv.stride, conv.pad_y);
        const int ow = conv_out_size(y->w, conv.kw, conv.stride, conv.pad_x);
        y = &conv_norm(e, conv, *y, role(prefix, "conv" + std::to_string(c), conv.out_c, oh, ow),
                       true);
      }
      const DeviceTensor* skip = x;
      if (block.has_skip)
        skip = &conv_norm(e, block.skip, *x, role(prefix, "skip", y->c, y->h, y->w), false);
      DeviceTensor& out = tensor_(role(prefix, "out" + std::to_string(b % 2), y->c, y->h, y->w),
                                  y->n, y->c, y->h, y->w);
      add_relu(ctx_, seq_, *skip, *y, out);
      x = &out;
    }
    DeviceTensor& out = tensor_(output, x->n, e.output.out_c, x->h, x->w);
    conv2d(ctx_, seq_, e.output, {all_of(*x)}, all_of(out));
    return out;
  }

 private:
  rt::Context& ctx_;
  rt::Sequence& seq_;
  std::function<DeviceTensor&(const std::string&, int, int, int, int)> tensor_;
};

void copy_in(rt::Sequence& seq, const HostLink& link) {
  if (link.staging.valid()) seq.copy(link.staging, link.device.buffer, link.device.buffer.size());
}
void copy_out(rt::Sequence& seq, const HostLink& link) {
  if (link.staging.valid()) seq.copy(link.device.buffer, link.staging, link.device.buffer.size());
}

}  // namespace

void Estimator::record(const RecordKey& key, CorrMode mode) {
  rt::Context& ctx = model_->context();
  Workspace& ws = *ws_;
  const ModelConfig& cfg = model_->config();
  rt::Sequence& seq = *ws.sequence;
  auto tensor = [&](const std::string& name, int n, int c, int h, int w) -> DeviceTensor& {
    return ws.tensor(ctx, name, n, c, h, w);
  };
  const int h8 = ws.h8, w8 = ws.w8;
  const size_t plane8 = size_t(h8) * w8;

  seq.begin();
  // Device sources are copied straight into the image buffers before this sequence runs.
  if (!key.device_source)
    for (const auto* link : {&ws.image_bytes[0], &ws.image_bytes[1]}) copy_in(seq, *link);
  for (const auto* link : {&ws.init_coords, &ws.init_flow}) copy_in(seq, *link);

  // The feature encoder runs once per image rather than on a batch of two: the two runs share
  // their temporaries, which halves the encoder's memory and keeps every buffer under the
  // binding limit at full HD fisheye sizes (RAFT-large's stem output at 1280×966 is 151 MiB
  // for two images, past lavapipe's 128 MiB). The context encoder runs on image 1.
  seq.begin_label("encoders");
  std::array<DeviceTensor*, 2> images{};
  for (int i = 0; i < 2; ++i) {
    images[i] = &tensor("image" + std::to_string(i + 1), 1, 3, ws.padded_h, ws.padded_w);
    ImageUpload up{&ws.image_bytes[i].device.buffer,
                   uint32_t(ws.height),
                   uint32_t(ws.width),
                   uint32_t(ws.width * 3),
                   0,
                   key.device_source && key.bgr[i]};
    prepare_image(ctx, seq, up, ws.pad, *images[i], 0);
  }
  EncoderRecorder encoders(ctx, seq, tensor);
  DeviceTensor& fmap1 = encoders.run(model_->feature_encoder(), *images[0], "fnet", "fmap1");
  DeviceTensor& fmap2 = encoders.run(model_->feature_encoder(), *images[1], "fnet", "fmap2");
  DeviceTensor& ctx_out = encoders.run(model_->context_encoder(), *images[0], "cnet", "cnet.out");
  seq.end_label();

  // hidden = tanh(first hidden_dim channels), context = relu(the rest).
  DeviceTensor& hidden = tensor("hidden", 1, cfg.hidden_dim, h8, w8);
  DeviceTensor& context = tensor("context", 1, cfg.context_dim, h8, w8);
  tanh_of(ctx, seq, {&ctx_out, 0}, {&hidden, 0}, cfg.hidden_dim * plane8);
  relu_of(ctx, seq, {&ctx_out, cfg.hidden_dim * plane8}, {&context, 0}, cfg.context_dim * plane8);

  // Correlation: the volume pyramid, or the pooled fmap2 for on-the-fly lookups.
  seq.begin_label("correlation");
  const int fdim = cfg.feature_dim;
  std::array<const DeviceTensor*, 4> pyramid{};
  if (mode == CorrMode::kVolume) {
    DeviceTensor* level = &tensor("corr0", int(plane8), 1, h8, w8);
    correlation_volume(ctx, seq, fmap1, fmap2, *level);
    pyramid[0] = level;
    for (int l = 1; l < cfg.corr_levels; ++l) {
      DeviceTensor& next =
          tensor("corr" + std::to_string(l), int(plane8), 1, level->h / 2, level->w / 2);
      avg_pool2x2(ctx, seq, *level, next);
      pyramid[l] = &next;
      level = &next;
    }
  } else {
    pyramid[0] = &fmap2;
    const DeviceTensor* level = &fmap2;
    for (int l = 1; l < cfg.corr_levels; ++l) {
      DeviceTensor& next =
          tensor("fmap2_" + std::to_string(l), 1, fdim, level->h / 2, level->w / 2);
      avg_pool2x2(ctx, seq, *level, next);
      pyramid[l] = &next;
      level = &next;
    }
  }
  seq.end_label();

  // The iteration state: coords1, and the motion features whose last two channels hold the
  // current flow (coords1 - coords0), as the motion encoder's output concatenation wants.
  const UpdateBlock& ub = model_->update_block();
  const int motion_dim = cfg.motion_dim();
  DeviceTensor& coords1 = tensor("coords1", 1, 2, h8, w8);
  DeviceTensor& motion = tensor("motion", 1, motion_dim, h8, w8);
  const ChannelSlice flow_slice = slice(motion, motion_dim - 2, 2);
  seq.copy(ws.init_coords.device.buffer, coords1.buffer, coords1.buffer.size());
  seq.copy(ws.init_flow.device.buffer, motion.buffer, 2 * plane8 * sizeof(float), 0,
           (motion_dim - 2) * plane8 * sizeof(float));

  DeviceTensor& corr = tensor("corr_features", 1, cfg.corr_channels(), h8, w8);
  DeviceTensor& zr = tensor("gru.zr", 1, 2 * cfg.hidden_dim, h8, w8);
  DeviceTensor& rh = tensor("gru.rh", 1, cfg.hidden_dim, h8, w8);
  DeviceTensor& q = tensor("gru.q", 1, cfg.hidden_dim, h8, w8);
  DeviceTensor& delta = tensor("delta", 1, 2, h8, w8);
  std::vector<DeviceTensor*> corr_feats;
  for (size_t i = 0; i < ub.corr_convs.size(); ++i)
    corr_feats.push_back(
        &tensor("motion.corr" + std::to_string(i), 1, ub.corr_convs[i].out_c, h8, w8));
  DeviceTensor& flo1 = tensor("motion.flow1", 1, ub.flow_conv1.out_c, h8, w8);
  DeviceTensor& flo2 = tensor("motion.flow2", 1, ub.flow_conv2.out_c, h8, w8);
  DeviceTensor& head = tensor("flow_head", 1, ub.flow_head1.out_c, h8, w8);
  const size_t hd_elems = cfg.hidden_dim * plane8;

  for (int it = 0; it < key.iterations; ++it) {
    seq.begin_label("iteration " + std::to_string(it + 1));
    if (mode == CorrMode::kVolume)
      corr_lookup_volume(ctx, seq, pyramid, coords1, cfg.corr_radius, all_of(corr));
    else
      corr_lookup_on_the_fly(ctx, seq, fmap1, pyramid, coords1, cfg.corr_radius, all_of(corr));

    // Motion encoder.
    const DeviceTensor* c = &corr;
    for (size_t i = 0; i < ub.corr_convs.size(); ++i) {
      conv2d(ctx, seq, ub.corr_convs[i], {all_of(*c)}, all_of(*corr_feats[i]));
      c = corr_feats[i];
    }
    conv2d(ctx, seq, ub.flow_conv1, {flow_slice}, all_of(flo1));
    conv2d(ctx, seq, ub.flow_conv2, {all_of(flo1)}, all_of(flo2));
    conv2d(ctx, seq, ub.motion_conv, {all_of(*c), all_of(flo2)}, slice(motion, 0, motion_dim - 2));

    // GRU over x = [context, motion].
    for (const auto& pass : ub.gru) {
      conv2d(ctx, seq, pass.zr, {all_of(hidden), all_of(context), all_of(motion)}, all_of(zr));
      multiply(ctx, seq, {&zr, hd_elems}, {&hidden, 0}, {&rh, 0}, hd_elems);
      conv2d(ctx, seq, pass.q, {all_of(rh), all_of(context), all_of(motion)}, all_of(q));
      gru_update(ctx, seq, {&zr, 0}, {&q, 0}, {&hidden, 0}, hd_elems);
    }

    // Flow head and coordinate update (which also refreshes the flow channels of `motion`).
    conv2d(ctx, seq, ub.flow_head1, {all_of(hidden)}, all_of(head));
    conv2d(ctx, seq, ub.flow_head2, {all_of(head)}, all_of(delta));
    update_coords(ctx, seq, delta, coords1, flow_slice);
    seq.end_label();
  }

  DeviceTensor& flow_low = ws.flow_low_out.device;
  seq.copy(motion.buffer, flow_low.buffer, 2 * plane8 * sizeof(float),
           (motion_dim - 2) * plane8 * sizeof(float), 0);
  copy_out(seq, ws.flow_low_out);

  if (key.full_resolution) {
    // The mask never feeds back into the loop, so it is computed once, after the last iteration.
    seq.begin_label("upsampling");
    DeviceTensor& flow_up = ws.flow_up_out.device;
    if (cfg.convex_upsampling) {
      const MaskHead& mh = model_->mask_head();
      DeviceTensor& m1 = tensor("mask.hidden", 1, mh.conv1.out_c, h8, w8);
      DeviceTensor& mask = tensor("mask", 1, mh.conv2.out_c, h8, w8);
      conv2d(ctx, seq, mh.conv1, {all_of(hidden)}, all_of(m1));
      conv2d(ctx, seq, mh.conv2, {all_of(m1)}, all_of(mask));
      convex_upsample(ctx, seq, flow_low, mask, flow_up);
    } else {
      bilinear_upsample8(ctx, seq, flow_low, flow_up);
    }
    seq.end_label();
    copy_out(seq, ws.flow_up_out);
  }
  seq.end();
  ws.recorded = key;
  ++recordings_;
}

// A one-shot command buffer that copies caller-owned device images into the image buffers,
// re-recorded every frame (the caller's buffers may change from frame to frame) without
// allocating once its region list has grown to the image height.
struct Estimator::DeviceIngest {
  rt::OwnedCommandPool pool;
  VkCommandBuffer cmd = VK_NULL_HANDLE;
  rt::OwnedFence fence;
  std::vector<VkBufferCopy> regions;

  explicit DeviceIngest(rt::Context& ctx) {
    VkDevice device = ctx.device();
    VkCommandPoolCreateInfo pci{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
    pci.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
    pci.queueFamilyIndex = ctx.queue_family();
    VkCommandPool raw_pool = VK_NULL_HANDLE;
    rt::vk_check(vkCreateCommandPool(device, &pci, nullptr, &raw_pool), "vkCreateCommandPool");
    pool = rt::own<VkCommandPool, vkDestroyCommandPool>(device, raw_pool);
    VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
    ai.commandPool = raw_pool;
    ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
    ai.commandBufferCount = 1;
    rt::vk_check(vkAllocateCommandBuffers(device, &ai, &cmd), "vkAllocateCommandBuffers");
    VkFenceCreateInfo fci{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
    VkFence raw_fence = VK_NULL_HANDLE;
    rt::vk_check(vkCreateFence(device, &fci, nullptr, &raw_fence), "vkCreateFence");
    fence = rt::own<VkFence, vkDestroyFence>(device, raw_fence);
  }
};

template <class Image>
void Estimator::validate(const Image& image1, const Image& image2,
                         const EstimateOptions& options) const {
  for (const Image* im : {&image1, &image2}) {
    if constexpr (std::is_same_v<Image, HostImage>) {
      if (!im->data) fail(ErrorCode::kInvalidArgument, "image data is null");
    } else {
      if (im->buffer == VK_NULL_HANDLE) fail(ErrorCode::kInvalidArgument, "image buffer is null");
    }
    if (im->width < kMinInputSide || im->height < kMinInputSide)
      fail(ErrorCode::kInvalidArgument,
           "image is " + std::to_string(im->width) + "x" + std::to_string(im->height) +
               "; RAFT needs at least " + std::to_string(kMinInputSide) + "x" +
               std::to_string(kMinInputSide) + " (smaller inputs make a 1-pixel pyramid level)");
    if (im->row_stride != 0 && im->row_stride < size_t(im->width) * 3)
      fail(ErrorCode::kInvalidArgument, "image row stride is smaller than width * 3");
  }
  if (image1.width != image2.width || image1.height != image2.height)
    fail(ErrorCode::kInvalidArgument,
         "the two images differ in size: " + std::to_string(image1.width) + "x" +
             std::to_string(image1.height) + " and " + std::to_string(image2.width) + "x" +
             std::to_string(image2.height));
  if (options.iterations < 1 || options.iterations > 1000)
    fail(ErrorCode::kInvalidArgument, "iterations must be between 1 and 1000");
}

void Estimator::check_target(const EstimateOptions& options, int height, int width,
                             const FlowTarget& out) const {
  const auto [low_w, low_h] = low_size(width, height);
  const int want_w = options.full_resolution ? width : low_w;
  const int want_h = options.full_resolution ? height : low_h;
  if (out.device_buffer) {
    const VkDeviceSize need = VkDeviceSize(want_w) * want_h * 2 * sizeof(float);
    if (out.device_size < need)
      fail(ErrorCode::kInvalidArgument, "output device buffer holds " +
                                            std::to_string(out.device_size) +
                                            " bytes; the flow needs " + std::to_string(need));
    if (out.width != want_w || out.height != want_h)
      fail(ErrorCode::kInvalidArgument, "output flow size mismatch");
    return;
  }
  if (!out.data) fail(ErrorCode::kInvalidArgument, "output flow memory is null");
  if (out.width != want_w || out.height != want_h)
    fail(ErrorCode::kInvalidArgument,
         "output flow is " + std::to_string(out.width) + "x" + std::to_string(out.height) +
             " but this call produces " + std::to_string(want_w) + "x" + std::to_string(want_h) +
             (options.full_resolution ? " (the input size)" : " (the padded size / 8)"));
  if (out.row_stride_floats != 0 && out.row_stride_floats < size_t(want_w) * 2)
    fail(ErrorCode::kInvalidArgument, "output row stride is smaller than width * 2 floats");
}

void Estimator::begin_frame(int height, int width, const EstimateOptions& options,
                            const RecordKey& key) {
  const CorrMode mode = resolve_corr_mode(height, width, options.corr);
  prepare(height, width, options, mode);
  Workspace& ws = *ws_;
  const size_t plane8 = size_t(ws.h8) * ws.w8;
  if (!options.flow_init.empty() && options.flow_init.size() != 2 * plane8)
    fail(ErrorCode::kInvalidArgument,
         "warm-start flow has " + std::to_string(options.flow_init.size()) +
             " values; expected 2 x " + std::to_string(ws.w8) + " x " + std::to_string(ws.h8));
  if (!ws.recorded || !(*ws.recorded == key)) record(key, mode);
  last_mode_ = mode;
  has_result_ = false;

  // The start state: coords1 = coords0 + flow_init, and the flow channels of the motion input.
  auto* coords = static_cast<float*>(ws.init_coords.host());
  auto* flow0 = static_cast<float*>(ws.init_flow.host());
  for (int y = 0; y < ws.h8; ++y)
    for (int x = 0; x < ws.w8; ++x) {
      const size_t p = size_t(y) * ws.w8 + x;
      const float u = options.flow_init.empty() ? 0.f : options.flow_init[2 * p];
      const float v = options.flow_init.empty() ? 0.f : options.flow_init[2 * p + 1];
      coords[p] = float(x) + u;
      coords[plane8 + p] = float(y) + v;
      flow0[p] = u;
      flow0[plane8 + p] = v;
    }
}

// The raw pixels into the image buffers: BGR swapped to RGB here, rows tightly packed.
void Estimator::write_host_images(const HostImage& image1, const HostImage& image2) {
  Workspace& ws = *ws_;
  const int h = ws.height, w = ws.width;
  for (int i = 0; i < 2; ++i) {
    const HostImage& im = i == 0 ? image1 : image2;
    const size_t stride = im.row_stride ? im.row_stride : size_t(w) * 3;
    auto* dst = static_cast<uint8_t*>(ws.image_bytes[i].host());
    for (int y = 0; y < h; ++y) {
      const uint8_t* src = im.data + y * stride;
      uint8_t* row = dst + size_t(y) * w * 3;
      if (!im.bgr) {
        std::memcpy(row, src, size_t(w) * 3);
      } else {
        for (int x = 0; x < w; ++x) {
          row[3 * x] = src[3 * x + 2];
          row[3 * x + 1] = src[3 * x + 1];
          row[3 * x + 2] = src[3 * x];
        }
      }
    }
  }
}

// Device to device: one copy region for packed rows, one per row otherwise.
void Estimator::copy_device_images(const DeviceImageSource& image1,
                                   const DeviceImageSource& image2) {
  rt::Context& ctx = model_->context();
  Workspace& ws = *ws_;
  if (!ingest_) ingest_ = std::make_unique<DeviceIngest>(ctx);
  DeviceIngest& in = *ingest_;
  const VkDeviceSize row_bytes = VkDeviceSize(ws.width) * 3;
  rt::vk_check(vkResetCommandBuffer(in.cmd, 0), "vkResetCommandBuffer");
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  rt::vk_check(vkBeginCommandBuffer(in.cmd, &bi), "vkBeginCommandBuffer");
  for (int i = 0; i < 2; ++i) {
    const DeviceImageSource& im = i == 0 ? image1 : image2;
    const VkDeviceSize stride = im.row_stride ? im.row_stride : row_bytes;
    const bool packed = stride == row_bytes;
    in.regions.resize(packed ? 1 : size_t(ws.height));
    if (packed) {
      in.regions[0] = {im.offset, 0, row_bytes * VkDeviceSize(ws.height)};
    } else {
      for (int y = 0; y < ws.height; ++y)
        in.regions[size_t(y)] = {im.offset + VkDeviceSize(y) * stride, VkDeviceSize(y) * row_bytes,
                                 row_bytes};
    }
    vkCmdCopyBuffer(in.cmd, im.buffer, ws.image_bytes[i].device.buffer.handle(),
                    uint32_t(in.regions.size()), in.regions.data());
  }
  // The sequence submitted next reads these bytes in its first kernels; a barrier orders
  // every later command on the queue, across submissions.
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_TRANSFER_READ_BIT;
  vkCmdPipelineBarrier(in.cmd, VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1,
                       &mb, 0, nullptr, 0, nullptr);
  rt::vk_check(vkEndCommandBuffer(in.cmd), "vkEndCommandBuffer");
  ctx.submit_and_wait(in.cmd, in.fence.get());
}

void Estimator::copy_result_to_device(const EstimateOptions& options, const FlowTarget& out) {
  rt::Context& ctx = model_->context();
  Workspace& ws = *ws_;
  if (!ingest_) ingest_ = std::make_unique<DeviceIngest>(ctx);
  DeviceIngest& in = *ingest_;
  rt::vk_check(vkResetCommandBuffer(in.cmd, 0), "vkResetCommandBuffer");
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  rt::vk_check(vkBeginCommandBuffer(in.cmd, &bi), "vkBeginCommandBuffer");
  const VkBuffer src = options.full_resolution ? ws.flow_up_out.device.buffer.handle()
                                               : ws.flow_low_out.device.buffer.handle();
  if (options.full_resolution) {
    // Crop the padding: one region per row of each plane.
    const VkDeviceSize row = VkDeviceSize(ws.width) * sizeof(float);
    const VkDeviceSize src_plane = VkDeviceSize(ws.padded_h) * ws.padded_w * sizeof(float);
    in.regions.resize(size_t(2) * ws.height);
    for (int c = 0; c < 2; ++c)
      for (int y = 0; y < ws.height; ++y)
        in.regions[size_t(c) * ws.height + y] = {
            c * src_plane +
                (VkDeviceSize(y + ws.pad.top) * ws.padded_w + ws.pad.left) * sizeof(float),
            out.device_offset + (VkDeviceSize(c) * ws.height + y) * row, row};
  } else {
    in.regions.assign(1, {0, out.device_offset, VkDeviceSize(2) * ws.h8 * ws.w8 * sizeof(float)});
  }
  // The recorded sequence has finished (it was waited for); make its writes visible to the copy.
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT;
  vkCmdPipelineBarrier(in.cmd,
                       VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
  vkCmdCopyBuffer(in.cmd, src, out.device_buffer, uint32_t(in.regions.size()), in.regions.data());
  rt::vk_check(vkEndCommandBuffer(in.cmd), "vkEndCommandBuffer");
  ctx.submit_and_wait(in.cmd, in.fence.get());
}

void Estimator::write_result(const EstimateOptions& options, const FlowTarget& out) const {
  const Workspace& ws = *ws_;
  const size_t stride = out.row_stride_floats ? out.row_stride_floats : size_t(out.width) * 2;
  if (options.full_resolution) {
    const auto* up = static_cast<const float*>(ws.flow_up_out.host());
    const size_t plane = size_t(ws.padded_h) * ws.padded_w;
    for (int y = 0; y < ws.height; ++y) {
      float* row = out.data + size_t(y) * stride;
      const size_t src = size_t(y + ws.pad.top) * ws.padded_w + ws.pad.left;
      for (int x = 0; x < ws.width; ++x) {
        row[2 * x] = up[src + x];
        row[2 * x + 1] = up[plane + src + x];
      }
    }
  } else {
    const auto* low = static_cast<const float*>(ws.flow_low_out.host());
    const size_t plane8 = size_t(ws.h8) * ws.w8;
    for (int y = 0; y < ws.h8; ++y) {
      float* row = out.data + size_t(y) * stride;
      for (int x = 0; x < ws.w8; ++x) {
        const size_t p = size_t(y) * ws.w8 + x;
        row[2 * x] = low[p];
        row[2 * x + 1] = low[plane8 + p];
      }
    }
  }
}

template <class Image, class Ingest>
Status Estimator::run_frame(const Image& image1, const Image& image2,
                            const EstimateOptions& options, const FlowTarget& out,
                            const RecordKey& key, Ingest&& ingest) {
  rt::AllocationScope scope(counts_);
  return capture([&] {
    validate(image1, image2, options);
    check_target(options, image1.height, image1.width, out);
    begin_frame(image1.height, image1.width, options, key);
    ingest();
    ws_->sequence->submit_and_wait();
    has_result_ = true;
    if (out.device_buffer)
      copy_result_to_device(options, out);
    else
      write_result(options, out);
  });
}

Status Estimator::estimate_into(const HostImage& image1, const HostImage& image2,
                                const EstimateOptions& options, const FlowTarget& out) {
  return run_frame(image1, image2, options, out,
                   RecordKey{options.iterations, options.full_resolution},
                   [&] { write_host_images(image1, image2); });
}

Status Estimator::estimate_into(const DeviceImageSource& image1, const DeviceImageSource& image2,
                                const EstimateOptions& options, const FlowTarget& out) {
  return run_frame(
      image1, image2, options, out,
      RecordKey{options.iterations, options.full_resolution, true, {image1.bgr, image2.bgr}},
      [&] { copy_device_images(image1, image2); });
}

Status Estimator::copy_flow_low(std::span<float> out) const {
  if (!ws_ || !has_result_)
    return Error{ErrorCode::kInvalidArgument, "no flow has been estimated yet"};
  const size_t plane8 = size_t(ws_->h8) * ws_->w8;
  if (out.size() != 2 * plane8)
    return Error{ErrorCode::kInvalidArgument, "low-resolution flow needs 2 x " +
                                                  std::to_string(ws_->w8) + " x " +
                                                  std::to_string(ws_->h8) + " floats"};
  const auto* low = static_cast<const float*>(ws_->flow_low_out.host());
  for (size_t p = 0; p < plane8; ++p) {
    out[2 * p] = low[p];
    out[2 * p + 1] = low[plane8 + p];
  }
  return {};
}

std::vector<rt::StageTiming> Estimator::timings() const {
  return ws_ ? ws_->sequence->timings() : std::vector<rt::StageTiming>{};
}

Result<FlowResult> Estimator::estimate(const HostImage& image1, const HostImage& image2,
                                       const EstimateOptions& options) {
  auto result = capture([&] {
    validate(image1, image2, options);
    FlowResult r;
    r.width = image1.width;
    r.height = image1.height;
    std::tie(r.low_width, r.low_height) = low_size(r.width, r.height);
    r.flow_low.resize(size_t(2) * r.low_width * r.low_height);
    if (options.full_resolution) r.flow.resize(size_t(2) * r.width * r.height);
    FlowTarget target{options.full_resolution ? r.flow.data() : r.flow_low.data(),
                      options.full_resolution ? r.width : r.low_width,
                      options.full_resolution ? r.height : r.low_height, 0};
    unwrap(estimate_into(image1, image2, options, target));
    unwrap(copy_flow_low(r.flow_low));
    r.corr_used = last_mode_;
    r.timings = timings();
    return r;
  });
  return result;
}

}  // namespace vkflow::raft
