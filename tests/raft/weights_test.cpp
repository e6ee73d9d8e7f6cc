// Tests of the safetensors reader/writer and the RAFT weight loader: one crafted file per
// rejection, F16 handling, batch-norm folding against the scalar reference, and the real
// RAFT-small checkpoint through weights/convert.py.
#include "raft/weights.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "raft/reference/reference.hpp"
#include "raft/safetensors.hpp"
#include "support/test_support.hpp"

namespace vkflow::raft {
namespace {

using vkflow::testing::random_floats;

// --- helpers -----------------------------------------------------------------------------

// A file with a hand-written header and `data_bytes` zero bytes of data.
std::vector<uint8_t> raw_file(const std::string& header, size_t data_bytes) {
  std::vector<uint8_t> bytes(8 + header.size() + data_bytes, 0);
  const uint64_t length = header.size();
  for (int i = 0; i < 8; ++i) bytes[i] = static_cast<uint8_t>(length >> (8 * i));
  std::copy(header.begin(), header.end(), bytes.begin() + 8);
  return bytes;
}

std::vector<uint8_t> with_header_length(uint64_t length, size_t total_size) {
  std::vector<uint8_t> bytes(total_size, ' ');
  for (int i = 0; i < 8; ++i) bytes[i] = static_cast<uint8_t>(length >> (8 * i));
  return bytes;
}

st::Tensor f32(std::vector<int64_t> shape, uint32_t seed) {
  size_t count = 1;
  for (int64_t d : shape) count *= static_cast<size_t>(d);
  return st::make_f32(std::move(shape), random_floats(count, seed)).value();
}

// Every tensor of the arch's table (each bias the table gives a conv included) with random
// values; batch norms get plausible stats.
std::map<std::string, st::Tensor> synthetic_tensors(Architecture arch, uint32_t seed = 1) {
  std::map<std::string, st::Tensor> tensors;
  for (const auto& conv : expected_convs(arch)) {
    const size_t out = static_cast<size_t>(conv.out_c);
    tensors[conv.name + ".weight"] = f32({conv.out_c, conv.in_c, conv.kh, conv.kw}, seed++);
    if (conv.bias) tensors[conv.name + ".bias"] = f32({conv.out_c}, seed++);
    if (conv.norm != Norm::kBatch) continue;
    const std::string& norm = conv.batch_norm;
    tensors[norm + ".weight"] =
        st::make_f32({conv.out_c}, random_floats(out, seed++, 0.5f, 1.5f)).value();
    tensors[norm + ".bias"] = f32({conv.out_c}, seed++);
    tensors[norm + ".running_mean"] = f32({conv.out_c}, seed++);
    tensors[norm + ".running_var"] =
        st::make_f32({conv.out_c}, random_floats(out, seed++, 0.2f, 2.f)).value();
  }
  return tensors;
}

std::map<std::string, std::string> metadata_for(Architecture arch) {
  return {{"format", "vkflow-raft"}, {"arch", to_string(arch)}, {"source", "test"}};
}

Result<Weights> load(const std::map<std::string, st::Tensor>& tensors,
                     const std::map<std::string, std::string>& metadata,
                     std::optional<Architecture> expected = {}) {
  const auto bytes = st::serialize_safetensors(tensors, metadata);
  return load_weights(std::span<const uint8_t>(bytes), expected);
}

std::vector<float> floats_of(const st::Tensor& tensor) {
  return st::to_float32(tensor, "t").value();
}

// Expects a failure with `code` whose message contains every one of `parts`.
template <class T>
void expect_error(const Result<T>& result, ErrorCode code,
                  std::initializer_list<std::string> parts) {
  ASSERT_FALSE(result.ok()) << "expected an error containing " << *parts.begin();
  EXPECT_EQ(result.error().code, code) << result.error().message;
  for (const auto& part : parts)
    EXPECT_NE(result.error().message.find(part), std::string::npos)
        << "message \"" << result.error().message << "\" lacks \"" << part << "\"";
}

std::filesystem::path scratch_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  auto dir = std::filesystem::temp_directory_path() /
             ("vkflow_weights_test_" + std::to_string(getpid()) + "_" + info->name());
  std::filesystem::create_directories(dir);
  return dir;
}

// --- safetensors: round trips --------------------------------------------------------------

TEST(Safetensors, RoundTripsTensorsAndMetadata) {
  const std::vector<uint8_t> pixels = {0, 1, 127, 255, 9, 8};
  std::map<std::string, st::Tensor> tensors = {
      {"a", f32({2, 3}, 7)},
      {"pixels", st::make_u8({2, 1, 3}, pixels).value()},
      {"half", st::make_f16({3}, std::vector<float>{1.f, -2.5f, 0.125f}).value()},
      {"empty", st::make_f32({0, 4}, std::vector<float>{}).value()}};
  const std::map<std::string, std::string> metadata = {{"arch", "small"}, {"note", "x y"}};
  const auto bytes = st::serialize_safetensors(tensors, metadata);
  auto file = st::read_safetensors(std::span<const uint8_t>(bytes));
  ASSERT_TRUE(file.ok()) << file.error().message;
  EXPECT_EQ(file->metadata, metadata);
  ASSERT_EQ(file->tensors.size(), tensors.size());
  for (const auto& [name, tensor] : tensors) {
    const st::Tensor* read = file->find(name);
    ASSERT_NE(read, nullptr) << name;
    EXPECT_EQ(read->dtype, tensor.dtype) << name;
    EXPECT_EQ(read->shape, tensor.shape) << name;
    EXPECT_EQ(read->bytes, tensor.bytes) << name;
  }
  EXPECT_EQ(floats_of(*file->find("half")), (std::vector<float>{1.f, -2.5f, 0.125f}));
  EXPECT_EQ(floats_of(*file->find("pixels"))[3], 255.f);
  EXPECT_EQ(file->find("missing"), nullptr);
}

TEST(Safetensors, WritesAndReadsFiles) {
  const auto path = scratch_dir() / "t.safetensors";
  const std::map<std::string, st::Tensor> tensors = {{"w", f32({4, 2}, 3)}};
  ASSERT_TRUE(st::write_safetensors(path, tensors, {{"k", "v"}}).ok());
  auto file = st::read_safetensors(path);
  ASSERT_TRUE(file.ok()) << file.error().message;
  EXPECT_EQ(file->metadata.at("k"), "v");
  EXPECT_EQ(file->find("w")->bytes, tensors.at("w").bytes);
  std::filesystem::remove_all(path.parent_path());
}

TEST(Safetensors, HalfConversionIsExact) {
  EXPECT_EQ(st::float_to_half(1.f), 0x3c00);
  EXPECT_EQ(st::float_to_half(-2.f), 0xc000);
  EXPECT_EQ(st::float_to_half(65504.f), 0x7bff);
  EXPECT_EQ(st::float_to_half(1e6f), 0x7c00);                        // overflow to infinity
  EXPECT_EQ(st::float_to_half(std::ldexp(1.f, -24)), 0x0001);        // smallest subnormal
  EXPECT_EQ(st::float_to_half(1.f + std::ldexp(1.f, -11)), 0x3c00);  // tie rounds to even
  EXPECT_EQ(st::float_to_half(1.f + 3 * std::ldexp(1.f, -11)), 0x3c02);
  // Every finite half survives half -> float -> half unchanged.
  for (uint32_t h = 0; h < 0x10000; ++h) {
    if ((h & 0x7c00) == 0x7c00) continue;  // inf / NaN
    const auto half = static_cast<uint16_t>(h);
    ASSERT_EQ(st::float_to_half(st::half_to_float(half)), half) << std::hex << h;
  }
  EXPECT_EQ(st::half_to_float(0x0001), std::ldexp(1.f, -24));
  EXPECT_TRUE(std::isinf(st::half_to_float(0xfc00)));
}

// --- safetensors: one crafted file per rejection -------------------------------------------

TEST(SafetensorsRejects, FileShorterThanEightBytes) {
  const std::vector<uint8_t> bytes = {1, 0, 0};
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"shorter than the 8-byte"});
}

TEST(SafetensorsRejects, HeaderLengthPastTheEnd) {
  const auto bytes = with_header_length(1000, 40);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"header length 1000", "past the end"});
}

TEST(SafetensorsRejects, AbsurdHeaderLength) {
  const auto bytes = with_header_length(uint64_t{1} << 40, 40);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"absurdly large"});
}

TEST(SafetensorsRejects, InvalidJson) {
  const auto bytes = raw_file(R"({"a": {"dtype": "F32", )", 0);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"not valid JSON"});
}

TEST(SafetensorsRejects, HeaderThatIsNotAnObject) {
  const auto bytes = raw_file("[1, 2]", 0);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"not a JSON object"});
}

TEST(SafetensorsRejects, DuplicateTensorNames) {
  const auto bytes = raw_file(R"({"w": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]},)"
                              R"( "w": {"dtype": "F32", "shape": [1], "data_offsets": [4, 8]}})",
                              8);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"duplicate tensor name 'w'"});
}

TEST(SafetensorsRejects, DuplicateFieldsInsideAnEntry) {
  const auto bytes = raw_file(
      R"({"w": {"dtype": "F32", "dtype": "U8", "shape": [1], "data_offsets": [0, 4]}})", 4);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"duplicate key 'dtype'"});
}

TEST(SafetensorsRejects, UnsupportedDtype) {
  const auto bytes = raw_file(R"({"w": {"dtype": "Q4", "shape": [1], "data_offsets": [0, 1]}})", 1);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kUnsupported,
               {"unsupported dtype Q4 for tensor 'w'"});
}

TEST(SafetensorsRejects, OffsetsOutOfRange) {
  const auto bytes =
      raw_file(R"({"w": {"dtype": "F32", "shape": [1000], "data_offsets": [0, 4000]}})", 16);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "out of range", "16 bytes"});
}

TEST(SafetensorsRejects, NegativeOffsets) {
  const auto bytes =
      raw_file(R"({"w": {"dtype": "U8", "shape": [4], "data_offsets": [-4, 0]}})", 4);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "negative value -4", "data_offsets"});
}

TEST(SafetensorsRejects, BeginAfterEnd) {
  const auto bytes =
      raw_file(R"({"w": {"dtype": "F32", "shape": [1], "data_offsets": [8, 4]}})", 8);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "begin > end"});
}

TEST(SafetensorsRejects, OverlappingRanges) {
  const auto bytes = raw_file(R"({"a": {"dtype": "F32", "shape": [4], "data_offsets": [0, 16]},)"
                              R"( "b": {"dtype": "F32", "shape": [4], "data_offsets": [8, 24]}})",
                              24);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"'a'", "'b'", "overlapping"});
}

TEST(SafetensorsRejects, SizeNotMatchingShape) {
  const auto bytes =
      raw_file(R"({"w": {"dtype": "F32", "shape": [3], "data_offsets": [0, 16]}})", 16);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "span 16 bytes", "needs 12"});
}

TEST(SafetensorsRejects, NegativeShape) {
  const auto bytes =
      raw_file(R"({"w": {"dtype": "F32", "shape": [-1], "data_offsets": [0, 4]}})", 4);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "negative value -1", "shape"});
}

TEST(SafetensorsRejects, OverflowingShape) {
  const auto bytes = raw_file(
      R"({"w": {"dtype": "F32", "shape": [4294967296, 4294967296], "data_offsets": [0, 4]}})", 4);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "shape overflows"});
}

TEST(SafetensorsRejects, NonIntegerShape) {
  const auto bytes =
      raw_file(R"({"w": {"dtype": "F32", "shape": [1.5], "data_offsets": [0, 4]}})", 4);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "non-integer"});
}

TEST(SafetensorsRejects, MissingField) {
  const auto bytes = raw_file(R"({"w": {"dtype": "F32", "shape": [1]}})", 4);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'w'", "missing \"data_offsets\""});
}

TEST(SafetensorsRejects, TruncatedData) {
  const std::map<std::string, st::Tensor> tensors = {{"a", f32({4}, 1)}, {"z", f32({8}, 2)}};
  auto bytes = st::serialize_safetensors(tensors);
  bytes.resize(bytes.size() - 4);  // cut into the last tensor, "z"
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"tensor 'z'", "truncated"});
}

TEST(SafetensorsRejects, NonStringMetadata) {
  const auto bytes = raw_file(R"({"__metadata__": {"arch": 3}})", 0);
  expect_error(st::read_safetensors(std::span<const uint8_t>(bytes)), ErrorCode::kFormat,
               {"__metadata__", "'arch'"});
}

TEST(SafetensorsRejects, MissingFile) {
  expect_error(st::read_safetensors(scratch_dir() / "absent.safetensors"), ErrorCode::kIo,
               {"cannot open"});
}

TEST(SafetensorsRejects, NonFloatConversion) {
  const st::Tensor tensor{st::DType::kI32, {1}, {1, 0, 0, 0}};
  expect_error(st::to_float32(tensor, "pad"), ErrorCode::kUnsupported, {"'pad'", "I32"});
}

// --- the weight schema -----------------------------------------------------------------

// The architecture table's parameter totals must equal the published counts (conv weights +
// biases + batch-norm affine), which pins every shape.
TEST(WeightSchema, ParameterCountsMatchRaft) {
  auto count = [](Architecture arch) {
    size_t total = 0;
    for (const auto& conv : expected_convs(arch)) {
      total += static_cast<size_t>(conv.out_c) * conv.in_c * conv.kh * conv.kw;
      if (conv.bias) total += static_cast<size_t>(conv.out_c);
      if (conv.norm == Norm::kBatch) total += 2 * static_cast<size_t>(conv.out_c);  // gamma, beta
    }
    return total;
  };
  EXPECT_EQ(count(Architecture::kLarge), 5'257'536u);
  EXPECT_EQ(count(Architecture::kSmall), 990'162u);
}

// --- loading -----------------------------------------------------------------------------

TEST(LoadWeights, LoadsEveryConvWithItsValues) {
  const auto tensors = synthetic_tensors(Architecture::kSmall);
  auto weights = load(tensors, metadata_for(Architecture::kSmall), Architecture::kSmall);
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  EXPECT_EQ(weights->arch, Architecture::kSmall);
  EXPECT_EQ(weights->metadata.at("source"), "test");
  EXPECT_EQ(weights->convs.size(), expected_convs(Architecture::kSmall).size());
  EXPECT_EQ(weights->parameter_count(), 990'162u);
  const ConvLayer* gate = weights->find("update_block.recurrent_block.convgru1.convz");
  ASSERT_NE(gate, nullptr);
  EXPECT_EQ(gate->out_c, 96);
  EXPECT_EQ(gate->in_c, 96 + 64 + 82);
  EXPECT_EQ(gate->kh, 3);
  EXPECT_EQ(gate->weight,
            floats_of(tensors.at("update_block.recurrent_block.convgru1.convz.weight")));
  EXPECT_EQ(gate->bias, floats_of(tensors.at("update_block.recurrent_block.convgru1.convz.bias")));
  EXPECT_EQ(weights->find("mask_predictor.conv"), nullptr);
}

TEST(LoadWeights, FoldsBatchNormIntoTheLargeContextEncoder) {
  const auto tensors = synthetic_tensors(Architecture::kLarge);
  auto weights = load(tensors, metadata_for(Architecture::kLarge), Architecture::kLarge);
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  // Folded parameters: the 5,257,536 minus gamma and beta of every batch norm.
  size_t norm_channels = 0;
  for (const auto& conv : expected_convs(Architecture::kLarge))
    if (conv.norm == Norm::kBatch) norm_channels += static_cast<size_t>(conv.out_c);
  EXPECT_EQ(weights->parameter_count(), 5'257'536u - 2 * norm_channels);
  EXPECT_EQ(weights->find("context_encoder.convnormrelu.1"), nullptr);  // no separate norm

  for (const std::string conv_name :
       {"context_encoder.convnormrelu.0", "context_encoder.layer3.0.downsample.0"}) {
    const std::string norm = conv_name.substr(0, conv_name.size() - 1) + "1";
    ConvLayer expected;
    const ConvLayer* loaded = weights->find(conv_name);
    ASSERT_NE(loaded, nullptr) << conv_name;
    expected = *loaded;
    expected.weight = floats_of(tensors.at(conv_name + ".weight"));
    expected.bias = floats_of(tensors.at(conv_name + ".bias"));
    ASSERT_TRUE(fold_batch_norm(expected, floats_of(tensors.at(norm + ".weight")),
                                floats_of(tensors.at(norm + ".bias")),
                                floats_of(tensors.at(norm + ".running_mean")),
                                floats_of(tensors.at(norm + ".running_var")))
                    .ok());
    EXPECT_EQ(loaded->weight, expected.weight) << conv_name;
    EXPECT_EQ(loaded->bias, expected.bias) << conv_name;
    EXPECT_NE(loaded->weight, floats_of(tensors.at(conv_name + ".weight"))) << "not folded";
  }
  // The feature encoder uses instance norm: stored as is.
  EXPECT_EQ(weights->find("feature_encoder.convnormrelu.0")->weight,
            floats_of(tensors.at("feature_encoder.convnormrelu.0.weight")));
}

TEST(LoadWeights, ConvertsF16ToF32) {
  auto tensors = synthetic_tensors(Architecture::kSmall);
  const std::string name = "update_block.flow_head.conv2.weight";
  const auto original = floats_of(tensors.at(name));
  tensors[name] = st::make_f16(tensors.at(name).shape, original).value();
  auto weights = load(tensors, metadata_for(Architecture::kSmall));
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  const auto& loaded = weights->find("update_block.flow_head.conv2")->weight;
  ASSERT_EQ(loaded.size(), original.size());
  for (size_t i = 0; i < original.size(); ++i) {
    // Exactly the half nearest to the original, which is within 2^-11 relative of it.
    EXPECT_EQ(loaded[i], st::half_to_float(st::float_to_half(original[i])));
    EXPECT_NEAR(loaded[i], original[i], std::abs(original[i]) * 4.9e-4f + 1e-7f);
  }
}

TEST(LoadWeights, DetectsTheArchWithoutMetadata) {
  for (Architecture arch : {Architecture::kLarge, Architecture::kSmall}) {
    auto weights = load(synthetic_tensors(arch), {});
    ASSERT_TRUE(weights.ok()) << weights.error().message;
    EXPECT_EQ(weights->arch, arch);
  }
}

TEST(LoadWeightsRejects, MissingTensor) {
  auto tensors = synthetic_tensors(Architecture::kLarge);
  tensors.erase("context_encoder.layer2.0.downsample.1.running_var");
  expect_error(load(tensors, metadata_for(Architecture::kLarge)), ErrorCode::kFormat,
               {"missing tensor 'context_encoder.layer2.0.downsample.1.running_var'"});
}

// One test per kind of tensor: without it, the file is refused with a message naming it.
void expect_refused_without(Architecture arch, const std::string& name) {
  auto tensors = synthetic_tensors(arch);
  ASSERT_EQ(tensors.erase(name), 1u) << name << " is not a tensor of RAFT-" << to_string(arch);
  expect_error(load(tensors, metadata_for(arch)), ErrorCode::kFormat,
               {"missing tensor '" + name + "'", std::string("RAFT-") + to_string(arch)});
}

TEST(LoadWeightsRejects, MissingConvWeight) {
  expect_refused_without(Architecture::kSmall, "feature_encoder.layer2.0.convnormrelu2.0.weight");
  expect_refused_without(Architecture::kLarge, "context_encoder.layer1.1.convnormrelu1.0.weight");
}

TEST(LoadWeightsRejects, MissingConvBias) {
  for (Architecture arch : all_archs()) {
    expect_refused_without(arch, "context_encoder.conv.bias");
    expect_refused_without(arch, "update_block.flow_head.conv1.bias");
    expect_refused_without(arch, "feature_encoder.layer3.0.downsample.0.bias");
  }
}

TEST(LoadWeightsRejects, MissingBatchNormWeight) {
  expect_refused_without(Architecture::kLarge, "context_encoder.convnormrelu.1.weight");
}

TEST(LoadWeightsRejects, MissingBatchNormBias) {
  expect_refused_without(Architecture::kLarge, "context_encoder.layer1.0.convnormrelu2.1.bias");
}

TEST(LoadWeightsRejects, MissingBatchNormRunningMean) {
  expect_refused_without(Architecture::kLarge,
                         "context_encoder.layer3.1.convnormrelu1.1.running_mean");
}

TEST(LoadWeightsRejects, MissingBatchNormRunningVar) {
  expect_refused_without(Architecture::kLarge, "context_encoder.layer3.0.downsample.1.running_var");
}

TEST(LoadWeightsRejects, MissingGruGate) {
  expect_refused_without(Architecture::kLarge,
                         "update_block.recurrent_block.convgru2.convr.weight");
  expect_refused_without(Architecture::kLarge, "update_block.recurrent_block.convgru1.convz.bias");
  expect_refused_without(Architecture::kSmall, "update_block.recurrent_block.convgru1.convq.bias");
}

TEST(LoadWeightsRejects, MissingMaskPredictor) {
  expect_refused_without(Architecture::kLarge, "mask_predictor.conv.weight");
  expect_refused_without(Architecture::kLarge, "mask_predictor.conv.bias");
  expect_refused_without(Architecture::kLarge, "mask_predictor.convrelu.0.bias");
}

// Every tensor of RAFT-small, one at a time (RAFT-large's files are five times larger; its
// kinds are covered above).
TEST(LoadWeightsRejects, AnyMissingTensorOfRaftSmall) {
  auto tensors = synthetic_tensors(Architecture::kSmall);
  const auto names = expected_tensors(Architecture::kSmall);
  ASSERT_EQ(names.size(), tensors.size());
  for (const auto& [name, shape] : names) {
    auto node = tensors.extract(name);
    ASSERT_FALSE(node.empty()) << name;
    expect_error(load(tensors, metadata_for(Architecture::kSmall)), ErrorCode::kFormat,
                 {"missing tensor '" + name + "'"});
    tensors.insert(std::move(node));
  }
}

TEST(LoadWeightsRejects, UnknownTensor) {
  auto tensors = synthetic_tensors(Architecture::kSmall);
  tensors["mask_predictor.conv.weight"] = f32({576, 256, 1, 1}, 9);  // large only
  expect_error(load(tensors, metadata_for(Architecture::kSmall)), ErrorCode::kFormat,
               {"unknown tensor 'mask_predictor.conv.weight'", "RAFT-small"});
}

TEST(LoadWeightsRejects, WrongShape) {
  auto tensors = synthetic_tensors(Architecture::kSmall);
  tensors["update_block.motion_encoder.convcorr1.0.weight"] = f32({96, 324, 1, 1}, 9);
  expect_error(load(tensors, metadata_for(Architecture::kSmall)), ErrorCode::kFormat,
               {"'update_block.motion_encoder.convcorr1.0.weight'", "[96, 324, 1, 1]",
                "needs [96, 196, 1, 1]"});
}

TEST(LoadWeightsRejects, WrongArchForTheRequest) {
  expect_error(load(synthetic_tensors(Architecture::kSmall), metadata_for(Architecture::kSmall),
                    Architecture::kLarge),
               ErrorCode::kInvalidArgument,
               {"weights are RAFT-small but RAFT-large was requested"});
}

TEST(LoadWeightsRejects, MetadataArchContradictingTheTensors) {
  // Metadata says large, tensors are small: the schema check catches it.
  expect_error(load(synthetic_tensors(Architecture::kSmall), metadata_for(Architecture::kLarge)),
               ErrorCode::kFormat, {"RAFT-large"});
}

TEST(LoadWeightsRejects, UnknownArchOrFormat) {
  const auto tensors = synthetic_tensors(Architecture::kSmall);
  expect_error(load(tensors, {{"arch", "medium"}}), ErrorCode::kFormat, {"unknown arch 'medium'"});
  expect_error(load(tensors, {{"format", "other"}}), ErrorCode::kFormat, {"'other'"});
}

TEST(LoadWeightsRejects, NonFloatWeights) {
  auto tensors = synthetic_tensors(Architecture::kSmall);
  const std::vector<uint8_t> values(2 * 128 * 3 * 3, 1);
  tensors["update_block.flow_head.conv2.weight"] = st::make_u8({2, 128, 3, 3}, values).value();
  expect_error(load(tensors, metadata_for(Architecture::kSmall)), ErrorCode::kFormat,
               {"'update_block.flow_head.conv2.weight'", "dtype U8"});
}

TEST(LoadWeightsRejects, WhateverTheReaderRejects) {
  auto bytes = st::serialize_safetensors(synthetic_tensors(Architecture::kSmall),
                                         metadata_for(Architecture::kSmall));
  bytes.resize(bytes.size() / 2);
  expect_error(load_weights(std::span<const uint8_t>(bytes)), ErrorCode::kFormat, {"truncated"});
  expect_error(load_weights(scratch_dir() / "absent.safetensors"), ErrorCode::kIo, {"cannot open"});
}

// --- values: every weight finite and within kMaxWeightMagnitude ---------------------------

// `arch`'s synthetic tensors with element `index` of `name` set to `value` (stored as F32).
std::map<std::string, st::Tensor> with_value(Architecture arch, const std::string& name,
                                             size_t index, float value) {
  auto tensors = synthetic_tensors(arch);
  auto values = floats_of(tensors.at(name));
  values.at(index) = value;
  tensors[name] = st::make_f32(tensors.at(name).shape, values).value();
  return tensors;
}

void expect_value_refused(Architecture arch, const std::string& name, size_t index, float value,
                          const std::string& value_text) {
  expect_error(load(with_value(arch, name, index, value), metadata_for(arch)), ErrorCode::kFormat,
               {"'" + name + "'", "element " + std::to_string(index), value_text});
}

TEST(LoadWeightsRejects, NonFiniteValues) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  expect_value_refused(Architecture::kSmall, "feature_encoder.convnormrelu.0.bias", 3, nan, "nan");
  expect_value_refused(Architecture::kSmall, "feature_encoder.convnormrelu.0.bias", 0, inf, "inf");
  expect_value_refused(Architecture::kSmall, "feature_encoder.convnormrelu.0.bias", 5, -inf,
                       "-inf");
  // Behind a ReLU a NaN bias can be masked in the output: still refused.
  expect_value_refused(Architecture::kSmall, "update_block.flow_head.conv1.bias", 7, nan, "nan");
  expect_value_refused(Architecture::kSmall, "update_block.recurrent_block.convgru1.convq.weight",
                       1234, nan, "finite");
}

TEST(LoadWeightsRejects, NonFiniteHalfValues) {
  auto tensors = synthetic_tensors(Architecture::kSmall);
  const std::string name = "update_block.flow_head.conv2.weight";
  auto values = floats_of(tensors.at(name));
  values[10] = std::numeric_limits<float>::infinity();
  tensors[name] = st::make_f16(tensors.at(name).shape, values).value();
  expect_error(load(tensors, metadata_for(Architecture::kSmall)), ErrorCode::kFormat,
               {"'" + name + "'", "element 10", "inf"});
}

TEST(LoadWeightsRejects, AbsurdMagnitudes) {
  expect_value_refused(Architecture::kSmall, "feature_encoder.convnormrelu.0.bias", 2, 3e38f,
                       "3e+38");
  expect_value_refused(Architecture::kSmall, "context_encoder.conv.weight", 0, -2e4f,
                       "|w| <= 10000");
  // The bound itself is accepted.
  auto at_bound =
      with_value(Architecture::kSmall, "context_encoder.conv.weight", 0, -kMaxWeightMagnitude);
  EXPECT_TRUE(load(at_bound, metadata_for(Architecture::kSmall)).ok());
}

TEST(LoadWeightsRejects, BadBatchNormStatisticsBeforeFolding) {
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const std::string var = "context_encoder.layer2.0.downsample.1.running_var";
  expect_value_refused(Architecture::kLarge, var, 4, nan, "nan");
  expect_value_refused(Architecture::kLarge, var, 4, -0.5f, "negative");
  expect_value_refused(Architecture::kLarge, "context_encoder.convnormrelu.1.running_mean", 1,
                       std::numeric_limits<float>::infinity(), "inf");
  expect_value_refused(Architecture::kLarge, "context_encoder.convnormrelu.1.weight", 1, 5e5f,
                       "500000");
}

// The published weights are well inside the bound.
TEST(LoadWeights, DefaultWeightsAreWithinTheBound) {
  auto weights =
      load_weights(std::filesystem::path(VKFLOW_SOURCE_DIR) / "weights" / "default.safetensors");
  ASSERT_TRUE(weights.ok()) << weights.error().message;
}

// --- batch-norm folding against the scalar reference ------------------------------------

TEST(FoldBatchNorm, MatchesConvFollowedByBatchNorm) {
  const int out_c = 5, in_c = 3, k = 3;
  ConvLayer conv{
      out_c, in_c, k, k, random_floats(out_c * in_c * k * k, 11), random_floats(out_c, 12)};
  const auto gamma = random_floats(out_c, 13, 0.5f, 1.5f);
  const auto beta = random_floats(out_c, 14);
  const auto mean = random_floats(out_c, 15);
  const auto var = random_floats(out_c, 16, 0.05f, 2.f);

  reference::Tensor input(1, in_c, 9, 7);
  input.data = random_floats(input.size(), 17);
  reference::Conv2dParams params;
  params.pad_y = params.pad_x = 1;
  const auto unfolded = reference::batch_norm(
      reference::conv2d({&input}, conv.weight, conv.bias, out_c, k, k, params), gamma, beta, mean,
      var);

  ASSERT_TRUE(fold_batch_norm(conv, gamma, beta, mean, var).ok());
  const auto folded = reference::conv2d({&input}, conv.weight, conv.bias, out_c, k, k, params);
  ASSERT_EQ(folded.size(), unfolded.size());
  // Outputs are O(10) (27 products of O(1) values, scaled by up to 1.5/sqrt(0.05) ≈ 7);
  // the two float evaluation orders differ by a few ulps of that, far below 1e-4.
  float worst = 0.f;
  for (size_t i = 0; i < folded.size(); ++i)
    worst = std::max(worst, std::abs(folded.data[i] - unfolded.data[i]));
  EXPECT_LT(worst, 1e-4f);
}

TEST(FoldBatchNorm, RejectsMismatchedSizes) {
  ConvLayer conv{2, 1, 1, 1, {1.f, 2.f}, {0.f, 0.f}};
  const std::vector<float> two = {1.f, 1.f}, three = {1.f, 1.f, 1.f};
  const auto status = fold_batch_norm(conv, two, two, three, two);
  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.error().code, ErrorCode::kInvalidArgument);
  EXPECT_EQ(conv.weight, (std::vector<float>{1.f, 2.f}));  // untouched
}

// --- real checkpoints through the converter --------------------------------------------

int run_converter(const std::string& arguments) {
  const std::string command = "cd '" + vkflow::testing::source_dir().string() +
                              "' && OMP_NUM_THREADS=1 '" VKFLOW_PYTHON "' " + arguments;
  return std::system(command.c_str());
}

TEST(ConvertedWeights, OfficialRaftSmallCheckpoint) {
  VKFLOW_REQUIRE_SHARED("weights/raft-small.pth");
  const auto output = scratch_dir() / "raft_small.safetensors";
  const auto input = vkflow::testing::shared_dir() / "weights/raft-small.pth";
  ASSERT_EQ(run_converter("-m weights.convert '" + input.string() + "' '" + output.string() + "'"),
            0);
  auto weights = load_weights(output, Architecture::kSmall);
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  EXPECT_EQ(weights->parameter_count(), 990'162u);
  EXPECT_EQ(weights->metadata.at("format"), "vkflow-raft");
  EXPECT_EQ(weights->metadata.at("arch"), "small");
  EXPECT_EQ(weights->metadata.at("source"), "raft-small.pth");
  std::filesystem::remove_all(output.parent_path());
}

// torchvision's own raft_large state dict, converted: the large schema must accept it as is.
TEST(ConvertedWeights, TorchvisionRaftLarge) {
  const auto dir = scratch_dir();
  const auto output = dir / "raft_large.safetensors";
  const std::string script =
      "import torch, torchvision.models.optical_flow as of; from weights.convert import convert; "
      "torch.manual_seed(0); convert(of.raft_large().state_dict(), '" +
      output.string() + "', 'torchvision raft_large')";
  ASSERT_EQ(run_converter("-c \"" + script + "\""), 0);
  auto weights = load_weights(output, Architecture::kLarge);
  ASSERT_TRUE(weights.ok()) << weights.error().message;
  EXPECT_EQ(weights->convs.size(), expected_convs(Architecture::kLarge).size());
  std::filesystem::remove_all(dir);
}

// The architecture table against torchvision 0.14 itself: every conv module (shape, stride,
// padding, bias, the norm and ReLU of its Conv2dNormActivation) and every state_dict entry
// (name, shape) of raft_large() and raft_small().
TEST(ArchitectureTable, AgreesWithTorchvision) {
  const auto dir = scratch_dir();
  const auto script = dir / "describe.py";
  const auto described = dir / "torchvision.json";
  std::ofstream(script) << R"(import json, sys
import torch.nn as nn
from torchvision.models.optical_flow import raft_large, raft_small
out = {}
for arch, build in (("large", raft_large), ("small", raft_small)):
    model = build(weights=None, progress=False)
    modules = dict(model.named_modules())
    convs = {}
    for name, conv in modules.items():
        if not isinstance(conv, nn.Conv2d):
            continue
        entry = {"shape": list(conv.weight.shape), "stride": list(conv.stride),
                 "padding": list(conv.padding), "bias": conv.bias is not None}
        parent, _, index = name.rpartition(".")
        if index == "0" and isinstance(modules.get(parent), nn.Sequential):
            after = list(modules[parent].children())[1:]
            entry["norm"] = ("batch" if any(isinstance(m, nn.BatchNorm2d) for m in after) else
                             "instance" if any(isinstance(m, nn.InstanceNorm2d) for m in after)
                             else "none")
            entry["relu"] = any(isinstance(m, nn.ReLU) for m in after)
        convs[name] = entry
    tensors = {k: list(v.shape) for k, v in model.state_dict().items()
               if not k.endswith("num_batches_tracked")}
    out[arch] = {"convs": convs, "tensors": tensors}
with open(sys.argv[1], "w") as f:
    json.dump(out, f)
)";
  ASSERT_EQ(run_converter(script.string() + " " + described.string()), 0);
  const auto torchvision = nlohmann::json::parse(std::ifstream(described));

  for (Architecture arch : all_archs()) {
    SCOPED_TRACE(to_string(arch));
    const auto& reference = torchvision.at(to_string(arch));
    const auto& convs = reference.at("convs");
    EXPECT_EQ(expected_convs(arch).size(), convs.size());
    for (const ConvSpec& conv : expected_convs(arch)) {
      SCOPED_TRACE(conv.name);
      ASSERT_TRUE(convs.contains(conv.name));
      const auto& tv = convs.at(conv.name);
      EXPECT_EQ(tv.at("shape").get<std::vector<int>>(),
                (std::vector<int>{conv.out_c, conv.in_c, conv.kh, conv.kw}));
      EXPECT_EQ(tv.at("stride").get<std::vector<int>>(),
                (std::vector<int>{conv.stride, conv.stride}));
      EXPECT_EQ(tv.at("padding").get<std::vector<int>>(),
                (std::vector<int>{conv.pad_y, conv.pad_x}));
      EXPECT_EQ(tv.at("bias").get<bool>(), conv.bias);
      if (tv.contains("norm")) {  // a Conv2dNormActivation (bare convs have no norm here)
        const std::string norm = conv.norm == Norm::kBatch      ? "batch"
                                 : conv.norm == Norm::kInstance ? "instance"
                                                                : "none";
        EXPECT_EQ(tv.at("norm").get<std::string>(), norm);
        EXPECT_EQ(tv.at("relu").get<bool>(), conv.activation == Activation::kRelu);
      } else {
        EXPECT_EQ(conv.norm, Norm::kNone);
      }
    }
    std::map<std::string, std::vector<int64_t>> tensors;
    for (const auto& [name, shape] : reference.at("tensors").items())
      tensors[name] = shape.get<std::vector<int64_t>>();
    EXPECT_EQ(expected_tensors(arch), tensors);
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace vkflow::raft
