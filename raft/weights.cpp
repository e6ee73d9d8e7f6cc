#include "raft/weights.hpp"

#include <cmath>
#include <set>
#include <sstream>

#include "raft/safetensors.hpp"

namespace vkflow::raft {
namespace {

// The dimensions that decide every tensor shape (DESIGN.md §3).
struct EncoderDims {
  int stem;         // channels of the 7×7 stride-2 stem
  int stages[3];    // channels of the three residual stages (strides 1, 2, 2)
  int out;          // channels of the final 1×1 conv
  bool bottleneck;  // small blocks: 1×1 to C/4, 3×3, 1×1 back
  bool batch_norm;  // the only norm with parameters (instance norm and "none" have none)
};

struct ModelDims {
  int hidden, context;
  int corr_levels, corr_radius;
  EncoderDims feature_encoder, context_encoder;
  std::vector<int> corr_convs;  // motion encoder's correlation branch: 1×1, then 3×3s
  int flow_convs[2];            // motion encoder's flow branch: 7×7, then 3×3
  int motion_out;               // motion features including the 2 flow channels
  bool separable_gru;           // 1×5 then 5×1 (large) or one 3×3 (small)
  int flow_head_hidden;
  bool convex_upsampling;  // learned mask (large) or bilinear (small)
};

ModelDims dims_of(Arch arch) {
  if (arch == Arch::kLarge)
    return {.hidden = 128,
            .context = 128,
            .corr_levels = 4,
            .corr_radius = 4,
            .feature_encoder = {64, {64, 96, 128}, 256, false, false},
            .context_encoder = {64, {64, 96, 128}, 128 + 128, false, true},
            .corr_convs = {256, 192},
            .flow_convs = {128, 64},
            .motion_out = 128,
            .separable_gru = true,
            .flow_head_hidden = 256,
            .convex_upsampling = true};
  return {.hidden = 96,
          .context = 64,
          .corr_levels = 4,
          .corr_radius = 3,
          .feature_encoder = {32, {32, 64, 96}, 128, true, false},
          .context_encoder = {32, {32, 64, 96}, 96 + 64, true, false},
          .corr_convs = {96},
          .flow_convs = {64, 32},
          .motion_out = 82,
          .separable_gru = false,
          .flow_head_hidden = 128,
          .convex_upsampling = false};
}

class Schema {
 public:
  void conv(std::string name, int out_c, int in_c, int kh, int kw, std::string norm = {}) {
    convs_.push_back({std::move(name), out_c, in_c, kh, kw, std::move(norm)});
  }
  std::vector<ConvSpec> take() { return std::move(convs_); }

 private:
  std::vector<ConvSpec> convs_;
};

void add_encoder(Schema& schema, const std::string& prefix, const EncoderDims& dims) {
  // torchvision's Conv2dNormActivation: ".0" is the conv, ".1" the norm.
  auto norm_of = [&](const std::string& sequence) {
    return dims.batch_norm ? sequence + ".1" : std::string();
  };
  schema.conv(prefix + ".convnormrelu.0", dims.stem, 3, 7, 7, norm_of(prefix + ".convnormrelu"));
  int in_c = dims.stem;
  const int stage_strides[3] = {1, 2, 2};
  for (int stage = 0; stage < 3; ++stage) {
    const int width = dims.stages[stage];
    for (int block = 0; block < 2; ++block) {
      const std::string name =
          prefix + ".layer" + std::to_string(stage + 1) + "." + std::to_string(block);
      auto unit = [&](int index) { return name + ".convnormrelu" + std::to_string(index); };
      if (dims.bottleneck) {
        const int inner = width / 4;
        schema.conv(unit(1) + ".0", inner, in_c, 1, 1, norm_of(unit(1)));
        schema.conv(unit(2) + ".0", inner, inner, 3, 3, norm_of(unit(2)));
        schema.conv(unit(3) + ".0", width, inner, 1, 1, norm_of(unit(3)));
      } else {
        schema.conv(unit(1) + ".0", width, in_c, 3, 3, norm_of(unit(1)));
        schema.conv(unit(2) + ".0", width, width, 3, 3, norm_of(unit(2)));
      }
      const bool strided = block == 0 && stage_strides[stage] != 1;
      if (strided)  // the skip path: 1×1 stride-2 conv + norm
        schema.conv(name + ".downsample.0", width, in_c, 1, 1, norm_of(name + ".downsample"));
      in_c = width;
    }
  }
  schema.conv(prefix + ".conv", dims.out, in_c, 1, 1);
}

void add_update_block(Schema& schema, const ModelDims& dims) {
  const std::string motion = "update_block.motion_encoder";
  const int window = 2 * dims.corr_radius + 1;
  int corr_c = dims.corr_levels * window * window;
  for (size_t i = 0; i < dims.corr_convs.size(); ++i) {
    const int k = i == 0 ? 1 : 3;
    schema.conv(motion + ".convcorr" + std::to_string(i + 1) + ".0", dims.corr_convs[i], corr_c, k,
                k);
    corr_c = dims.corr_convs[i];
  }
  schema.conv(motion + ".convflow1.0", dims.flow_convs[0], 2, 7, 7);
  schema.conv(motion + ".convflow2.0", dims.flow_convs[1], dims.flow_convs[0], 3, 3);
  // The output appends the raw flow (2 channels) to this conv's result.
  schema.conv(motion + ".conv.0", dims.motion_out - 2, corr_c + dims.flow_convs[1], 3, 3);

  // GRU input: concat[h, context, motion].
  const int gru_in = dims.hidden + dims.context + dims.motion_out;
  auto add_gru = [&](const std::string& name, int kh, int kw) {
    for (const char* gate : {"convz", "convr", "convq"})
      schema.conv(name + "." + gate, dims.hidden, gru_in, kh, kw);
  };
  if (dims.separable_gru) {
    add_gru("update_block.recurrent_block.convgru1", 1, 5);
    add_gru("update_block.recurrent_block.convgru2", 5, 1);
  } else {
    add_gru("update_block.recurrent_block.convgru1", 3, 3);
  }

  schema.conv("update_block.flow_head.conv1", dims.flow_head_hidden, dims.hidden, 3, 3);
  schema.conv("update_block.flow_head.conv2", 2, dims.flow_head_hidden, 3, 3);
}

void add_mask_predictor(Schema& schema, const ModelDims& dims) {
  const int upsampling_weights = 9 * 8 * 8;  // 9 neighbours for each of the 8×8 sub-pixels
  schema.conv("mask_predictor.convrelu.0", 256, dims.hidden, 3, 3);
  schema.conv("mask_predictor.conv", upsampling_weights, 256, 1, 1);
}

std::string model_name(Arch arch) {
  return std::string("RAFT-") + to_string(arch);
}

Arch arch_from_file(const st::File& file) {
  if (auto it = file.metadata.find("arch"); it != file.metadata.end()) {
    if (it->second == "large") return Arch::kLarge;
    if (it->second == "small") return Arch::kSmall;
    fail(ErrorCode::kFormat,
         "unknown arch '" + it->second + "' in __metadata__ (want large or small)");
  }
  // No metadata: the stem's width tells the two apart.
  const std::string stem = "feature_encoder.convnormrelu.0.weight";
  const st::Tensor* tensor = file.find(stem);
  if (tensor && !tensor->shape.empty()) {
    if (tensor->shape[0] == dims_of(Arch::kLarge).feature_encoder.stem) return Arch::kLarge;
    if (tensor->shape[0] == dims_of(Arch::kSmall).feature_encoder.stem) return Arch::kSmall;
  }
  fail(ErrorCode::kFormat, "cannot detect the RAFT architecture: no __metadata__ \"arch\" and " +
                               stem + (tensor ? " has an unknown shape" : " is missing"));
}

struct ExpectedTensor {
  std::vector<int64_t> shape;
  bool required;
};

std::map<std::string, ExpectedTensor> expected_tensors(const std::vector<ConvSpec>& convs) {
  std::map<std::string, ExpectedTensor> expected;
  for (const auto& conv : convs) {
    expected[conv.name + ".weight"] = {{conv.out_c, conv.in_c, conv.kh, conv.kw}, true};
    expected[conv.name + ".bias"] = {{conv.out_c}, false};
    if (!conv.norm.empty())
      for (const char* field : {"weight", "bias", "running_mean", "running_var"})
        expected[conv.norm + "." + field] = {{conv.out_c}, true};
  }
  return expected;
}

std::vector<float> read_floats(const st::File& file, const std::string& name) {
  const st::Tensor& tensor = file.tensors.at(name);
  if (tensor.dtype != st::DType::kF32 && tensor.dtype != st::DType::kF16)
    fail(ErrorCode::kFormat, "tensor '" + name + "' has dtype " + st::to_string(tensor.dtype) +
                                 "; weights must be F32 or F16");
  return unwrap(st::to_float32(tensor, name));
}

Weights build(const st::File& file, std::optional<Arch> expected_arch) {
  if (auto it = file.metadata.find("format");
      it != file.metadata.end() && it->second != "vkflow-raft")
    fail(ErrorCode::kFormat, "__metadata__ format is '" + it->second + "', not 'vkflow-raft'");
  const Arch arch = arch_from_file(file);
  if (expected_arch && *expected_arch != arch)
    fail(ErrorCode::kInvalidArgument, "weights are " + model_name(arch) + " but " +
                                          model_name(*expected_arch) + " was requested");

  const auto convs = expected_convs(arch);
  const auto expected = expected_tensors(convs);
  for (const auto& [name, tensor] : file.tensors)
    if (!expected.contains(name))
      fail(ErrorCode::kFormat,
           "unknown tensor '" + name + "' (not part of " + model_name(arch) + ")");
  for (const auto& [name, spec] : expected) {
    const st::Tensor* tensor = file.find(name);
    if (!tensor) {
      if (spec.required)
        fail(ErrorCode::kFormat, "missing tensor '" + name + "' for " + model_name(arch));
      continue;
    }
    if (tensor->shape != spec.shape)
      fail(ErrorCode::kFormat, "tensor '" + name + "' has shape " +
                                   st::shape_string(tensor->shape) + ", " + model_name(arch) +
                                   " needs " + st::shape_string(spec.shape));
  }

  Weights weights;
  weights.arch = arch;
  weights.metadata = file.metadata;
  for (const auto& spec : convs) {
    ConvLayer conv;
    conv.out_c = spec.out_c;
    conv.in_c = spec.in_c;
    conv.kh = spec.kh;
    conv.kw = spec.kw;
    conv.weight = read_floats(file, spec.name + ".weight");
    const std::string bias = spec.name + ".bias";
    conv.bias = file.find(bias) ? read_floats(file, bias)
                                : std::vector<float>(static_cast<size_t>(spec.out_c), 0.f);
    if (!spec.norm.empty()) {
      const auto gamma = read_floats(file, spec.norm + ".weight");
      const auto beta = read_floats(file, spec.norm + ".bias");
      const auto mean = read_floats(file, spec.norm + ".running_mean");
      const auto var = read_floats(file, spec.norm + ".running_var");
      unwrap(fold_batch_norm(conv, gamma, beta, mean, var));
    }
    weights.convs.emplace(spec.name, std::move(conv));
  }
  return weights;
}

}  // namespace

const char* to_string(Arch arch) {
  return arch == Arch::kLarge ? "large" : "small";
}

const ConvLayer* Weights::find(const std::string& name) const {
  auto it = convs.find(name);
  return it == convs.end() ? nullptr : &it->second;
}

size_t Weights::parameter_count() const {
  size_t count = 0;
  for (const auto& [name, conv] : convs) count += conv.weight.size() + conv.bias.size();
  return count;
}

std::vector<ConvSpec> expected_convs(Arch arch) {
  const ModelDims dims = dims_of(arch);
  Schema schema;
  add_encoder(schema, "feature_encoder", dims.feature_encoder);
  add_encoder(schema, "context_encoder", dims.context_encoder);
  add_update_block(schema, dims);
  if (dims.convex_upsampling) add_mask_predictor(schema, dims);
  return schema.take();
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

Result<Weights> load_weights(std::span<const uint8_t> bytes, std::optional<Arch> expected) {
  auto file = st::read_safetensors(bytes);
  if (!file.ok()) return file.error();
  return capture([&] { return build(file.value(), expected); });
}

Result<Weights> load_weights(const std::filesystem::path& path, std::optional<Arch> expected) {
  auto file = st::read_safetensors(path);
  if (!file.ok()) return file.error();
  auto weights = capture([&] { return build(file.value(), expected); });
  if (!weights.ok())
    return Error{weights.error().code, path.filename().string() + ": " + weights.error().message};
  return weights;
}

}  // namespace vkflow::raft
