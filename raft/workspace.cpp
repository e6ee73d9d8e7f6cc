#include "raft/workspace.hpp"

namespace vkflow::raft {

HostLink HostLink::create(rt::Context& ctx, int n, int c, int h, int w, const std::string& name) {
  HostLink link;
  link.device = make_tensor(ctx, n, c, h, w, name);
  if (!link.device.buffer.mapped())
    link.staging = ctx.allocator().create(link.device.buffer.size(), rt::MemoryKind::kStaging,
                                          name + ".staging");
  return link;
}

void HostLink::record_copy_in(rt::Sequence& seq) const {
  if (staging.valid()) seq.copy(staging, device.buffer, device.buffer.size());
}

void HostLink::record_copy_out(rt::Sequence& seq) const {
  if (staging.valid()) seq.copy(device.buffer, staging, device.buffer.size());
}

void HostLink::read_back(rt::CopyBatch& batch) const {
  if (!staging.valid()) return;
  batch.begin();
  batch.copy(device.buffer.handle(), staging.handle(), device.buffer.size());
  batch.submit_and_wait();
}

std::unique_ptr<Workspace> Workspace::create(rt::Context& ctx, int height, int width, Pad pad,
                                             CorrelationMode mode, size_t image_bytes) {
  auto ws = std::make_unique<Workspace>();
  ws->height = height;
  ws->width = width;
  ws->mode = mode;
  ws->pad = pad;
  ws->padded_h = height + pad.top + pad.bottom;
  ws->padded_w = width + pad.left + pad.right;
  ws->h8 = ws->padded_h / 8;
  ws->w8 = ws->padded_w / 8;
  const int words = int((image_bytes + 3) / 4);
  ws->image_capacity = size_t(words) * 4;
  for (int i = 0; i < 2; ++i)
    ws->image_bytes[i] =
        HostLink::create(ctx, 1, 1, 1, words, "image" + std::to_string(i + 1) + ".bytes");
  ws->init_coords = HostLink::create(ctx, 1, 2, ws->h8, ws->w8, "coords1.init");
  ws->init_flow = HostLink::create(ctx, 1, 2, ws->h8, ws->w8, "flow.init");
  ws->non_finite = HostLink::create(ctx, 1, 1, 1, 2, "non_finite");
  ws->flow_low = HostLink::create(ctx, 1, 2, ws->h8, ws->w8, "flow_low");
  ws->flow_up = HostLink::create(ctx, 1, 2, ws->padded_h, ws->padded_w, "flow_up");
  ws->sequence = std::make_unique<rt::Sequence>(ctx);
  return ws;
}

DeviceTensor& Workspace::tensor(rt::Context& ctx, const std::string& name, int n, int c, int h,
                                int w, rt::MemoryKind kind, bool half) {
  auto it = tensors.find(name);
  const bool used_in_recording = !recorded.insert(name).second;
  if (it != tensors.end()) {
    const DeviceTensor& t = it->second;
    if (t.n == n && t.c == c && t.h == h && t.w == w && t.half == half) return it->second;
    if (used_in_recording)
      fail(ErrorCode::kInternal,
           "tensor '" + name + "' asked for with two shapes or precisions in one recording");
    tensors.erase(it);
  }
  return tensors.emplace(name, make_tensor(ctx, n, c, h, w, name, kind, half)).first->second;
}

Workspace::Backward& Workspace::backward_links(rt::Context& ctx) {
  if (!backward) {
    auto b = std::make_unique<Backward>();
    b->init_coords = HostLink::create(ctx, 1, 2, h8, w8, "backward.coords1.init");
    b->init_flow = HostLink::create(ctx, 1, 2, h8, w8, "backward.flow.init");
    b->flow_low = HostLink::create(ctx, 1, 2, h8, w8, "backward.flow_low");
    b->flow_up = HostLink::create(ctx, 1, 2, padded_h, padded_w, "backward.flow_up");
    b->consistency = HostLink::create(ctx, 1, 1, height, width, "consistency");
    backward = std::move(b);
  }
  return *backward;
}

}  // namespace vkflow::raft
