// RAFT inference for one stream of image pairs: owns the per-size workspace (device buffers
// and the recorded forward pass, raft/raft.hpp) and reuses it for every following frame of the
// same size. Per frame it checks the inputs, writes them, submits and hands back the result.
#pragma once

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "raft/corr_block.hpp"
#include "raft/model.hpp"
#include "runtime/sequence.hpp"

namespace vkflow::rt {
class CopyBatch;
}

namespace vkflow::raft {

struct Workspace;

// The two directions of a bidirectional estimate: image 1 to image 2, and back.
enum class Pass { kForward, kBackward };

struct EstimateOptions {
  int iterations = 12;
  CorrelationMode corr = CorrelationMode::kAuto;
  PaddingMode pad = PaddingMode::kCentered;
  bool full_resolution = true;  // false: skip the upsampling, return the 1/8 flow only
  // Warm start: the low-resolution flow (interleaved u, v on the padded 1/8 grid), or empty.
  std::span<const float> flow_init;
  // estimate_bidirectional_into only: the backward pass's warm start, or empty.
  std::span<const float> flow_init_backward;
  // A flow with NaN or infinite values fails the call with kNonFinite unless this is set;
  // non_finite() then says how many there were.
  bool allow_non_finite = false;
  // estimate_bidirectional_into's thresholds of the forward-backward check.
  float consistency_alpha = 0.01f, consistency_beta = 0.5f;
  // Diagnostics: time every dispatch on its own (timings gain "dispatch <shader>" entries).
  bool profile_dispatches = false;
};

// An image in host memory in any PixelFormat; the device converts it to RGB.
struct HostImage {
  const uint8_t* data = nullptr;
  int width = 0, height = 0;
  size_t row_stride = 0;  // bytes; 0 = row_bytes(format, width)
  PixelFormat format = PixelFormat::kRgb8;
};

// An image in any PixelFormat in a caller-owned device buffer created with
// VK_BUFFER_USAGE_TRANSFER_SRC_BIT on the estimator's device. It is copied on the device.
struct DeviceImageSource {
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceSize offset = 0;
  int width = 0, height = 0;
  size_t row_stride = 0;  // bytes; 0 = row_bytes(format, width)
  PixelFormat format = PixelFormat::kRgb8;
};

// Caller memory for one result: interleaved (u, v) floats, rows `row_stride_floats` apart
// (0 = width * 2). Full resolution: the input size; low resolution: low_size() of it.
struct FlowTarget {
  float* data = nullptr;
  int width = 0, height = 0;
  size_t row_stride_floats = 0;
  // Or a caller-owned device buffer (VK_BUFFER_USAGE_TRANSFER_DST_BIT, on the estimator's
  // device) of at least device_size bytes from device_offset: the flow is copied there on the
  // device, planar (the u plane, then the v plane, width × height floats each); data unused.
  VkBuffer device_buffer = VK_NULL_HANDLE;
  VkDeviceSize device_offset = 0, device_size = 0;
};

struct FlowResult {
  int width = 0, height = 0;  // the input size
  std::vector<float> flow;    // interleaved u, v, height × width (empty if !full_resolution)
  int low_width = 0, low_height = 0;
  std::vector<float> flow_low;  // interleaved u, v on the padded 1/8 grid
  CorrelationMode corr_used = CorrelationMode::kVolume;
  std::vector<rt::StageTiming> timings;  // GPU milliseconds per stage
};

// Padding to a multiple of 8 by edge replication: centred (extra row/column at the
// bottom/right) or, for KITTI, all rows at the bottom.
Pad padding_for(int height, int width, PaddingMode mode);

class Estimator {
 public:
  explicit Estimator(std::shared_ptr<const Model> model);
  ~Estimator();
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;

  Result<FlowResult> estimate(const HostImage& image1, const HostImage& image2,
                              const EstimateOptions& options = {});

  // The same, written into caller memory. Once a size and options have been seen, these
  // allocate nothing on the host or the device.
  Status estimate_into(const HostImage& image1, const HostImage& image2,
                       const EstimateOptions& options, const FlowTarget& out);
  Status estimate_into(const DeviceImageSource& image1, const DeviceImageSource& image2,
                       const EstimateOptions& options, const FlowTarget& out);
  // Forward and backward flow in one submission sharing the feature encoder (raft/raft.hpp),
  // into host memory; at full resolution also the consistency mask, width × height bytes, 1 =
  // consistent, 0 = inconsistent or leaving the image (empty span at low resolution). Each
  // pass starts from its own warm start (options.flow_init, options.flow_init_backward).
  Status estimate_bidirectional_into(const HostImage& image1, const HostImage& image2,
                                     const EstimateOptions& options, const FlowTarget& forward,
                                     const FlowTarget& backward, std::span<uint8_t> consistency);
  Status estimate_bidirectional_into(const DeviceImageSource& image1,
                                     const DeviceImageSource& image2,
                                     const EstimateOptions& options, const FlowTarget& forward,
                                     const FlowTarget& backward, std::span<uint8_t> consistency);

  // The padded 1/8 grid RAFT iterates on, for an input size: {width, height}.
  static std::pair<int, int> low_size(int width, int height) {
    return {(width + 7) / 8, (height + 7) / 8};
  }
  // The low-resolution flow of the last successful call, interleaved (u, v), into `out`
  // (2 × low width × low height floats). kInvalidArgument if the size differs or no call ran
  // (for the backward pass: if the last call was not bidirectional). The flow is read off the
  // device only here (or when the call's output was that flow).
  Status copy_flow_low(std::span<float> out, Pass pass = Pass::kForward);
  // The 1/8 grid of the last successful call's flow ({width, height}), if it is still held.
  std::optional<std::pair<int, int>> flow_low_size(Pass pass = Pass::kForward) const;
  // GPU milliseconds per stage of the last call.
  std::vector<rt::StageTiming> timings() const;
  // Allocations made by this estimator (buffers and device memory blocks), and recordings.
  const rt::AllocationCounts& allocation_counts() const { return counts_; }
  uint64_t recordings() const { return recordings_; }
  CorrelationMode last_corr_mode() const { return last_mode_; }
  // NaN and infinite values in the last call's flow (the padded grid), by pass; 0 before any.
  uint64_t non_finite(Pass pass = Pass::kForward) const {
    return non_finite_[pass == Pass::kBackward ? 1 : 0];
  }

  // Which correlation mode `auto` picks for an input size on this device.
  CorrelationMode resolve_corr_mode(int height, int width, CorrelationMode requested) const;
  const Model& model() const { return *model_; }

 private:
  // What a recorded sequence depends on besides the size: a change re-records.
  struct RecordKey {
    int iterations = -1;
    bool full_resolution = true;
    bool device_source = false;  // images copied on the device, not written by the host
    PixelFormat format[2] = {PixelFormat::kRgb8, PixelFormat::kRgb8};  // converted on the device
    bool backward = false;
    float consistency_alpha = 0.f, consistency_beta = 0.f;
    bool profile_dispatches = false;
    bool operator==(const RecordKey&) const = default;
  };
  template <class Image>
  void validate(const Image& image1, const Image& image2, const EstimateOptions& options) const;
  // Sizes the workspace and records the sequence when needed; fills the warm-start state.
  void begin_frame(int height, int width, const EstimateOptions& options, const RecordKey& key);
  // image_bytes: the larger of the two images' packed sizes, which the image buffers must hold.
  void prepare(int height, int width, const EstimateOptions& options, CorrelationMode mode,
               size_t image_bytes);
  void record(const RecordKey& key, CorrelationMode mode);
  rt::CopyBatch& copies();
  void write_host_images(const HostImage& image1, const HostImage& image2);
  void write_images(const HostImage& image1, const HostImage& image2) {
    write_host_images(image1, image2);
  }
  void write_images(const DeviceImageSource& image1, const DeviceImageSource& image2) {
    copy_device_images(image1, image2);
  }
  template <class Image>
  Status run_bidirectional(const Image& image1, const Image& image2, const EstimateOptions& options,
                           const FlowTarget& forward, const FlowTarget& backward,
                           std::span<uint8_t> consistency);
  void copy_device_images(const DeviceImageSource& image1, const DeviceImageSource& image2);
  // One frame: checks, (re)recording, the inputs (`ingest`), the submit and the result.
  template <class Image, class Ingest>
  Status run_frame(const Image& image1, const Image& image2, const EstimateOptions& options,
                   const FlowTarget& out, const RecordKey& key, Ingest&& ingest);
  void write_result(const EstimateOptions& options, const FlowTarget& out) const;
  void write_flow(const EstimateOptions& options, const void* flow_up, const void* flow_low,
                  const FlowTarget& out) const;
  void copy_result_to_device(const EstimateOptions& options, const FlowTarget& out);
  void check_target(const EstimateOptions& options, int height, int width,
                    const FlowTarget& out) const;

  std::shared_ptr<const Model> model_;
  std::unique_ptr<Workspace> ws_;
  std::optional<RecordKey> recorded_;  // what ws_'s sequence holds
  // Copies outside the recorded sequence (device images in, device outputs and read-backs out);
  // made at first use.
  std::unique_ptr<rt::CopyBatch> copies_;
  rt::AllocationCounts counts_;
  uint64_t recordings_ = 0;
  CorrelationMode last_mode_ = CorrelationMode::kVolume;
  bool has_result_ = false;
  bool has_backward_result_ = false;  // the last successful call was bidirectional
  uint64_t non_finite_[2] = {0, 0};
  // After a submission: the counts, and kNonFinite unless the options allow them.
  void check_non_finite(const EstimateOptions& options);
};

}  // namespace vkflow::raft
