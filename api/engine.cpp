// The C++ API over the RAFT estimator: Engine holds the context and the device model, Session
// one estimator with its warm-start state. Every entry point converts exceptions to values.
#include <dlfcn.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <map>
#include <system_error>
#include <variant>

#include "api/default_weights.hpp"
#include "raft/estimator.hpp"
#include "raft/model.hpp"
#include "raft/warm_start.hpp"
#include "raft/weights.hpp"
#include "runtime/context.hpp"
#include "runtime/memory.hpp"
#include "runtime/pipeline.hpp"
#include "vkflow/version.h"
#include "vkflow/vkflow.hpp"

namespace vkflow {

Version version() {
  return {VKFLOW_VERSION_MAJOR, VKFLOW_VERSION_MINOR, VKFLOW_VERSION_PATCH};
}
const char* version_string() {
  return VKFLOW_VERSION_STRING;
}

namespace {

DeviceDescription describe(const rt::DeviceInfo& info) {
  DeviceDescription d;
  d.index = info.index;
  d.name = info.name;
  d.uuid = info.uuid;
  d.is_cpu = info.is_cpu;
  d.max_storage_buffer_bytes = info.max_storage_buffer_range;
  d.device_memory_bytes = info.device_local_heap_bytes;
  d.summary = info.describe();
  d.type = info.type;
  d.api_version = info.api_version;
  d.driver_version = info.driver_version;
  d.max_texel_buffer_elements = info.max_texel_buffer_elements;
  d.max_memory_allocation_bytes = info.max_memory_allocation_size;
  d.max_compute_shared_memory_bytes = info.max_compute_shared_memory;
  d.subgroup_size = info.subgroup_size;
  d.timestamps_supported = info.timestamps_supported;
  d.storage_16bit = info.storage_16bit;
  d.driver_name = info.driver_name;
  d.driver_info = info.driver_info;
  for (const auto& heap : info.memory_heaps)
    d.memory_heaps.push_back({heap.bytes, heap.device_local});
  return d;
}

rt::ContextOptions context_options(const EngineOptions& options) {
  rt::ContextOptions o;
  o.device = options.device;
  o.validation = options.validation;
  o.device_memory_budget = options.device_memory_budget;
  o.fence_timeout_ms = options.fence_timeout_ms;
  if (options.persist_pipelines)  // default_pipeline_cache_dir() also honours the opt-out
    o.pipeline_cache_dir = options.pipeline_cache_dir.empty() ? rt::default_pipeline_cache_dir()
                                                              : options.pipeline_cache_dir;
  o.fault_injection.time_out_fence_wait = options.fault_injection.time_out_fence_wait;
  o.fault_injection.lose_device_at_submit = options.fault_injection.lose_device_at_submit;
  o.fault_injection.fail_allocation_at = options.fault_injection.fail_allocation_at;
  o.fault_injection.validation_message_after_submit =
      options.fault_injection.validation_message_after_submit;
  o.force_staging = options.fault_injection.force_staging;
  return o;
}

// The raft layer's options for a public call (the start flows and thresholds are the caller's).
raft::EstimateOptions to_raft(const EstimateOptions& options) {
  raft::EstimateOptions o;
  o.iterations = options.iterations;
  o.corr = options.correlation;
  o.pad = options.padding;
  o.full_resolution = options.resolution == OutputResolution::kFull;
  o.allow_non_finite = options.allow_non_finite;
  return o;
}

// An empty result of the size a call produces: the input size, or the padded size / 8.
Flow sized_flow(int width, int height, const EstimateOptions& options) {
  Flow flow;
  if (options.resolution == OutputResolution::kFull) {
    flow.width = width;
    flow.height = height;
  } else {
    std::tie(flow.width, flow.height) =
        raft::Estimator::low_size(std::max(width, 0), std::max(height, 0));
  }
  flow.uv.resize(size_t(2) * flow.width * flow.height);
  return flow;
}

raft::HostImage to_raft(const ImageView& image) {
  return {image.data, image.width, image.height, image.row_stride, image.format};
}

raft::DeviceImageSource to_raft(const DeviceImage& image) {
  return {image.buffer, image.offset, image.width, image.height, image.row_stride, image.format};
}

}  // namespace

Result<std::vector<DeviceDescription>> list_devices() {
  return capture([] {
    std::vector<DeviceDescription> out;
    for (const auto& info : unwrap(rt::enumerate_devices())) out.push_back(describe(info));
    return out;
  });
}

struct Engine::Impl {
  std::shared_ptr<rt::Context> context;
  std::shared_ptr<const raft::Model> model;
  Architecture architecture = Architecture::kSmall;
  DeviceDescription device;
  std::map<std::string, std::string> metadata;

  // The model's buffers may go with this engine: work that timed out must end first.
  ~Impl() {
    if (context) context->settle();
  }

  using WeightsSource = std::variant<std::filesystem::path, std::span<const uint8_t>>;

  // Every Engine::create ends here: the weights from a file or memory, a context on vkflow's
  // device or the caller's (`external`, may be null), and the model on it.
  static Result<std::shared_ptr<Engine>> create(const WeightsSource& source,
                                                const ExternalDevice* external,
                                                const EngineOptions& options) {
    return capture([&] {
      const raft::Weights weights = unwrap(std::visit(
          [&](const auto& from) { return raft::load_weights(from, options.expected_architecture); },
          source));
      auto impl = std::make_unique<Impl>();
      impl->context = unwrap(external ? rt::Context::create(*external, context_options(options))
                                      : rt::Context::create(context_options(options)));
      const uint64_t seen = impl->context->validation_message_count();
      impl->model = unwrap(raft::Model::create(impl->context, weights, options.precision));
      impl->context->check_validation(seen, "engine creation");
      impl->architecture = weights.arch;
      impl->device = describe(impl->context->info());
      impl->metadata = weights.metadata;
      return std::shared_ptr<Engine>(new Engine(std::move(impl)));
    });
  }
};

struct Session::Impl {
  explicit Impl(std::shared_ptr<const raft::Model> model)
      : context(model->context()), estimator(std::move(model)) {}
  // The estimator's buffers go after this body: work that timed out must end first.
  ~Impl() { context.settle(); }

  rt::Context& context;  // kept alive by the estimator's model
  raft::Estimator estimator;
  // Each direction carries its own flow to the next frame; the backward one only from one
  // bidirectional frame to the next.
  raft::WarmStart warm_start{raft::Pass::kForward}, warm_start_backward{raft::Pass::kBackward};
  uint64_t frames = 0;
  // Set for the length of a call: a second thread on the same session gets kBusy instead of
  // racing on its buffers and command buffers.
  std::atomic<bool> busy{false};

  class BusyGuard {
   public:
    explicit BusyGuard(std::atomic<bool>& busy) : busy_(busy) {
      if (busy_.exchange(true))
        fail(ErrorCode::kBusy, "session is in use by another thread (one thread at a time)");
      held_ = true;
    }
    ~BusyGuard() {
      if (held_) busy_.store(false);
    }
    BusyGuard(const BusyGuard&) = delete;
    BusyGuard& operator=(const BusyGuard&) = delete;

   private:
    std::atomic<bool>& busy_;
    bool held_ = false;
  };

  // Before a frame may touch (or reallocate) buffers: the device must be alive, and work that
  // timed out must have ended.
  void require_settled() {
    context.require_not_lost();
    if (context.has_unfinished_work())
      fail(ErrorCode::kTimeout,
           "the device is still running work that timed out earlier; retry later, or destroy "
           "the session or engine (which waits for it)");
  }

  template <class Image>
  Status run(const Image& image1, const Image& image2, const EstimateOptions& options,
             const FlowView& out) {
    return run(image1, image2, options,
               raft::FlowTarget{out.data, out.width, out.height, out.row_stride_floats});
  }
  template <class Image>
  Status run(const Image& image1, const Image& image2, const EstimateOptions& options,
             const DeviceFlowView& out) {
    raft::FlowTarget target;
    target.width = out.width;
    target.height = out.height;
    target.device_buffer = out.buffer;
    target.device_offset = out.offset;
    target.device_size = out.size;
    if (!out.buffer) return Error{ErrorCode::kInvalidArgument, "output device buffer is null"};
    return run(image1, image2, options, target);
  }
  template <class Image>
  Status run(const Image& image1, const Image& image2, const EstimateOptions& options,
             const raft::FlowTarget& out) {
    return capture([&] {
      const BusyGuard guard(busy);
      require_settled();
      const uint64_t seen = context.validation_message_count();
      raft::EstimateOptions o = to_raft(options);
      if (options.warm_start)
        o.flow_init = warm_start.next_start(estimator, image1.width, image1.height);
      unwrap(estimator.estimate_into(to_raft(image1), to_raft(image2), o, out));
      // A message means the flow may be wrong on some other driver: never a quiet success.
      context.check_validation(seen, "an estimate");
      warm_start.frame_done();
      warm_start_backward.reset();  // its flow is now a frame older than the next pair
      ++frames;
    });
  }

  template <class Image>
  Result<BidirectionalFlow> run_bidirectional(const Image& image1, const Image& image2,
                                              const EstimateOptions& options,
                                              const ConsistencyOptions& consistency) {
    return capture([&] {
      const BusyGuard guard(busy);
      require_settled();
      BidirectionalFlow out;
      out.forward = sized_flow(image1.width, image1.height, options);
      out.backward = sized_flow(image1.width, image1.height, options);
      raft::EstimateOptions o = to_raft(options);
      if (o.full_resolution) out.consistent.resize(size_t(out.forward.width) * out.forward.height);
      o.consistency_alpha = consistency.alpha;
      o.consistency_beta = consistency.beta;
      if (options.warm_start) {
        o.flow_init = warm_start.next_start(estimator, image1.width, image1.height);
        o.flow_init_backward =
            warm_start_backward.next_start(estimator, image1.width, image1.height);
      }
      auto target = [](Flow& f) { return raft::FlowTarget{f.uv.data(), f.width, f.height, 0}; };
      const uint64_t seen = context.validation_message_count();
      unwrap(estimator.estimate_bidirectional_into(to_raft(image1), to_raft(image2), o,
                                                   target(out.forward), target(out.backward),
                                                   out.consistent));
      context.check_validation(seen, "an estimate");
      warm_start.frame_done();
      warm_start_backward.frame_done();
      ++frames;
      out.forward.correlation_used = out.backward.correlation_used = estimator.last_corr_mode();
      out.forward.non_finite = estimator.non_finite(raft::Pass::kForward);
      out.backward.non_finite = estimator.non_finite(raft::Pass::kBackward);
      for (const auto& t : estimator.timings()) out.timings.push_back({t.label, t.milliseconds});
      return out;
    });
  }
};

Engine::Engine(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Engine::~Engine() = default;

namespace {

// Where a default model may lie besides $VKFLOW_WEIGHTS, in the order they are tried: the copy
// installed with the library, then the source tree's (builds that were never installed).
// The share/vkflow beside the binary this code was loaded from (libvkflow.so, or the program
// that linked the static library), so a relocated install finds its own copy.
std::optional<std::filesystem::path> weights_beside_this_binary() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&weights_beside_this_binary), &info) == 0 ||
      info.dli_fname == nullptr)
    return std::nullopt;
  std::error_code ec;
  const std::filesystem::path binary = std::filesystem::canonical(info.dli_fname, ec);
  if (ec) return std::nullopt;
  return binary.parent_path().parent_path() / "share" / "vkflow" / "default.safetensors";
}

std::vector<std::filesystem::path> default_weights_candidates() {
  std::vector<std::filesystem::path> candidates;
  if (auto beside = weights_beside_this_binary()) candidates.push_back(std::move(*beside));
#ifdef VKFLOW_DEFAULT_WEIGHTS
  candidates.emplace_back(VKFLOW_DEFAULT_WEIGHTS);
#endif
#ifdef VKFLOW_SOURCE_WEIGHTS
  candidates.emplace_back(VKFLOW_SOURCE_WEIGHTS);
#endif
  // The relocated and the configured copy are one file in an install that stayed put.
  candidates.erase(std::unique(candidates.begin(), candidates.end()), candidates.end());
  return candidates;
}

}  // namespace

Result<std::filesystem::path> api::find_default_weights(
    const char* variable, const std::vector<std::filesystem::path>& candidates) {
  return capture([&]() -> std::filesystem::path {
    std::error_code ec;
    // A path the user set is the answer or an error, never skipped for another model.
    if (variable && *variable) {
      const std::filesystem::path chosen(variable);
      if (!std::filesystem::is_regular_file(chosen, ec))
        fail(ErrorCode::kIo, "VKFLOW_WEIGHTS is " + chosen.string() + ", which is not a file",
             ErrorHint::kPassWeights);
      return chosen;
    }
    std::string looked;
    for (const auto& candidate : candidates) {
      if (std::filesystem::is_regular_file(candidate, ec)) return candidate;
      looked += "\n  " + candidate.string();
    }
    fail(ErrorCode::kIo,
         "no default model found (VKFLOW_WEIGHTS is unset; " +
             (looked.empty() ? std::string("this build knows no installed or source-tree copy")
                             : "looked at:" + looked) +
             ")",
         ErrorHint::kPassWeights);
  });
}

Result<std::filesystem::path> Engine::default_weights_path() {
  return api::find_default_weights(std::getenv("VKFLOW_WEIGHTS"), default_weights_candidates());
}

Result<std::shared_ptr<Engine>> Engine::create(const EngineOptions& options) {
  const Result<std::filesystem::path> weights = default_weights_path();
  if (!weights.ok()) return weights.error();
  return Impl::create(weights.value(), nullptr, options);
}

Result<std::shared_ptr<Engine>> Engine::create(const std::filesystem::path& weights,
                                               const EngineOptions& options) {
  return Impl::create(weights, nullptr, options);
}

Result<std::shared_ptr<Engine>> Engine::create(std::span<const uint8_t> weights,
                                               const EngineOptions& options) {
  return Impl::create(weights, nullptr, options);
}

Result<std::shared_ptr<Engine>> Engine::create(const std::filesystem::path& weights,
                                               const ExternalDevice& device,
                                               const EngineOptions& options) {
  return Impl::create(weights, &device, options);
}

Result<std::shared_ptr<Engine>> Engine::create(std::span<const uint8_t> weights,
                                               const ExternalDevice& device,
                                               const EngineOptions& options) {
  return Impl::create(weights, &device, options);
}

Architecture Engine::architecture() const {
  return impl_->architecture;
}
Precision Engine::precision() const {
  return impl_->model->precision();
}
const DeviceDescription& Engine::device() const {
  return impl_->device;
}

VulkanHandles Engine::vulkan_handles() const {
  const rt::Context& c = *impl_->context;
  return {c.instance(), c.physical_device(), c.device(), c.queue_family()};
}

std::string Engine::weights_metadata(const std::string& key) const {
  try {
    auto it = impl_->metadata.find(key);
    return it == impl_->metadata.end() ? std::string() : it->second;
  } catch (...) {
    return {};
  }
}

CorrelationMode Engine::resolve_correlation(int width, int height) const {
  const raft::Estimator probe(impl_->model);  // holds no buffers: just the device's limits
  return probe.resolve_corr_mode(height, width, CorrelationMode::kAuto);
}

uint64_t Engine::validation_message_count() const {
  return impl_->context->validation_message_count();
}

DeviceMemoryStats Engine::memory_stats() const {
  const rt::AllocatorStats s = impl_->context->allocator().stats();
  return {s.reserved_bytes, s.live_bytes, s.peak_live_bytes, s.device_memory_allocations};
}

Result<std::unique_ptr<Session>> Engine::create_session() {
  return capture([&] {
    impl_->context->require_not_lost();
    return std::unique_ptr<Session>(new Session(std::make_unique<Session::Impl>(impl_->model)));
  });
}

Result<WarmupReport> Engine::warmup(int width, int height, const EstimateOptions& options) {
  return capture([&] {
    if (width <= 0 || height <= 0)
      fail(ErrorCode::kInvalidArgument, "warm-up size " + std::to_string(width) + "x" +
                                            std::to_string(height) + " is not a picture size");
    // A smooth pattern moved by a pixel: any content compiles the same pipelines.
    const size_t row = static_cast<size_t>(width) * 3;
    std::vector<uint8_t> first(row * static_cast<size_t>(height)), second(first.size());
    for (int y = 0; y < height; ++y)
      for (size_t x = 0; x < row; ++x) {
        first[static_cast<size_t>(y) * row + x] = static_cast<uint8_t>((x / 3 * 7 + y * 5) & 0xff);
        second[static_cast<size_t>(y) * row + x] =
            static_cast<uint8_t>(((x / 3 + 1) * 7 + y * 5) & 0xff);
      }
    const ImageView image1{first.data(), width, height, row, PixelFormat::kRgb8};
    const ImageView image2{second.data(), width, height, row, PixelFormat::kRgb8};
    const auto start = std::chrono::steady_clock::now();
    auto session = unwrap(create_session());
    // A warm-started frame uses the same pipelines (the start is splatted on the host).
    (void)unwrap(session->estimate(image1, image2, options));
    session.reset();
    WarmupReport report;
    report.milliseconds =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    auto& pipelines = impl_->context->pipelines();
    report.pipelines = pipelines.size();
    report.pipeline_cache_file = pipelines.file();
    report.pipeline_cache_bytes = unwrap(pipelines.save());
    return report;
  });
}

Session::Session(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Session::~Session() = default;

Result<Flow> Session::estimate(const ImageView& image1, const ImageView& image2,
                               const EstimateOptions& options) {
  return capture([&] {
    Flow flow = sized_flow(image1.width, image1.height, options);
    unwrap(
        impl_->run(image1, image2, options, FlowView{flow.uv.data(), flow.width, flow.height, 0}));
    flow.correlation_used = impl_->estimator.last_corr_mode();
    flow.non_finite = impl_->estimator.non_finite();
    flow.timings = last_timings();
    return flow;
  });
}

Status Session::estimate_into(const ImageView& image1, const ImageView& image2,
                              const EstimateOptions& options, const FlowView& out) {
  return impl_->run(image1, image2, options, out);
}

Status Session::estimate_into(const DeviceImage& image1, const DeviceImage& image2,
                              const EstimateOptions& options, const FlowView& out) {
  return impl_->run(image1, image2, options, out);
}

Status Session::estimate_into(const ImageView& image1, const ImageView& image2,
                              const EstimateOptions& options, const DeviceFlowView& out) {
  return impl_->run(image1, image2, options, out);
}

Status Session::estimate_into(const DeviceImage& image1, const DeviceImage& image2,
                              const EstimateOptions& options, const DeviceFlowView& out) {
  return impl_->run(image1, image2, options, out);
}

Result<BidirectionalFlow> Session::estimate_bidirectional(const ImageView& image1,
                                                          const ImageView& image2,
                                                          const EstimateOptions& options,
                                                          const ConsistencyOptions& consistency) {
  return impl_->run_bidirectional(image1, image2, options, consistency);
}

Result<BidirectionalFlow> Session::estimate_bidirectional(const DeviceImage& image1,
                                                          const DeviceImage& image2,
                                                          const EstimateOptions& options,
                                                          const ConsistencyOptions& consistency) {
  return impl_->run_bidirectional(image1, image2, options, consistency);
}

uint64_t Session::last_non_finite() const {
  return impl_->estimator.non_finite(raft::Pass::kForward) +
         impl_->estimator.non_finite(raft::Pass::kBackward);
}

void Session::reset_warm_start() {
  // A call in flight on another thread owns the state; it is left alone then.
  if (impl_->busy.exchange(true)) return;
  impl_->warm_start.reset();
  impl_->warm_start_backward.reset();
  impl_->busy.store(false);
}

std::vector<StageTime> Session::last_timings() const {
  try {
    std::vector<StageTime> out;
    for (const auto& t : impl_->estimator.timings()) out.push_back({t.label, t.milliseconds});
    return out;
  } catch (...) {
    return {};
  }
}

SessionStats Session::stats() const {
  SessionStats s;
  s.frames = impl_->frames;
  s.device_allocations = impl_->estimator.allocation_counts().device_memory_allocations;
  s.buffers_created = impl_->estimator.allocation_counts().buffers_created;
  s.recordings = impl_->estimator.recordings();
  return s;
}

}  // namespace vkflow
