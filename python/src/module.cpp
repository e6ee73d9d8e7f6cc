// The extension module vkflow._vkflow: pybind11 bindings over the public C++ API
// (include/vkflow/vkflow.hpp) and the io library (include/vkflow/io.hpp), nothing internal.
// The Python layer (python/vkflow/*.py) picks the PixelFormat from a numpy array's dtype and
// shape (and quantises float input to 8 bits); this file hands the array's bytes to the C++ API
// as they are, in that format, and accepts only what the C++ API accepts.
//
// Errors: every Result / Status that is not ok becomes vkflow.Error (python/vkflow/_error.py)
// carrying the library's ErrorCode and ErrorHint.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <cstring>
#include <optional>
#include <string>

#include "vkflow/io.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/golden.hpp"
#include "vkflow/vkflow.hpp"

namespace py = pybind11;

namespace {

// Thrown inside the bindings, translated to vkflow.Error at the boundary.
struct PythonError {
  vkflow::Error error;
};

[[noreturn]] void raise(vkflow::Error error) {
  throw PythonError{std::move(error)};
}

void check(const vkflow::Status& status) {
  if (!status.ok()) raise(status.error());
}

template <class T>
T take(vkflow::Result<T> result) {
  if (!result.ok()) raise(result.error());
  return std::move(result).value();
}

[[noreturn]] void invalid(const std::string& message) {
  raise(vkflow::Error{vkflow::ErrorCode::kInvalidArgument, message});
}

using Bytes = py::array_t<uint8_t, py::array::c_style>;
using Floats = py::array_t<float, py::array::c_style>;

std::string shape_text(const py::array& array) {
  std::string text = "(";
  for (py::ssize_t i = 0; i < array.ndim(); ++i) {
    if (i) text += ", ";
    text += std::to_string(array.shape(i));
  }
  text += array.ndim() == 1 ? ",)" : ")";
  return text;
}

int side(py::ssize_t extent, const char* what) {
  if (extent > (1 << 30)) invalid(std::string(what) + " is too large");
  return static_cast<int>(extent);
}

// The engine's view of an image array in `format`, without a copy: H x W x 3 (RGB, BGR) or
// H x W (gray) of uint8 or uint16 elements with packed pixels (rows may be padded), or for NV12
// a (H + H/2) x W uint8 array (the Y rows, then the interleaved U, V rows).
vkflow::ImageView image_view(const py::array& image, vkflow::PixelFormat format, const char* name) {
  using vkflow::PixelFormat;
  const bool sixteen_bit = format == PixelFormat::kRgb16 || format == PixelFormat::kBgr16 ||
                           format == PixelFormat::kGray16;
  const bool three_channels = format == PixelFormat::kRgb8 || format == PixelFormat::kBgr8 ||
                              format == PixelFormat::kRgb16 || format == PixelFormat::kBgr16;
  const py::ssize_t element = sixteen_bit ? 2 : 1;
  const bool right_dtype = sixteen_bit ? py::isinstance<py::array_t<uint16_t>>(image)
                                       : py::isinstance<py::array_t<uint8_t>>(image);
  const std::string what = std::string(name) + " (" + vkflow::to_string(format) + ")";
  if (!right_dtype)
    invalid(what + " must be " + (sixteen_bit ? "uint16" : "uint8") + ", got " +
            std::string(py::str(image.dtype())));
  if (three_channels ? image.ndim() != 3 || image.shape(2) != 3 : image.ndim() != 2)
    invalid(what + " must be " + (three_channels ? "H x W x 3" : "two-dimensional") +
            ", got shape " + shape_text(image));
  const py::ssize_t pixel = three_channels ? 3 * element : element;
  if (image.strides(1) != pixel || (three_channels && image.strides(2) != element) ||
      image.strides(0) < image.shape(1) * pixel)
    invalid(what + " must have packed pixels and increasing rows");
  vkflow::ImageView view;
  view.data = static_cast<const uint8_t*>(image.data());
  view.width = side(image.shape(1), name);
  view.height = side(image.shape(0), name);
  if (format == PixelFormat::kNv12) {
    // The library checks that width and height are even; the rows must split into Y and UV.
    if (image.shape(0) % 3 != 0)
      invalid(what + " must have H + H/2 rows (the Y plane, then the U, V plane), got " +
              std::to_string(image.shape(0)));
    view.height = side(image.shape(0) / 3 * 2, name);
  }
  view.row_stride = static_cast<size_t>(image.strides(0));
  view.format = format;
  return view;
}

// The size of the flow a call returns: the input's, or the padded size / 8.
std::pair<int, int> output_size(const vkflow::ImageView& image,
                                vkflow::OutputResolution resolution) {
  if (resolution == vkflow::OutputResolution::kFull) return {image.width, image.height};
  return {(image.width + 7) / 8, (image.height + 7) / 8};
}

Floats flow_copy(const vkflow::Flow& flow) {
  Floats out({py::ssize_t{flow.height}, py::ssize_t{flow.width}, py::ssize_t{2}});
  std::memcpy(out.mutable_data(), flow.uv.data(), flow.uv.size() * sizeof(float));
  return out;
}

// H x W x 2 float32 (u, v) (+ an optional H x W validity mask) as an io::FlowField.
vkflow::io::FlowField flow_field(const Floats& flow, const std::optional<Bytes>& valid) {
  if (flow.ndim() != 3 || flow.shape(2) != 2)
    invalid("flow must be H x W x 2 float32, got shape " + shape_text(flow));
  vkflow::io::FlowField field = vkflow::io::make_flow_field(side(flow.shape(1), "flow width"),
                                                            side(flow.shape(0), "flow height"));
  std::memcpy(field.uv.data(), flow.data(), field.uv.size() * sizeof(float));
  if (valid) {
    if (valid->ndim() != 2 || valid->shape(0) != flow.shape(0) || valid->shape(1) != flow.shape(1))
      invalid("valid must be H x W like the flow, got shape " + shape_text(*valid));
    for (size_t i = 0; i < field.valid.size(); ++i) field.valid[i] = valid->data()[i] ? 1 : 0;
  }
  return field;
}

Floats flow_array(const vkflow::io::FlowField& field) {
  Floats flow({py::ssize_t{field.height}, py::ssize_t{field.width}, py::ssize_t{2}});
  std::memcpy(flow.mutable_data(), field.uv.data(), field.uv.size() * sizeof(float));
  return flow;
}

py::array_t<bool> valid_array(const vkflow::io::FlowField& field) {
  py::array_t<bool> valid({py::ssize_t{field.height}, py::ssize_t{field.width}});
  bool* out = valid.mutable_data();
  for (size_t i = 0; i < field.valid.size(); ++i) out[i] = field.valid[i] != 0;
  return valid;
}

py::tuple flow_and_valid(const vkflow::io::FlowField& field) {
  return py::make_tuple(flow_array(field), valid_array(field));
}

Bytes image_array(const vkflow::io::Image& image) {
  Bytes out({py::ssize_t{image.height}, py::ssize_t{image.width}, py::ssize_t{3}});
  std::memcpy(out.mutable_data(), image.rgb.data(), image.rgb.size());
  return out;
}

vkflow::io::Image rgb_image(const Bytes& image) {
  const vkflow::ImageView view = image_view(image, vkflow::PixelFormat::kRgb8, "image");
  vkflow::io::Image out = vkflow::io::make_image(view.width, view.height);
  std::memcpy(out.rgb.data(), image.data(), out.rgb.size());
  return out;
}

py::dict device_dict(const vkflow::DeviceDescription& device) {
  py::dict d;
  d["index"] = device.index;
  d["name"] = device.name;
  d["uuid"] = device.uuid;
  d["is_cpu"] = device.is_cpu;
  d["max_storage_buffer_bytes"] = device.max_storage_buffer_bytes;
  d["device_memory_bytes"] = device.device_memory_bytes;
  d["summary"] = device.summary;
  d["type"] = vkflow::device_type_name(device.type);
  d["api_version"] = device.api_version;
  d["driver_version"] = device.driver_version;
  d["max_texel_buffer_elements"] = device.max_texel_buffer_elements;
  d["max_memory_allocation_bytes"] = device.max_memory_allocation_bytes;
  d["max_compute_shared_memory_bytes"] = device.max_compute_shared_memory_bytes;
  d["subgroup_size"] = device.subgroup_size;
  d["timestamps_supported"] = device.timestamps_supported;
  d["storage_16bit"] = device.storage_16bit;
  d["driver_name"] = device.driver_name;
  d["driver_info"] = device.driver_info;
  py::list heaps;
  for (const auto& heap : device.memory_heaps) {
    py::dict h;
    h["bytes"] = heap.bytes;
    h["device_local"] = heap.device_local;
    heaps.append(h);
  }
  d["memory_heaps"] = heaps;
  return d;
}

// The engine and its options for sessions; the Python Engine class wraps this.
struct EngineHandle {
  std::shared_ptr<vkflow::Engine> engine;
};

struct SessionHandle {
  std::unique_ptr<vkflow::Session> session;
};

EngineHandle create_engine(const std::optional<std::filesystem::path>& weights,
                           const std::string& device, bool validation,
                           uint64_t device_memory_budget,
                           std::optional<vkflow::Architecture> expected_architecture,
                           vkflow::Precision precision) {
  vkflow::EngineOptions options;
  options.precision = precision;
  options.device = device;
  options.validation = validation;
  options.device_memory_budget = device_memory_budget;
  options.expected_architecture = expected_architecture;
  py::gil_scoped_release unlocked;
  return {
      take(weights ? vkflow::Engine::create(*weights, options) : vkflow::Engine::create(options))};
}

// One estimate into a new H x W x 2 (or low-resolution) float32 array.
Floats estimate(SessionHandle& handle, const py::array& image1, const py::array& image2,
                vkflow::PixelFormat format, const vkflow::EstimateOptions& options) {
  const vkflow::ImageView view1 = image_view(image1, format, "img1");
  const vkflow::ImageView view2 = image_view(image2, format, "img2");
  // Sizes are the library's to check (same size, at least kMinImageSide); the output is
  // allocated from image 1's size and the library refuses a mismatch.
  const auto [width, height] = output_size(view1, options.resolution);
  Floats flow({py::ssize_t{height}, py::ssize_t{width}, py::ssize_t{2}});
  vkflow::FlowView out;
  out.data = flow.mutable_data();
  out.width = width;
  out.height = height;
  vkflow::Status status;
  {
    py::gil_scoped_release unlocked;
    status = handle.session->estimate_into(view1, view2, options, out);
  }
  check(status);
  return flow;
}

// Session::estimate_bidirectional: (forward, backward, consistent), the mask an H x W bool
// array at full resolution and None at low resolution.
py::tuple estimate_bidirectional(SessionHandle& handle, const py::array& image1,
                                 const py::array& image2, vkflow::PixelFormat format,
                                 const vkflow::EstimateOptions& options, float alpha, float beta) {
  const vkflow::ImageView view1 = image_view(image1, format, "img1");
  const vkflow::ImageView view2 = image_view(image2, format, "img2");
  vkflow::Result<vkflow::BidirectionalFlow> both = vkflow::Error{vkflow::ErrorCode::kInternal, ""};
  {
    py::gil_scoped_release unlocked;
    both = handle.session->estimate_bidirectional(view1, view2, options, {alpha, beta});
  }
  const vkflow::BidirectionalFlow result = take(std::move(both));
  py::object mask = py::none();
  if (!result.consistent.empty()) {
    py::array_t<bool> consistent(
        {py::ssize_t{result.forward.height}, py::ssize_t{result.forward.width}});
    bool* out = consistent.mutable_data();
    for (size_t i = 0; i < result.consistent.size(); ++i) out[i] = result.consistent[i] != 0;
    mask = consistent;
  }
  return py::make_tuple(flow_copy(result.forward), flow_copy(result.backward), mask);
}

// vkflow.golden: the io library's recordings (vkflow/io/golden.hpp), driven as `vkflow golden`
// drives them. Inputs cross as (name, H x W x 3 uint8 RGB, H x W x 3 uint8 RGB) tuples.
py::list golden_record(const std::filesystem::path& dir, const std::filesystem::path& weights,
                       const std::string& device, bool validation,
                       const std::optional<std::vector<py::tuple>>& inputs,
                       const vkflow::EstimateOptions& options) {
  std::vector<vkflow::io::GoldenInput> cases;
  if (!inputs) {
    cases = vkflow::io::golden_synthetic_inputs();
  } else {
    for (const py::tuple& input : *inputs) {
      if (input.size() != 3) invalid("each input is (name, img1, img2)");
      cases.push_back({input[0].cast<std::string>(), rgb_image(input[1].cast<Bytes>()),
                       rgb_image(input[2].cast<Bytes>())});
    }
  }
  std::vector<vkflow::io::GoldenRecordedOutput> recorded;
  {
    py::gil_scoped_release unlocked;
    const std::vector<uint8_t> bytes = take(vkflow::io::read_file_bytes(weights));
    vkflow::EngineOptions engine_options;
    engine_options.device = device;
    engine_options.validation = validation;
    const auto engine = take(vkflow::Engine::create(weights, engine_options));
    const auto session = take(engine->create_session());
    recorded = take(vkflow::io::record_golden(dir, *engine, *session, bytes, cases, options));
  }
  py::list out;
  for (const auto& r : recorded) {
    py::dict d;
    d["case"] = r.case_name;
    d["output"] = r.output;
    d["width"] = r.width;
    d["height"] = r.height;
    out.append(d);
  }
  return out;
}

py::dict golden_check(const std::filesystem::path& dir, double tolerance, const std::string& device,
                      bool validation) {
  std::string recorded_on, checked_on;
  std::vector<vkflow::io::GoldenOutputCheck> checks;
  {
    py::gil_scoped_release unlocked;
    // Every case is read and checked before the device is opened, as `vkflow golden check`.
    const vkflow::io::GoldenRecording recording = take(vkflow::io::read_golden(dir));
    vkflow::EngineOptions engine_options;
    engine_options.device = device;
    engine_options.validation = validation;
    engine_options.expected_architecture = recording.architecture;
    const auto engine = take(vkflow::Engine::create(recording.weights_file, engine_options));
    const auto session = take(engine->create_session());
    checks = take(vkflow::io::check_golden(recording, *session, tolerance));
    recorded_on = recording.recorded_on;
    checked_on = engine->device().name;
  }
  py::list outputs;
  bool passed = true;
  for (const auto& c : checks) {
    py::dict d;
    d["case"] = c.case_name;
    d["output"] = c.output;
    d["width"] = c.width;
    d["height"] = c.height;
    d["recorded_width"] = c.recorded_width;
    d["recorded_height"] = c.recorded_height;
    d["max_difference"] = c.max_difference;
    d["mean_difference"] = c.mean_difference;
    d["ok"] = c.ok;
    outputs.append(d);
    passed = passed && c.ok;
  }
  py::dict report;
  report["recorded_on"] = recorded_on;
  report["device"] = checked_on;
  report["tolerance"] = tolerance;
  report["outputs"] = outputs;
  report["passed"] = passed;
  return report;
}

}  // namespace

PYBIND11_MODULE(_vkflow, m) {
  m.doc() = "vkflow's C++ API and io library (use the vkflow package, not this module)";

  py::enum_<vkflow::ErrorCode>(m, "ErrorCode")
      .value("kInvalidArgument", vkflow::ErrorCode::kInvalidArgument)
      .value("kNoVulkan", vkflow::ErrorCode::kNoVulkan)
      .value("kNoDevice", vkflow::ErrorCode::kNoDevice)
      .value("kNoComputeQueue", vkflow::ErrorCode::kNoComputeQueue)
      .value("kOutOfDeviceMemory", vkflow::ErrorCode::kOutOfDeviceMemory)
      .value("kOutOfHostMemory", vkflow::ErrorCode::kOutOfHostMemory)
      .value("kDeviceLost", vkflow::ErrorCode::kDeviceLost)
      .value("kTooLarge", vkflow::ErrorCode::kTooLarge)
      .value("kIo", vkflow::ErrorCode::kIo)
      .value("kFormat", vkflow::ErrorCode::kFormat)
      .value("kUnsupported", vkflow::ErrorCode::kUnsupported)
      .value("kValidation", vkflow::ErrorCode::kValidation)
      .value("kInternal", vkflow::ErrorCode::kInternal)
      .value("kTimeout", vkflow::ErrorCode::kTimeout)
      .value("kBusy", vkflow::ErrorCode::kBusy)
      .value("kInvalidHandle", vkflow::ErrorCode::kInvalidHandle)
      .value("kNonFinite", vkflow::ErrorCode::kNonFinite);
  py::enum_<vkflow::ErrorHint>(m, "ErrorHint")
      .value("kNone", vkflow::ErrorHint::kNone)
      .value("kUseOnTheFlyCorrelation", vkflow::ErrorHint::kUseOnTheFlyCorrelation)
      .value("kPassWeights", vkflow::ErrorHint::kPassWeights)
      .value("kConvertCheckpoint", vkflow::ErrorHint::kConvertCheckpoint);
  m.def(
      "describe", [](vkflow::ErrorCode code) { return std::string(vkflow::to_string(code)); },
      "The library's one-word description of an ErrorCode.");

  // vkflow.Error is defined in Python (so Python code can raise it too); looked up per error.
  py::register_exception_translator([](std::exception_ptr thrown) {
    try {
      if (thrown) std::rethrow_exception(thrown);
    } catch (const PythonError& e) {
      const py::object error_class = py::module_::import("vkflow._error").attr("Error");
      const py::object error =
          error_class(py::cast(e.error.code), e.error.message, py::cast(e.error.hint));
      PyErr_SetObject(error_class.ptr(), error.ptr());
    }
  });

  m.def("version", [] { return std::string(vkflow::version_string()); });
  m.attr("min_image_side") = vkflow::kMinImageSide;
  m.def("list_devices", [] {
    py::list devices;
    for (const auto& device : take(vkflow::list_devices())) devices.append(device_dict(device));
    return devices;
  });
  m.def("default_weights_path", [] { return take(vkflow::Engine::default_weights_path()); });

  py::enum_<vkflow::Architecture>(m, "Architecture")
      .value("small", vkflow::Architecture::kSmall)
      .value("large", vkflow::Architecture::kLarge);
  py::enum_<vkflow::CorrelationMode>(m, "CorrelationMode")
      .value("auto", vkflow::CorrelationMode::kAuto)
      .value("volume", vkflow::CorrelationMode::kVolume)
      .value("onthefly", vkflow::CorrelationMode::kOnTheFly);
  py::enum_<vkflow::Precision>(m, "Precision")
      .value("fp32", vkflow::Precision::kFp32)
      .value("fp16", vkflow::Precision::kFp16);
  py::enum_<vkflow::PaddingMode>(m, "PaddingMode")
      .value("centered", vkflow::PaddingMode::kCentered)
      .value("kitti", vkflow::PaddingMode::kKittiBottom);
  py::enum_<vkflow::PixelFormat>(m, "PixelFormat")
      .value("rgb", vkflow::PixelFormat::kRgb8)
      .value("bgr", vkflow::PixelFormat::kBgr8)
      .value("gray", vkflow::PixelFormat::kGray8)
      .value("rgb16", vkflow::PixelFormat::kRgb16)
      .value("bgr16", vkflow::PixelFormat::kBgr16)
      .value("gray16", vkflow::PixelFormat::kGray16)
      .value("nv12", vkflow::PixelFormat::kNv12);
  py::enum_<vkflow::OutputResolution>(m, "OutputResolution")
      .value("full", vkflow::OutputResolution::kFull)
      .value("low", vkflow::OutputResolution::kLow);

  py::class_<vkflow::EstimateOptions>(m, "EstimateOptions")
      .def(py::init<>())
      .def_readwrite("iterations", &vkflow::EstimateOptions::iterations)
      .def_readwrite("correlation", &vkflow::EstimateOptions::correlation)
      .def_readwrite("padding", &vkflow::EstimateOptions::padding)
      .def_readwrite("resolution", &vkflow::EstimateOptions::resolution)
      .def_readwrite("warm_start", &vkflow::EstimateOptions::warm_start);

  py::class_<EngineHandle>(m, "Engine")
      .def(py::init(&create_engine), py::arg("weights"), py::arg("device"), py::arg("validation"),
           py::arg("device_memory_budget"), py::arg("expected_architecture"), py::arg("precision"))
      .def_property_readonly("precision",
                             [](const EngineHandle& h) { return h.engine->precision(); })
      .def_property_readonly("architecture",
                             [](const EngineHandle& h) { return h.engine->architecture(); })
      .def_property_readonly("device",
                             [](const EngineHandle& h) { return device_dict(h.engine->device()); })
      .def("weights_metadata",
           [](const EngineHandle& h, const std::string& key) {
             return h.engine->weights_metadata(key);
           })
      .def("resolve_correlation",
           [](const EngineHandle& h, int width, int height) {
             return h.engine->resolve_correlation(width, height);
           })
      .def("memory_stats",
           [](const EngineHandle& h) {
             const vkflow::DeviceMemoryStats memory = h.engine->memory_stats();
             py::dict d;
             d["reserved_bytes"] = memory.reserved_bytes;
             d["live_bytes"] = memory.live_bytes;
             d["peak_live_bytes"] = memory.peak_live_bytes;
             d["allocations"] = memory.allocations;
             return d;
           })
      .def("create_session",
           [](EngineHandle& h) { return SessionHandle{take(h.engine->create_session())}; });

  py::class_<SessionHandle>(m, "Session")
      .def("estimate", &estimate, py::arg("image1"), py::arg("image2"), py::arg("format"),
           py::arg("options"))
      .def("estimate_bidirectional", &estimate_bidirectional, py::arg("image1"), py::arg("image2"),
           py::arg("format"), py::arg("options"), py::arg("alpha"), py::arg("beta"))
      .def("last_timings",
           [](const SessionHandle& h) {
             py::list stages;
             for (const auto& stage : h.session->last_timings())
               stages.append(py::make_tuple(stage.label, stage.milliseconds));
             return stages;
           })
      .def("reset_warm_start", [](SessionHandle& h) { h.session->reset_warm_start(); })
      .def("stats", [](const SessionHandle& h) {
        const vkflow::SessionStats s = h.session->stats();
        py::dict d;
        d["frames"] = s.frames;
        d["device_allocations"] = s.device_allocations;
        d["buffers_created"] = s.buffers_created;
        d["recordings"] = s.recordings;
        return d;
      });

  py::module_ golden = m.def_submodule("golden", "golden recordings (vkflow/io/golden.hpp)");
  golden.def("record", &golden_record, py::arg("dir"), py::arg("weights"), py::arg("device"),
             py::arg("validation"), py::arg("inputs"), py::arg("options"));
  golden.def("check", &golden_check, py::arg("dir"), py::arg("tolerance"), py::arg("device"),
             py::arg("validation"));
  golden.attr("default_tolerance") = vkflow::io::kGoldenDefaultTolerance;

  // The io library. Flow fields cross as (H x W x 2 float32, H x W bool valid).
  py::module_ io = m.def_submodule("io", "libvkflow_io: flow files, colour coding, metrics");
  namespace vio = vkflow::io;
  io.def("read_flo",
         [](const std::filesystem::path& p) { return flow_and_valid(take(vio::read_flo(p))); });
  io.def("read_pfm",
         [](const std::filesystem::path& p) { return flow_and_valid(take(vio::read_pfm(p))); });
  io.def("read_kitti_png", [](const std::filesystem::path& p) {
    return flow_and_valid(take(vio::read_kitti_png(p)));
  });
  io.def("read_flow",
         [](const std::filesystem::path& p) { return flow_and_valid(take(vio::read_flow(p))); });
  io.def("write_flo",
         [](const std::filesystem::path& p, const Floats& flow, const std::optional<Bytes>& valid) {
           check(vio::write_flo(p, flow_field(flow, valid)));
         });
  io.def("write_pfm",
         [](const std::filesystem::path& p, const Floats& flow, const std::optional<Bytes>& valid) {
           check(vio::write_pfm(p, flow_field(flow, valid)));
         });
  io.def("write_kitti_png",
         [](const std::filesystem::path& p, const Floats& flow, const std::optional<Bytes>& valid) {
           check(vio::write_kitti_png(p, flow_field(flow, valid)));
         });
  io.def("write_flow",
         [](const std::filesystem::path& p, const Floats& flow, const std::optional<Bytes>& valid) {
           check(vio::write_flow(p, flow_field(flow, valid)));
         });
  io.def("read_image",
         [](const std::filesystem::path& p) { return image_array(take(vio::read_image(p))); });
  io.def("write_png", [](const std::filesystem::path& p, const Bytes& image) {
    check(vio::write_png(p, rgb_image(image)));
  });
  io.def("flow_to_color", [](const Floats& flow, const std::optional<Bytes>& valid,
                             std::optional<float> max_radius) {
    return image_array(vio::flow_to_color(flow_field(flow, valid), max_radius));
  });
  io.def("max_flow_radius", [](const Floats& flow, const std::optional<Bytes>& valid) {
    return vio::max_flow_radius(flow_field(flow, valid));
  });
  io.def("evaluate_flow",
         [](const Floats& estimate, const Floats& ground_truth, const std::optional<Bytes>& valid) {
           const vio::FlowMetrics metrics = take(vio::evaluate_flow(
               flow_field(estimate, std::nullopt), flow_field(ground_truth, valid)));
           py::dict d;
           d["epe"] = metrics.epe;
           d["px1"] = metrics.px1;
           d["px3"] = metrics.px3;
           d["px5"] = metrics.px5;
           d["fl_all"] = metrics.fl_all;
           d["valid_pixels"] = metrics.valid_pixels;
           return d;
         });
}
