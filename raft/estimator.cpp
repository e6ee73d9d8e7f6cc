#include "raft/estimator.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <tuple>
#include <type_traits>

#include "raft/raft.hpp"
#include "raft/workspace.hpp"
#include "runtime/transfer.hpp"

namespace vkflow::raft {

// 16-bit inputs are native-endian; the shader reads them little-endian.
static_assert(std::endian::native == std::endian::little,
              "16-bit inputs assume a little-endian host");

namespace {
// An image's bytes with its rows packed (the image buffers' layout).
size_t packed_bytes(PixelFormat format, int width, int height) {
  return row_bytes(format, width) * byte_rows(format, height);
}
}  // namespace

Pad padding_for(int height, int width, PaddingMode mode) {
  const int pad_h = (8 - height % 8) % 8, pad_w = (8 - width % 8) % 8;
  Pad p;
  p.left = pad_w / 2;
  p.right = pad_w - p.left;
  if (mode == PaddingMode::kKittiBottom) {
    p.top = 0;
    p.bottom = pad_h;
  } else {
    p.top = pad_h / 2;
    p.bottom = pad_h - p.top;
  }
  return p;
}

Estimator::Estimator(std::shared_ptr<const Model> model) : model_(std::move(model)) {}
Estimator::~Estimator() = default;

CorrelationMode Estimator::resolve_corr_mode(int height, int width,
                                             CorrelationMode requested) const {
  if (requested != CorrelationMode::kAuto) return requested;
  const int h8 = (height + 7) / 8, w8 = (width + 7) / 8;
  const auto& info = model_->context().info();
  const int dim = model_->config().feature_dim;
  const uint64_t bytes = CorrBlock::volume_bytes(
      h8, w8, CorrBlock::half_volume(info, h8, w8, dim, model_->precision()));
  // The device must hold the volume (one storage binding, or texel buffers), and all four
  // levels (≈ 4/3 of level 0) should leave most of the device's memory to everything else.
  const bool fits =
      CorrBlock::volume_fits(info, h8, w8, dim) &&
      (info.device_local_heap_bytes == 0 || bytes * 4 / 3 <= info.device_local_heap_bytes / 4);
  return fits ? CorrelationMode::kVolume : CorrelationMode::kOnTheFly;
}

void Estimator::prepare(int height, int width, const EstimateOptions& options, CorrelationMode mode,
                        size_t image_bytes) {
  rt::Context& ctx = model_->context();
  const Pad pad = padding_for(height, width, options.pad);
  if (ws_ && ws_->height == height && ws_->width == width && ws_->mode == mode && ws_->pad == pad &&
      ws_->image_capacity >= image_bytes)
    return;
  if (mode == CorrelationMode::kVolume) {
    const int h8 = (height + 7) / 8, w8 = (width + 7) / 8;
    const uint64_t bytes = CorrBlock::volume_bytes(h8, w8);
    const auto& info = ctx.info();
    if (!CorrBlock::volume_fits(info, h8, w8, model_->config().feature_dim))
      fail(ErrorCode::kTooLarge,
           "a " + std::to_string(width) + "x" + std::to_string(height) +
               " input needs a correlation volume of " + std::to_string(bytes >> 20) +
               " MiB but the device binds at most " +
               std::to_string(info.max_storage_buffer_range >> 20) + " MiB per buffer and " +
               std::to_string(info.max_texel_buffer_elements) + " values per texel buffer",
           ErrorHint::kUseOnTheFlyCorrelation);
  }
  has_result_ = has_backward_result_ = false;  // the old workspace's flow goes with it
  ws_ = Workspace::create(ctx, height, width, pad, mode, image_bytes);
  recorded_.reset();
}

// The forward pass between the host links' copies: in, the images (unless the device copies
// them) and the start state; out, the flow the host reads (the 1/8 flow only when it is the
// output: otherwise copy_flow_low reads it back on request).
void Estimator::record(const RecordKey& key, CorrelationMode mode) {
  Workspace& ws = *ws_;
  rt::Sequence& seq = *ws.sequence;
  Recorder rec{model_->context(), seq, ws};
  recorded_.reset();  // until the recording completes
  seq.begin(key.profile_dispatches);
  ws.begin_recording();
  if (!key.device_source)
    for (const HostLink& link : ws.image_bytes) link.record_copy_in(seq);
  ws.init_coords.record_copy_in(seq);
  ws.init_flow.record_copy_in(seq);
  ws.non_finite.record_copy_in(seq);
  if (key.backward) {
    const Workspace::Backward& back = ws.backward_links(model_->context());
    back.init_coords.record_copy_in(seq);
    back.init_flow.record_copy_in(seq);
  }
  ForwardSettings settings;
  settings.iterations = key.iterations;
  settings.corr = mode;
  settings.upsample = key.full_resolution;
  for (int i = 0; i < 2; ++i) settings.format[size_t(i)] = key.format[i];
  settings.backward = key.backward;
  settings.consistency_alpha = key.consistency_alpha;
  settings.consistency_beta = key.consistency_beta;
  record_forward(rec, *model_, settings);
  // Every result is checked on the device, whatever memory it goes to.
  count_non_finite(model_->context(), seq,
                   key.full_resolution ? ws.flow_up.device : ws.flow_low.device,
                   ws.non_finite.device, 0);
  if (key.backward)
    count_non_finite(
        model_->context(), seq,
        key.full_resolution ? ws.backward->flow_up.device : ws.backward->flow_low.device,
        ws.non_finite.device, 1);
  ws.non_finite.record_copy_out(seq);
  if (key.full_resolution)
    ws.flow_up.record_copy_out(seq);
  else
    ws.flow_low.record_copy_out(seq);
  if (key.backward) {
    const Workspace::Backward& back = *ws.backward;
    if (key.full_resolution) {
      back.flow_up.record_copy_out(seq);
      back.consistency.record_copy_out(seq);
    } else {
      back.flow_low.record_copy_out(seq);
    }
  }
  seq.end();
  recorded_ = key;
  ++recordings_;
}

rt::CopyBatch& Estimator::copies() {
  if (!copies_) copies_ = std::make_unique<rt::CopyBatch>(model_->context());
  return *copies_;
}

template <class Image>
void Estimator::validate(const Image& image1, const Image& image2,
                         const EstimateOptions& options) const {
  for (const Image* im : {&image1, &image2}) {
    if constexpr (std::is_same_v<Image, HostImage>) {
      if (!im->data) fail(ErrorCode::kInvalidArgument, "image data is null");
    } else {
      if (im->buffer == VK_NULL_HANDLE) fail(ErrorCode::kInvalidArgument, "image buffer is null");
    }
    unwrap(check_image_size(im->width, im->height));
    unwrap(check_image_layout(im->format, im->width, im->height, im->row_stride));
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

namespace {

// A pass's start state: coords1 = coords0 + flow_init, and the flow channels of the motion
// input (zero flow for a cold start).
void write_start(const HostLink& coords_link, const HostLink& flow_link, int w8, int h8,
                 std::span<const float> flow_init) {
  const size_t plane8 = size_t(w8) * h8;
  auto* coords = static_cast<float*>(coords_link.host());
  auto* flow0 = static_cast<float*>(flow_link.host());
  for (int y = 0; y < h8; ++y)
    for (int x = 0; x < w8; ++x) {
      const size_t p = size_t(y) * w8 + x;
      const float u = flow_init.empty() ? 0.f : flow_init[2 * p];
      const float v = flow_init.empty() ? 0.f : flow_init[2 * p + 1];
      coords[p] = float(x) + u;
      coords[plane8 + p] = float(y) + v;
      flow0[p] = u;
      flow0[plane8 + p] = v;
    }
}

}  // namespace

void Estimator::begin_frame(int height, int width, const EstimateOptions& options,
                            const RecordKey& frame_key) {
  RecordKey key = frame_key;
  key.profile_dispatches = options.profile_dispatches;
  const CorrelationMode mode = resolve_corr_mode(height, width, options.corr);
  prepare(height, width, options, mode,
          std::max(packed_bytes(key.format[0], width, height),
                   packed_bytes(key.format[1], width, height)));
  Workspace& ws = *ws_;
  const size_t plane8 = ws.plane8();
  for (const auto& [init, what] :
       {std::pair{options.flow_init, "warm-start flow"},
        std::pair{options.flow_init_backward, "backward warm-start flow"}})
    if (!init.empty() && init.size() != 2 * plane8)
      fail(ErrorCode::kInvalidArgument, std::string(what) + " has " + std::to_string(init.size()) +
                                            " values; expected 2 x " + std::to_string(ws.w8) +
                                            " x " + std::to_string(ws.h8));
  if (!key.backward && !options.flow_init_backward.empty())
    fail(ErrorCode::kInvalidArgument, "a backward warm start needs a bidirectional estimate");
  if (recorded_ != key) record(key, mode);
  last_mode_ = mode;
  has_result_ = has_backward_result_ = false;
  non_finite_[0] = non_finite_[1] = 0;
  std::memset(ws.non_finite.host(), 0, 2 * sizeof(uint32_t));
  write_start(ws.init_coords, ws.init_flow, ws.w8, ws.h8, options.flow_init);
  if (key.backward)
    write_start(ws.backward->init_coords, ws.backward->init_flow, ws.w8, ws.h8,
                options.flow_init_backward);
}

// The raw bytes into the image buffers, rows tightly packed; the shader converts the format.
void Estimator::write_host_images(const HostImage& image1, const HostImage& image2) {
  Workspace& ws = *ws_;
  for (int i = 0; i < 2; ++i) {
    const HostImage& im = i == 0 ? image1 : image2;
    const size_t row = row_bytes(im.format, ws.width);
    const size_t stride = im.row_stride ? im.row_stride : row;
    const size_t rows = byte_rows(im.format, ws.height);
    auto* dst = static_cast<uint8_t*>(ws.image_bytes[i].host());
    if (stride == row) {
      std::memcpy(dst, im.data, row * rows);
    } else {
      for (size_t y = 0; y < rows; ++y) std::memcpy(dst + y * row, im.data + y * stride, row);
    }
  }
}

// Device to device, rows packed on the way.
void Estimator::copy_device_images(const DeviceImageSource& image1,
                                   const DeviceImageSource& image2) {
  const Workspace& ws = *ws_;
  rt::CopyBatch& batch = copies();
  batch.begin();
  for (int i = 0; i < 2; ++i) {
    const DeviceImageSource& im = i == 0 ? image1 : image2;
    const VkDeviceSize row = row_bytes(im.format, ws.width);
    // NV12's U, V plane follows the Y plane at the same stride: one run of rows.
    batch.copy_rows(im.buffer, im.offset, im.row_stride ? im.row_stride : row,
                    ws.image_bytes[i].device.buffer.handle(), 0, row, row,
                    uint32_t(byte_rows(im.format, ws.height)));
  }
  batch.submit_and_wait();
}

// The result into the caller's buffer, planar; at full resolution without the padding.
void Estimator::copy_result_to_device(const EstimateOptions& options, const FlowTarget& out) {
  const Workspace& ws = *ws_;
  rt::CopyBatch& batch = copies();
  batch.begin();
  if (options.full_resolution) {
    const VkDeviceSize row = VkDeviceSize(ws.width) * sizeof(float);
    const VkDeviceSize src_row = VkDeviceSize(ws.padded_w) * sizeof(float);
    const VkDeviceSize src_plane = VkDeviceSize(ws.padded_h) * src_row;
    const VkDeviceSize first = VkDeviceSize(ws.pad.top) * src_row + ws.pad.left * sizeof(float);
    for (int c = 0; c < 2; ++c)
      batch.copy_rows(ws.flow_up.device.buffer.handle(), c * src_plane + first, src_row,
                      out.device_buffer, out.device_offset + c * ws.height * row, row, row,
                      uint32_t(ws.height));
  } else {
    batch.copy(ws.flow_low.device.buffer.handle(), out.device_buffer,
               VkDeviceSize(2) * ws.plane8() * sizeof(float), 0, out.device_offset);
  }
  batch.submit_and_wait();
}

void Estimator::write_result(const EstimateOptions& options, const FlowTarget& out) const {
  write_flow(options, ws_->flow_up.host(), ws_->flow_low.host(), out);
}

void Estimator::write_flow(const EstimateOptions& options, const void* flow_up,
                           const void* flow_low, const FlowTarget& out) const {
  const Workspace& ws = *ws_;
  const size_t stride = out.row_stride_floats ? out.row_stride_floats : size_t(out.width) * 2;
  if (options.full_resolution) {
    const auto* up = static_cast<const float*>(flow_up);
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
    const auto* low = static_cast<const float*>(flow_low);
    const size_t plane8 = ws.plane8();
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

void Estimator::check_non_finite(const EstimateOptions& options) {
  uint32_t counts[2];
  std::memcpy(counts, ws_->non_finite.host(), sizeof counts);
  non_finite_[0] = counts[0];
  non_finite_[1] = counts[1];
  if (options.allow_non_finite || counts[0] + uint64_t(counts[1]) == 0) return;
  std::string where = counts[0] ? std::to_string(counts[0]) + " in the flow" : "";
  if (counts[1])
    where += std::string(where.empty() ? "" : " and ") + std::to_string(counts[1]) +
             " in the backward flow";
  fail(ErrorCode::kNonFinite, "the estimate produced NaN or infinite values (" + where +
                                  "): the weights or the device computed no usable flow");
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
    check_non_finite(options);
    has_result_ = true;
    if (out.device_buffer)
      copy_result_to_device(options, out);
    else
      write_result(options, out);
  });
}

Status Estimator::estimate_into(const HostImage& image1, const HostImage& image2,
                                const EstimateOptions& options, const FlowTarget& out) {
  return run_frame(
      image1, image2, options, out,
      RecordKey{options.iterations, options.full_resolution, false, {image1.format, image2.format}},
      [&] { write_host_images(image1, image2); });
}

Status Estimator::estimate_into(const DeviceImageSource& image1, const DeviceImageSource& image2,
                                const EstimateOptions& options, const FlowTarget& out) {
  return run_frame(
      image1, image2, options, out,
      RecordKey{options.iterations, options.full_resolution, true, {image1.format, image2.format}},
      [&] { copy_device_images(image1, image2); });
}

template <class Image>
Status Estimator::run_bidirectional(const Image& image1, const Image& image2,
                                    const EstimateOptions& options, const FlowTarget& forward,
                                    const FlowTarget& backward, std::span<uint8_t> consistency) {
  if (forward.device_buffer || backward.device_buffer)
    return Error{ErrorCode::kInvalidArgument,
                 "a bidirectional estimate writes host memory only (no device buffer targets)"};
  const size_t pixels = size_t(std::max(image1.width, 0)) * std::max(image1.height, 0);
  if (options.full_resolution ? consistency.size() != pixels : !consistency.empty())
    return Error{ErrorCode::kInvalidArgument,
                 options.full_resolution
                     ? "the consistency mask needs width x height bytes"
                     : "there is no consistency mask at low resolution (pass an empty span)"};
  RecordKey key{options.iterations,
                options.full_resolution,
                std::is_same_v<Image, DeviceImageSource>,
                {image1.format, image2.format}};
  key.backward = true;
  key.consistency_alpha = options.consistency_alpha;
  key.consistency_beta = options.consistency_beta;
  const Status ran = run_frame(image1, image2, options, forward, key, [&] {
    check_target(options, image1.height, image1.width, backward);
    write_images(image1, image2);
  });
  if (!ran.ok()) return ran;
  has_backward_result_ = true;
  return capture([&] {
    const Workspace::Backward& back = *ws_->backward;
    write_flow(options, back.flow_up.host(), back.flow_low.host(), backward);
    if (!options.full_resolution) return;
    const auto* mask = static_cast<const float*>(back.consistency.host());
    for (size_t i = 0; i < pixels; ++i) consistency[i] = mask[i] > 0.5f ? 1 : 0;
  });
}

Status Estimator::estimate_bidirectional_into(const HostImage& image1, const HostImage& image2,
                                              const EstimateOptions& options,
                                              const FlowTarget& forward, const FlowTarget& backward,
                                              std::span<uint8_t> consistency) {
  return run_bidirectional(image1, image2, options, forward, backward, consistency);
}

Status Estimator::estimate_bidirectional_into(const DeviceImageSource& image1,
                                              const DeviceImageSource& image2,
                                              const EstimateOptions& options,
                                              const FlowTarget& forward, const FlowTarget& backward,
                                              std::span<uint8_t> consistency) {
  return run_bidirectional(image1, image2, options, forward, backward, consistency);
}

Status Estimator::copy_flow_low(std::span<float> out, Pass pass) {
  const bool backward = pass == Pass::kBackward;
  if (!ws_ || !(backward ? has_backward_result_ : has_result_))
    return Error{ErrorCode::kInvalidArgument, backward ? "the last estimate made no backward flow"
                                                       : "no flow has been estimated yet"};
  const Workspace& ws = *ws_;
  const size_t plane8 = ws.plane8();
  if (out.size() != 2 * plane8)
    return Error{ErrorCode::kInvalidArgument, "low-resolution flow needs 2 x " +
                                                  std::to_string(ws.w8) + " x " +
                                                  std::to_string(ws.h8) + " floats"};
  return capture([&] {
    // The sequence copies the 1/8 flow to the host only when it is the output.
    const HostLink& link = backward ? ws.backward->flow_low : ws.flow_low;
    if (!recorded_ || recorded_->full_resolution) link.read_back(copies());
    const auto* low = static_cast<const float*>(link.host());
    for (size_t p = 0; p < plane8; ++p) {
      out[2 * p] = low[p];
      out[2 * p + 1] = low[plane8 + p];
    }
  });
}

std::optional<std::pair<int, int>> Estimator::flow_low_size(Pass pass) const {
  if (!ws_ || !(pass == Pass::kBackward ? has_backward_result_ : has_result_)) return std::nullopt;
  return std::pair{ws_->w8, ws_->h8};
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
    if (options.full_resolution) unwrap(copy_flow_low(r.flow_low));
    r.corr_used = last_mode_;
    r.timings = timings();
    return r;
  });
  return result;
}

}  // namespace vkflow::raft
