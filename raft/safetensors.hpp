// A strict reader and a writer for the safetensors container:
//   8 bytes  little-endian u64 N = header length
//   N bytes  JSON object: {"__metadata__": {str: str}, name: {"dtype", "shape", "data_offsets"}}
//   rest     the data section; data_offsets [begin, end) are relative to its start.
// Every malformed input is an Error (kFormat, kIo or kUnsupported) whose message names the
// tensor and the problem; nothing is trusted before it is checked.
#pragma once

#include <cstdint>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "runtime/error.hpp"

namespace vkflow::st {

enum class DType { kF64, kF32, kF16, kBF16, kI64, kI32, kI16, kI8, kU8, kBool };

const char* to_string(DType dtype);  // the file's spelling: "F32", "U8", ...
size_t element_size(DType dtype);

struct Tensor {
  DType dtype = DType::kF32;
  std::vector<int64_t> shape;
  std::vector<uint8_t> bytes;  // little-endian, row-major, exactly element_count() * size

  size_t element_count() const;
};

struct File {
  std::map<std::string, std::string> metadata;  // the "__metadata__" entry
  std::map<std::string, Tensor> tensors;
  const Tensor* find(const std::string& name) const;  // nullptr if absent
};

// Header lengths above this are rejected before any allocation (the format's own limit).
inline constexpr uint64_t kMaxHeaderBytes = 100u << 20;

// "[2, 3, 4]": a shape as error messages print it.
std::string shape_string(const std::vector<int64_t>& shape);

Result<File> read_safetensors(std::span<const uint8_t> bytes);
Result<File> read_safetensors(const std::filesystem::path& path);

std::vector<uint8_t> serialize_safetensors(const std::map<std::string, Tensor>& tensors,
                                           const std::map<std::string, std::string>& metadata = {});
Status write_safetensors(const std::filesystem::path& path,
                         const std::map<std::string, Tensor>& tensors,
                         const std::map<std::string, std::string>& metadata = {});

// Element conversion. F32, F16, BF16, F64 and U8 convert to float; other dtypes are an error.
Result<std::vector<float>> to_float32(const Tensor& tensor, const std::string& name);

// Builders for writers and tests; kInvalidArgument when the shape and the value count differ.
Result<Tensor> make_f32(std::vector<int64_t> shape, std::span<const float> values);
Result<Tensor> make_f16(std::vector<int64_t> shape, std::span<const float> values);  // nearest even
Result<Tensor> make_u8(std::vector<int64_t> shape, std::span<const uint8_t> values);

float half_to_float(uint16_t half);
uint16_t float_to_half(float value);

}  // namespace vkflow::st
