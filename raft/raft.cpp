#include "raft/raft.hpp"

#include <string>

#include "raft/encoder.hpp"
#include "raft/update_block.hpp"
#include "raft/upsample.hpp"

namespace vkflow::raft {
namespace {

// Image `i`'s bytes as a padded float image in [-1, 1] (RAFT's 2 * (image / 255) - 1).
DeviceTensor& normalized_image(Recorder& rec, int i, PixelFormat format) {
  Workspace& ws = rec.ws;
  DeviceTensor& image = rec.tensor("image" + std::to_string(i + 1), 1, 3, ws.padded_h, ws.padded_w);
  const ImageUpload bytes{&ws.image_bytes[i].device.buffer,
                          uint32_t(ws.height),
                          uint32_t(ws.width),
                          uint32_t(row_bytes(format, ws.width)),
                          0,
                          format};
  prepare_image(rec.ctx, rec.seq, bytes, ws.pad, image, 0);
  return image;
}

// One direction's start state (written by the host) and results.
struct RefinePass {
  const HostLink* init_coords;
  const HostLink* init_flow;
  DeviceTensor* flow_low;
  DeviceTensor* flow_up;
};

// From the context encoder's output and the two feature maps to the flow from the first map's
// image to the second's: context split, correlation pyramid, the updates and the upsampling.
// Labels get `label_prefix` (the backward pass's are "backward ...").
void refine(Recorder& rec, const Model& model, const ForwardSettings& settings,
            const DeviceTensor& fmap1, const DeviceTensor& fmap2, const DeviceTensor& cnet,
            const RefinePass& out, const std::string& label_prefix = "") {
  const ModelConfig& cfg = model.config();
  Workspace& ws = rec.ws;
  rt::Sequence& seq = rec.seq;
  const int h8 = ws.h8, w8 = ws.w8;
  const size_t plane8 = ws.plane8();

  // net, inp = split(cnet): hidden = tanh(first hidden_dim channels), context = relu(the rest).
  DeviceTensor& hidden = rec.tensor("hidden", 1, cfg.hidden_dim, h8, w8);
  DeviceTensor& context = rec.tensor("context", 1, cfg.context_dim, h8, w8);
  tanh_of(rec.ctx, seq, {&cnet, 0}, {&hidden, 0}, cfg.hidden_dim * plane8);
  relu_of(rec.ctx, seq, {&cnet, cfg.hidden_dim * plane8}, {&context, 0}, cfg.context_dim * plane8);

  seq.begin_label(label_prefix + "correlation");
  const CorrBlock corr_fn(rec, settings.corr, model.precision(), fmap1, fmap2, cfg.corr_levels,
                          cfg.corr_radius);
  seq.end_label();

  // coords1 = coords0 + flow_init, and the update block's flow input = flow_init.
  UpdateBlockRecorder update_block(rec, model.update_block(), cfg);
  DeviceTensor& coords1 = rec.tensor("coords1", 1, 2, h8, w8);
  DeviceTensor& corr = rec.tensor("corr_features", 1, cfg.corr_channels(), h8, w8);
  const ChannelSlice flow = update_block.flow();
  const uint64_t flow_bytes = 2 * plane8 * sizeof(float);
  const uint64_t flow_offset = uint64_t(flow.offset) * plane8 * sizeof(float);
  seq.copy(out.init_coords->device.buffer, coords1.buffer, coords1.buffer.size());
  seq.copy(out.init_flow->device.buffer, flow.tensor->buffer, flow_bytes, 0, flow_offset);

  for (int it = 0; it < settings.iterations; ++it) {
    seq.begin_label(label_prefix + "iteration " + std::to_string(it + 1));
    corr_fn.lookup(coords1, all_of(corr));
    const DeviceTensor& delta = update_block.record(hidden, context, corr);
    // coords1 += delta, which also refreshes the update block's flow input.
    update_coords(rec.ctx, seq, delta, coords1, flow);
    seq.end_label();
  }

  DeviceTensor& flow_low = *out.flow_low;
  seq.copy(flow.tensor->buffer, flow_low.buffer, flow_bytes, flow_offset, 0);
  if (settings.upsample) {
    seq.begin_label(label_prefix + "upsampling");
    record_upsampling(rec, model, hidden, flow_low, *out.flow_up);
    seq.end_label();
  }
}

}  // namespace

void record_forward(Recorder& rec, const Model& model, const ForwardSettings& settings) {
  Workspace& ws = rec.ws;
  rt::Sequence& seq = rec.seq;

  // Feature encoder on each image, context encoder on image 1. The feature encoder runs once
  // per image rather than on a batch of two, and all three runs share their temporaries (the
  // two encoders have the same stages): a third of the encoders' memory, which dominates at
  // large sizes, and every buffer under the binding limit at full HD fisheye sizes
  // (RAFT-large's stem output at 1280×966 is 151 MiB for two images, past lavapipe's 128 MiB).
  const bool half = model.precision() == Precision::kFp16;
  seq.begin_label("encoders");
  const DeviceTensor& image1 = normalized_image(rec, 0, settings.format[0]);
  const DeviceTensor& image2 = normalized_image(rec, 1, settings.format[1]);
  const DeviceTensor& fmap1 =
      record_encoder(rec, model.feature_encoder(), image1, "encoder", "fmap1", half);
  const DeviceTensor& fmap2 =
      record_encoder(rec, model.feature_encoder(), image2, "encoder", "fmap2", half);
  const DeviceTensor& cnet =
      record_encoder(rec, model.context_encoder(), image1, "encoder", "cnet.out", half);
  seq.end_label();

  const RefinePass forward{&ws.init_coords, &ws.init_flow, &ws.flow_low.device, &ws.flow_up.device};
  refine(rec, model, settings, fmap1, fmap2, cnet, forward);
  if (!settings.backward) return;

  // The backward flow is RAFT on the swapped pair: the feature maps are reused, the context
  // encoder runs on image 2, and the correlation is rebuilt from (fmap2, fmap1) (the volume is
  // the transpose of the forward one, but its pyramid pools the other image's axes). The same
  // kernels on the same data make it bitwise what a forward call on (image2, image1) gives.
  Workspace::Backward& back = ws.backward_links(rec.ctx);
  seq.begin_label("backward encoders");
  const DeviceTensor& cnet2 =
      record_encoder(rec, model.context_encoder(), image2, "encoder", "cnet.out", half);
  seq.end_label();
  refine(rec, model, settings, fmap2, fmap1, cnet2,
         {&back.init_coords, &back.init_flow, &back.flow_low.device, &back.flow_up.device},
         "backward ");
  if (settings.upsample) {
    seq.begin_label("consistency");
    consistency_mask(rec.ctx, seq, ws.flow_up.device, back.flow_up.device, ws.pad,
                     settings.consistency_alpha, settings.consistency_beta,
                     back.consistency.device);
    seq.end_label();
  }
}

}  // namespace vkflow::raft
