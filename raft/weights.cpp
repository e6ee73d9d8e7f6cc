#include "raft/weights.hpp"

#include <cmath>
#include <set>
#include <sstream>

#include "raft/safetensors.hpp"

namespace vkflow::raft {
namespace {

std::string model_name(Architecture arch) {
  return std::string("RAFT-") + to_string(arch);
}

Architecture arch_from_file(const st::File& file) {
  if (auto it = file.metadata.find("arch"); it != file.metadata.end()) {
    if (auto arch = parse_architecture(it->second)) return *arch;
    fail(ErrorCode::kFormat,
         "unknown arch '" + it->second + "' in __metadata__ (want large or small)");
  }
  // No metadata: the stem's width tells the architectures apart.
  const std::string stem = "feature_encoder.convnormrelu.0.weight";
  const st::Tensor* tensor = file.find(stem);
  if (tensor && !tensor->shape.empty())
    for (Architecture arch : all_archs())
      if (tensor->shape[0] == architecture(arch).feature_encoder.stem.out_c) return arch;
  fail(ErrorCode::kFormat, "cannot detect the RAFT architecture: no __metadata__ \"arch\" and " +
                               stem + (tensor ? " has an unknown shape" : " is missing"));
}

std::string value_string(float value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

// A NaN, an infinity or an absurd magnitude would otherwise load and give finite but wrong
// flow (or be masked by a later ReLU), so every value is checked before it is used.
void check_values(const std::string& name, std::span<const float> values) {
  const bool is_variance = name.ends_with(".running_var");
  // The message is built only for the value that fails: formatting it for each of a model's
  // million values cost half a second of every start.
  const auto where = [&](size_t i) {
    return "tensor '" + name + "' element " + std::to_string(i) + " is " + value_string(values[i]);
  };
  for (size_t i = 0; i < values.size(); ++i) {
    const float value = values[i];
    if (!std::isfinite(value)) fail(ErrorCode::kFormat, where(i) + ": weights must be finite");
    if (std::abs(value) > kMaxWeightMagnitude)
      fail(ErrorCode::kFormat,
           where(i) + ": weights must satisfy |w| <= " + value_string(kMaxWeightMagnitude));
    if (is_variance && value < 0.f)
      fail(ErrorCode::kFormat, where(i) + ": a batch-norm variance cannot be negative");
  }
}

void check_finite(const std::string& what, std::span<const float> values) {
  for (size_t i = 0; i < values.size(); ++i)
    if (!std::isfinite(values[i]))
      fail(ErrorCode::kFormat, what + ": element " + std::to_string(i) + " is " +
                                   value_string(values[i]) + ", not finite");
}

std::vector<float> read_floats(const st::File& file, const std::string& name) {
  const st::Tensor& tensor = file.tensors.at(name);
  if (tensor.dtype != st::DType::kF32 && tensor.dtype != st::DType::kF16)
    fail(ErrorCode::kFormat, "tensor '" + name + "' has dtype " + st::to_string(tensor.dtype) +
                                 "; weights must be F32 or F16");
  auto values = unwrap(st::to_float32(tensor, name));
  check_values(name, values);
  return values;
}

Weights build(const st::File& file, std::optional<Architecture> expected_arch) {
  if (auto it = file.metadata.find("format");
      it != file.metadata.end() && it->second != "vkflow-raft")
    fail(ErrorCode::kFormat, "__metadata__ format is '" + it->second + "', not 'vkflow-raft'");
  const Architecture arch = arch_from_file(file);
  if (expected_arch && *expected_arch != arch)
    fail(ErrorCode::kInvalidArgument, "weights are " + model_name(arch) + " but " +
                                          model_name(*expected_arch) + " was requested");

  const auto expected = expected_tensors(arch);
  for (const auto& [name, tensor] : file.tensors)
    if (!expected.contains(name))
      fail(ErrorCode::kFormat,
           "unknown tensor '" + name + "' (not part of " + model_name(arch) + ")");
  for (const auto& [name, shape] : expected) {
    const st::Tensor* tensor = file.find(name);
    if (!tensor) fail(ErrorCode::kFormat, "missing tensor '" + name + "' for " + model_name(arch));
    if (tensor->shape != shape)
      fail(ErrorCode::kFormat, "tensor '" + name + "' has shape " +
                                   st::shape_string(tensor->shape) + ", " + model_name(arch) +
                                   " needs " + st::shape_string(shape));
  }

  Weights weights;
  weights.arch = arch;
  weights.metadata = file.metadata;
  for (const auto& spec : expected_convs(arch)) {
    ConvLayer conv;
    conv.out_c = spec.out_c;
    conv.in_c = spec.in_c;
    conv.kh = spec.kh;
    conv.kw = spec.kw;
    conv.weight = read_floats(file, spec.name + ".weight");
    // A conv without a bias gets zeros, so batch norm has a bias to fold into.
    conv.bias = spec.bias ? read_floats(file, spec.name + ".bias")
                          : std::vector<float>(static_cast<size_t>(spec.out_c), 0.f);
    if (spec.norm == Norm::kBatch) {
      const auto gamma = read_floats(file, spec.batch_norm + ".weight");
      const auto beta = read_floats(file, spec.batch_norm + ".bias");
      const auto mean = read_floats(file, spec.batch_norm + ".running_mean");
      const auto var = read_floats(file, spec.batch_norm + ".running_var");
      unwrap(fold_batch_norm(conv, gamma, beta, mean, var));
      // Folding divides by sqrt(var + eps), so it may grow values past the stored bound
      // legitimately; only finiteness is required of the result.
      check_finite(spec.name + ".weight after folding " + spec.batch_norm, conv.weight);
      check_finite(spec.name + ".bias after folding " + spec.batch_norm, conv.bias);
    }
    weights.convs.emplace(spec.name, std::move(conv));
  }
  return weights;
}

}  // namespace

const ConvLayer* Weights::find(const std::string& name) const {
  auto it = convs.find(name);
  return it == convs.end() ? nullptr : &it->second;
}

size_t Weights::parameter_count() const {
  size_t count = 0;
  for (const auto& [name, conv] : convs) count += conv.weight.size() + conv.bias.size();
  return count;
}

std::map<std::string, std::vector<int64_t>> expected_tensors(Architecture arch) {
  std::map<std::string, std::vector<int64_t>> expected;
  for (const auto& conv : expected_convs(arch)) {
    expected[conv.name + ".weight"] = {conv.out_c, conv.in_c, conv.kh, conv.kw};
    if (conv.bias) expected[conv.name + ".bias"] = {conv.out_c};
    if (conv.norm == Norm::kBatch)
      for (const char* field : {"weight", "bias", "running_mean", "running_var"})
        expected[conv.batch_norm + "." + field] = {conv.out_c};
  }
  return expected;
}

Status fold_batch_norm(ConvLayer& conv, std::span<const float> gamma, std::span<const float> beta,
                       std::span<const float> mean, std::span<const float> var, float eps) {
  const size_t out_c = static_cast<size_t>(conv.out_c);
  if (gamma.size() != out_c || beta.size() != out_c || mean.size() != out_c ||
      var.size() != out_c || conv.bias.size() != out_c || out_c == 0 ||
      conv.weight.size() % out_c != 0)
    return Error{ErrorCode::kInvalidArgument,
                 "fold_batch_norm: batch-norm parameters do not match the conv's " +
                     std::to_string(conv.out_c) + " output channels"};
  const size_t per_output = conv.weight.size() / out_c;
  for (size_t o = 0; o < out_c; ++o) {
    // Double precision so the folded layer is as close as float allows to conv + BN.
    const double scale = double{gamma[o]} / std::sqrt(double{var[o]} + double{eps});
    for (size_t i = 0; i < per_output; ++i) {
      float& w = conv.weight[o * per_output + i];
      w = static_cast<float>(double{w} * scale);
    }
    conv.bias[o] =
        static_cast<float>((double{conv.bias[o]} - double{mean[o]}) * scale + double{beta[o]});
  }
  return {};
}

Result<Weights> load_weights(std::span<const uint8_t> bytes, std::optional<Architecture> expected) {
  auto file = st::read_safetensors(bytes);
  if (!file.ok()) return file.error();
  return capture([&] { return build(file.value(), expected); });
}

Result<Weights> load_weights(const std::filesystem::path& path,
                             std::optional<Architecture> expected) {
  auto file = st::read_safetensors(path);
  if (!file.ok()) return file.error();
  auto weights = capture([&] { return build(file.value(), expected); });
  if (!weights.ok())
    return Error{weights.error().code, path.filename().string() + ": " + weights.error().message,
                 weights.error().hint};
  return weights;
}

}  // namespace vkflow::raft
