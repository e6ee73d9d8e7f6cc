#include "raft/safetensors.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <tuple>

#include <nlohmann/json.hpp>

// The file format is little-endian and tensors are copied byte for byte.
static_assert(std::endian::native == std::endian::little, "vkflow assumes a little-endian host");

namespace vkflow::st {
namespace {

using nlohmann::json;

struct DTypeName {
  DType dtype;
  const char* name;
  size_t size;
};

constexpr DTypeName kDTypes[] = {
    {DType::kF64, "F64", 8},   {DType::kF32, "F32", 4}, {DType::kF16, "F16", 2},
    {DType::kBF16, "BF16", 2}, {DType::kI64, "I64", 8}, {DType::kI32, "I32", 4},
    {DType::kI16, "I16", 2},   {DType::kI8, "I8", 1},   {DType::kU8, "U8", 1},
    {DType::kBool, "BOOL", 1},
};

// Text from the file as it may be shown on a terminal: every byte outside printable ASCII as
// \xNN (no control sequence reaches the terminal) and at most `limit` bytes of it. Printable
// output stays as it is, so escaping twice changes nothing.
std::string printable(std::string_view text, size_t limit) {
  std::string out;
  for (size_t i = 0; i < text.size() && i < limit; ++i) {
    const auto c = static_cast<unsigned char>(text[i]);
    if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      char hex[8];
      std::snprintf(hex, sizeof hex, "\\x%02x", c);
      out += hex;
    }
  }
  if (text.size() > limit) out.append("...(").append(std::to_string(text.size())).append(" bytes)");
  return out;
}

// Messages quote the file (names, the JSON parser's excerpt): escaped once, here.
[[noreturn]] void format_error(const std::string& message) {
  fail(ErrorCode::kFormat, printable(message, 1000));
}

std::string in_quotes(const std::string& name) {
  std::string quoted(1, '\'');
  quoted.append(printable(name, 120)).push_back('\'');
  return quoted;
}

}  // namespace

std::string shape_string(const std::vector<int64_t>& shape) {
  std::ostringstream out;
  out << "[";
  for (size_t i = 0; i < shape.size(); ++i) out << (i ? ", " : "") << shape[i];
  out << "]";
  return out.str();
}

namespace {

DType parse_dtype(const json& value, const std::string& tensor) {
  if (!value.is_string())
    format_error("tensor " + in_quotes(tensor) + ": \"dtype\" is not a string");
  const auto name = value.get<std::string>();
  for (const auto& entry : kDTypes)
    if (name == entry.name) return entry.dtype;
  fail(ErrorCode::kUnsupported,
       "unsupported dtype " + printable(name, 120) + " for tensor " + in_quotes(tensor));
}

// A JSON number that is a non-negative integer; floats and negatives are malformed.
uint64_t non_negative_integer(const json& value, const std::string& tensor, const char* field) {
  if (value.is_number_unsigned()) return value.get<uint64_t>();
  if (value.is_number_integer())
    format_error("tensor " + in_quotes(tensor) + ": negative value " + value.dump() + " in \"" +
                 field + "\"");
  format_error("tensor " + in_quotes(tensor) + ": \"" + field + "\" holds a non-integer value " +
               value.dump());
}

// Product of the dims, rejecting anything that could overflow a byte count.
uint64_t checked_element_count(const std::vector<uint64_t>& dims, const std::string& tensor) {
  constexpr uint64_t kLimit = uint64_t{1} << 60;
  uint64_t count = 1;
  for (uint64_t dim : dims) {
    if (dim > kLimit || (dim != 0 && count > kLimit / dim))
      format_error("tensor " + in_quotes(tensor) + ": shape overflows (element count beyond 2^60)");
    count *= dim;
  }
  return count;
}

// Parses the header JSON and reports duplicated keys, which nlohmann would silently merge.
json parse_header(std::string_view text) {
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  bool duplicate_is_tensor = false;
  auto on_event = [&](int /*depth*/, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
        open_objects.emplace_back();
        break;
      case json::parse_event_t::object_end:
        if (!open_objects.empty()) open_objects.pop_back();
        break;
      case json::parse_event_t::key:
        if (!open_objects.empty() && duplicate.empty()) {
          auto key = parsed.get<std::string>();
          if (!open_objects.back().insert(key).second) {
            duplicate = key;
            duplicate_is_tensor = open_objects.size() == 1;
          }
        }
        break;
      default:
        break;
    }
    return true;
  };
  json header;
  try {
    header = json::parse(text.begin(), text.end(), on_event);
  } catch (const json::exception& e) {
    // The parser's message quotes what it last read: a short excerpt of it is enough.
    format_error(std::string("header is not valid JSON: ") + printable(e.what(), 200));
  }
  if (!duplicate.empty()) {
    if (duplicate_is_tensor) format_error("duplicate tensor name " + in_quotes(duplicate));
    format_error("duplicate key " + in_quotes(duplicate) + " inside the header");
  }
  if (!header.is_object()) format_error("header is not a JSON object");
  return header;
}

std::map<std::string, std::string> parse_metadata(const json& value) {
  if (!value.is_object()) format_error("\"__metadata__\" is not an object");
  std::map<std::string, std::string> metadata;
  for (const auto& [key, item] : value.items()) {
    if (!item.is_string())
      format_error("\"__metadata__\" entry " + in_quotes(key) + " is not a string");
    metadata[key] = item.get<std::string>();
  }
  return metadata;
}

struct Range {
  uint64_t begin, end;
  std::string name;
};

// What a file that is not safetensors is, when its first bytes say so: the usual mistake is
// handing over the PyTorch checkpoint itself.
void refuse_pytorch_checkpoint(std::span<const uint8_t> bytes) {
  const auto starts_with = [&](std::string_view magic) {
    return bytes.size() >= magic.size() &&
           std::memcmp(bytes.data(), magic.data(), magic.size()) == 0;
  };
  // torch.save writes a zip archive (since PyTorch 1.6) or, before that, a pickle whose
  // protocol opcode is 0x80 followed by the protocol number (2 to 5).
  const char* kind = starts_with("PK\x03\x04") ? "a zip archive"
                     : bytes.size() >= 2 && bytes[0] == 0x80 && bytes[1] >= 2 && bytes[1] <= 5
                         ? "a pickle"
                         : nullptr;
  if (kind)
    fail(ErrorCode::kFormat,
         std::string("this is ") + kind +
             " (a PyTorch checkpoint such as raft-small.pth or a torchvision state dict), not "
             "vkflow safetensors weights",
         ErrorHint::kConvertCheckpoint);
}

File parse(std::span<const uint8_t> bytes) {
  refuse_pytorch_checkpoint(bytes);
  if (bytes.size() < 8)
    format_error("file is shorter than the 8-byte header length (" + std::to_string(bytes.size()) +
                 " bytes)");
  uint64_t header_length = 0;
  for (int i = 7; i >= 0; --i) header_length = (header_length << 8) | bytes[i];
  if (header_length > kMaxHeaderBytes)
    format_error("header length " + std::to_string(header_length) + " is absurdly large (limit " +
                 std::to_string(kMaxHeaderBytes) + ")");
  if (header_length > bytes.size() - 8)
    format_error("header length " + std::to_string(header_length) +
                 " runs past the end of the file (" + std::to_string(bytes.size()) + " bytes)");

  const std::string_view text(reinterpret_cast<const char*>(bytes.data() + 8), header_length);
  const json header = parse_header(text);
  const auto data = bytes.subspan(8 + header_length);

  File file;
  std::vector<Range> ranges;
  for (const auto& [name, entry] : header.items()) {
    if (name == "__metadata__") {
      file.metadata = parse_metadata(entry);
      continue;
    }
    if (!entry.is_object()) format_error("tensor " + in_quotes(name) + ": entry is not an object");
    for (const char* field : {"dtype", "shape", "data_offsets"})
      if (!entry.contains(field))
        format_error("tensor " + in_quotes(name) + ": missing \"" + field + "\"");

    Tensor tensor;
    tensor.dtype = parse_dtype(entry["dtype"], name);

    const json& shape = entry["shape"];
    if (!shape.is_array())
      format_error("tensor " + in_quotes(name) + ": \"shape\" is not an array");
    std::vector<uint64_t> dims;
    for (const auto& dim : shape) dims.push_back(non_negative_integer(dim, name, "shape"));
    const uint64_t count = checked_element_count(dims, name);
    for (uint64_t dim : dims) tensor.shape.push_back(static_cast<int64_t>(dim));

    const json& offsets = entry["data_offsets"];
    if (!offsets.is_array() || offsets.size() != 2)
      format_error("tensor " + in_quotes(name) + ": \"data_offsets\" is not a pair [begin, end]");
    const uint64_t begin = non_negative_integer(offsets[0], name, "data_offsets");
    const uint64_t end = non_negative_integer(offsets[1], name, "data_offsets");
    const std::string offsets_text = "[" + std::to_string(begin) + ", " + std::to_string(end) + "]";
    if (begin > end)
      format_error("tensor " + in_quotes(name) + ": data_offsets " + offsets_text +
                   " have begin > end");
    if (end > data.size())
      format_error("tensor " + in_quotes(name) + ": data_offsets " + offsets_text +
                   " out of range: the data section holds " + std::to_string(data.size()) +
                   " bytes (file truncated?)");
    const uint64_t expected_bytes = count * element_size(tensor.dtype);
    if (end - begin != expected_bytes)
      format_error("tensor " + in_quotes(name) + ": data_offsets " + offsets_text + " span " +
                   std::to_string(end - begin) + " bytes but shape " + shape_string(tensor.shape) +
                   " of " + to_string(tensor.dtype) + " needs " + std::to_string(expected_bytes));

    tensor.bytes.assign(data.begin() + begin, data.begin() + end);
    ranges.push_back({begin, end, name});
    file.tensors.emplace(name, std::move(tensor));
  }

  std::sort(ranges.begin(), ranges.end(), [](const Range& a, const Range& b) {
    return std::tie(a.begin, a.end) < std::tie(b.begin, b.end);
  });
  for (size_t i = 1; i < ranges.size(); ++i) {
    const Range& previous = ranges[i - 1];
    const Range& current = ranges[i];
    // Empty tensors occupy no bytes and cannot overlap anything.
    if (current.begin < previous.end && current.begin != current.end)
      format_error("tensors " + in_quotes(previous.name) + " and " + in_quotes(current.name) +
                   " have overlapping data_offsets");
  }
  return file;
}

std::vector<uint8_t> read_whole_file(const std::filesystem::path& path) {
  std::error_code error;
  const auto status = std::filesystem::status(path, error);
  if (std::filesystem::is_directory(status))
    fail(ErrorCode::kIo, path.string() + " is a folder, not a weights file");
  if (std::filesystem::exists(status) && !std::filesystem::is_regular_file(status))
    fail(ErrorCode::kIo, path.string() + " is not a regular file (a device, pipe or socket)");
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) fail(ErrorCode::kIo, "cannot open " + path.string());
  const std::streamoff size = in.tellg();
  if (size < 0) fail(ErrorCode::kIo, "cannot determine the size of " + path.string());
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  in.seekg(0);
  if (!in.read(reinterpret_cast<char*>(bytes.data()), size))
    fail(ErrorCode::kIo, "cannot read " + path.string());
  return bytes;
}

template <class T>
Tensor make_tensor(DType dtype, std::vector<int64_t> shape, std::span<const T> values) {
  Tensor tensor;
  tensor.dtype = dtype;
  tensor.shape = std::move(shape);
  if (tensor.element_count() != values.size())
    fail(ErrorCode::kInvalidArgument, "tensor shape " + shape_string(tensor.shape) + " needs " +
                                          std::to_string(tensor.element_count()) + " values, got " +
                                          std::to_string(values.size()));
  tensor.bytes.resize(values.size() * sizeof(T));
  // An empty tensor's span may be null, and memcpy's pointers must never be (even for 0 bytes).
  if (!values.empty()) std::memcpy(tensor.bytes.data(), values.data(), tensor.bytes.size());
  return tensor;
}

}  // namespace

const char* to_string(DType dtype) {
  for (const auto& entry : kDTypes)
    if (entry.dtype == dtype) return entry.name;
  return "?";
}

size_t element_size(DType dtype) {
  for (const auto& entry : kDTypes)
    if (entry.dtype == dtype) return entry.size;
  return 0;
}

size_t Tensor::element_count() const {
  size_t count = 1;
  for (int64_t dim : shape) count *= static_cast<size_t>(dim);
  return count;
}

const Tensor* File::find(const std::string& name) const {
  auto it = tensors.find(name);
  return it == tensors.end() ? nullptr : &it->second;
}

Result<File> read_safetensors(std::span<const uint8_t> bytes) {
  return capture([&] { return parse(bytes); });
}

Result<File> read_safetensors(const std::filesystem::path& path) {
  return capture([&] {
    const auto bytes = read_whole_file(path);
    try {
      return parse(bytes);
    } catch (const Exception& e) {
      fail(e.error().code, path.filename().string() + ": " + e.error().message, e.error().hint);
    }
  });
}

std::vector<uint8_t> serialize_safetensors(const std::map<std::string, Tensor>& tensors,
                                           const std::map<std::string, std::string>& metadata) {
  json header = json::object();
  if (!metadata.empty()) header["__metadata__"] = metadata;
  uint64_t offset = 0;
  for (const auto& [name, tensor] : tensors) {
    header[name] = {{"dtype", to_string(tensor.dtype)},
                    {"shape", tensor.shape},
                    {"data_offsets", {offset, offset + tensor.bytes.size()}}};
    offset += tensor.bytes.size();
  }
  std::string text = header.dump();
  text.resize((text.size() + 7) / 8 * 8, ' ');  // keeps the data section 8-byte aligned

  const uint64_t header_length = text.size();
  std::vector<uint8_t> out(8 + header_length + offset);
  for (int i = 0; i < 8; ++i) out[i] = static_cast<uint8_t>(header_length >> (8 * i));
  std::memcpy(out.data() + 8, text.data(), header_length);
  size_t position = 8 + header_length;
  for (const auto& [name, tensor] : tensors) {
    if (!tensor.bytes.empty())
      std::memcpy(out.data() + position, tensor.bytes.data(), tensor.bytes.size());
    position += tensor.bytes.size();
  }
  return out;
}

Status write_safetensors(const std::filesystem::path& path,
                         const std::map<std::string, Tensor>& tensors,
                         const std::map<std::string, std::string>& metadata) {
  return capture([&] {
    const auto bytes = serialize_safetensors(tensors, metadata);
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) fail(ErrorCode::kIo, "cannot create " + path.string());
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
    if (!out) fail(ErrorCode::kIo, "cannot write " + path.string());
  });
}

float half_to_float(uint16_t half) {
  const uint32_t sign = static_cast<uint32_t>(half & 0x8000u) << 16;
  const uint32_t exponent = (half >> 10) & 0x1fu;
  const uint32_t mantissa = half & 0x3ffu;
  if (exponent == 0) {  // zero or subnormal: mantissa * 2^-24
    const float magnitude = std::ldexp(static_cast<float>(mantissa), -24);
    return sign ? -magnitude : magnitude;
  }
  if (exponent == 31) return std::bit_cast<float>(sign | 0x7f800000u | (mantissa << 13));
  return std::bit_cast<float>(sign | ((exponent + 112u) << 23) | (mantissa << 13));
}

uint16_t float_to_half(float value) {
  const uint32_t bits = std::bit_cast<uint32_t>(value);
  const uint32_t sign = (bits >> 16) & 0x8000u;
  const uint32_t exponent = (bits >> 23) & 0xffu;
  uint32_t mantissa = bits & 0x7fffffu;
  if (exponent == 0xff) return static_cast<uint16_t>(sign | 0x7c00u | (mantissa ? 0x200u : 0u));
  const int half_exponent = static_cast<int>(exponent) - 127 + 15;
  if (half_exponent >= 31) return static_cast<uint16_t>(sign | 0x7c00u);  // overflow to inf
  if (half_exponent <= 0) {
    if (half_exponent < -10) return static_cast<uint16_t>(sign);  // below half the smallest
    mantissa |= 0x800000u;
    const int shift = 14 - half_exponent;
    uint32_t half_mantissa = mantissa >> shift;
    const uint32_t remainder = mantissa & ((1u << shift) - 1);
    const uint32_t halfway = 1u << (shift - 1);
    if (remainder > halfway || (remainder == halfway && (half_mantissa & 1u))) ++half_mantissa;
    return static_cast<uint16_t>(sign | half_mantissa);
  }
  uint32_t half = sign | (static_cast<uint32_t>(half_exponent) << 10) | (mantissa >> 13);
  const uint32_t remainder = mantissa & 0x1fffu;
  // Round to nearest even; a carry out of the mantissa correctly bumps the exponent.
  if (remainder > 0x1000u || (remainder == 0x1000u && (half & 1u))) ++half;
  return static_cast<uint16_t>(half);
}

Result<std::vector<float>> to_float32(const Tensor& tensor, const std::string& name) {
  return capture([&] {
    const size_t count = tensor.element_count();
    if (tensor.bytes.size() != count * element_size(tensor.dtype))
      format_error("tensor " + in_quotes(name) + ": byte size does not match its shape");
    std::vector<float> out(count);
    const uint8_t* src = tensor.bytes.data();
    switch (tensor.dtype) {
      case DType::kF32:
        std::memcpy(out.data(), src, count * sizeof(float));
        break;
      case DType::kF64:
        for (size_t i = 0; i < count; ++i) {
          double value;
          std::memcpy(&value, src + 8 * i, 8);
          out[i] = static_cast<float>(value);
        }
        break;
      case DType::kF16:
      case DType::kBF16:
        for (size_t i = 0; i < count; ++i) {
          uint16_t raw;
          std::memcpy(&raw, src + 2 * i, 2);
          out[i] = tensor.dtype == DType::kF16 ? half_to_float(raw)
                                               : std::bit_cast<float>(uint32_t{raw} << 16);
        }
        break;
      case DType::kU8:
        for (size_t i = 0; i < count; ++i) out[i] = static_cast<float>(src[i]);
        break;
      default:
        fail(ErrorCode::kUnsupported, std::string("tensor ") + in_quotes(name) + ": dtype " +
                                          to_string(tensor.dtype) + " cannot be read as float");
    }
    return out;
  });
}

Result<Tensor> make_f32(std::vector<int64_t> shape, std::span<const float> values) {
  return capture([&] { return make_tensor(DType::kF32, std::move(shape), values); });
}

Result<Tensor> make_f16(std::vector<int64_t> shape, std::span<const float> values) {
  return capture([&] {
    std::vector<uint16_t> halves(values.size());
    for (size_t i = 0; i < values.size(); ++i) halves[i] = float_to_half(values[i]);
    return make_tensor(DType::kF16, std::move(shape), std::span<const uint16_t>(halves));
  });
}

Result<Tensor> make_u8(std::vector<int64_t> shape, std::span<const uint8_t> values) {
  return capture([&] { return make_tensor(DType::kU8, std::move(shape), values); });
}

}  // namespace vkflow::st
