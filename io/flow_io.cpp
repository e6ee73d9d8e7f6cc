#include "vkflow/io/flow_io.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <algorithm>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "vkflow/io/file_bytes.hpp"

namespace vkflow::io {
namespace {

constexpr float kFloMagic = 202021.25f;
constexpr float kFloUnknownThreshold = 1e9f;
constexpr float kFloUnknownValue = 1e10f;
constexpr size_t kFloHeaderBytes = 12;
constexpr double kKittiScale = 64.0;
constexpr double kKittiOffset = 32768.0;

Error format_error(std::string_view name, const std::string& problem) {
  return Error{ErrorCode::kFormat, std::string(name) + ": " + problem};
}

uint32_t load_u32_le(const uint8_t* p) {
  return uint32_t{p[0]} | uint32_t{p[1]} << 8 | uint32_t{p[2]} << 16 | uint32_t{p[3]} << 24;
}
uint32_t load_u32_be(const uint8_t* p) {
  return uint32_t{p[3]} | uint32_t{p[2]} << 8 | uint32_t{p[1]} << 16 | uint32_t{p[0]} << 24;
}
void store_u32_le(uint32_t v, uint8_t* p) {
  for (int i = 0; i < 4; ++i) p[i] = static_cast<uint8_t>(v >> (8 * i));
}
float load_f32(const uint8_t* p, bool little_endian) {
  return std::bit_cast<float>(little_endian ? load_u32_le(p) : load_u32_be(p));
}
void store_f32_le(float v, uint8_t* p) {
  store_u32_le(std::bit_cast<uint32_t>(v), p);
}

// Shared header check: positive, bounded sides.
std::string dimension_problem(int64_t width, int64_t height) {
  if (width <= 0 || height <= 0) {
    return "non-positive dimensions " + std::to_string(width) + "x" + std::to_string(height);
  }
  if (width > kMaxFlowSide || height > kMaxFlowSide) {
    return "dimensions " + std::to_string(width) + "x" + std::to_string(height) +
           " exceed the limit of " + std::to_string(kMaxFlowSide) + " per side";
  }
  return {};
}

std::string size_problem(uint64_t have, uint64_t need, const char* what) {
  if (have < need) {
    return std::string("truncated ") + what + ": " + std::to_string(have) + " bytes, expected " +
           std::to_string(need);
  }
  return std::string("unexpected trailing data after ") + what + ": " + std::to_string(have) +
         " bytes, expected " + std::to_string(need);
}

Status check_writable(const FlowField& flow, const std::filesystem::path& path) {
  if (!is_consistent(flow)) {
    return Error{ErrorCode::kInvalidArgument,
                 "cannot write " + path.string() + ": flow field vectors do not match " +
                     std::to_string(flow.width) + "x" + std::to_string(flow.height)};
  }
  return {};
}

std::string lower_extension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

// --- PFM header tokens ---------------------------------------------------------------

bool is_pfm_space(uint8_t c) {
  return c == ' ' || c == '\t' || c == '\n' || c == '\r';
}

// Reads one whitespace-delimited token starting at `pos` (after skipping whitespace).
// Bounded so a header without whitespace cannot make us scan the whole file.
bool next_token(std::span<const uint8_t> bytes, size_t& pos, std::string& token) {
  constexpr size_t kMaxTokenChars = 32;
  while (pos < bytes.size() && is_pfm_space(bytes[pos])) ++pos;
  token.clear();
  while (pos < bytes.size() && !is_pfm_space(bytes[pos])) {
    if (token.size() == kMaxTokenChars) return false;
    token.push_back(static_cast<char>(bytes[pos++]));
  }
  return !token.empty();
}

bool parse_int(const std::string& token, int64_t& value) {
  const char* end = token.data() + token.size();
  auto [ptr, ec] = std::from_chars(token.data(), end, value);
  return ec == std::errc() && ptr == end;
}

bool parse_double(const std::string& token, double& value) {
  const char* end = token.data() + token.size();
  auto [ptr, ec] = std::from_chars(token.data(), end, value);
  return ec == std::errc() && ptr == end;
}

// --- PNG header (read before decoding, since compressed data cannot bound the output) ---

struct PngHeader {
  int64_t width, height;
  int bit_depth, colour_type;
};

bool read_png_header(std::span<const uint8_t> bytes, PngHeader& header) {
  static constexpr uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  constexpr size_t kIhdrEnd = 8 + 8 + 13;  // signature, length + type, IHDR data
  if (bytes.size() < kIhdrEnd || std::memcmp(bytes.data(), kSignature, 8) != 0 ||
      std::memcmp(bytes.data() + 12, "IHDR", 4) != 0) {
    return false;
  }
  header.width = load_u32_be(bytes.data() + 16);
  header.height = load_u32_be(bytes.data() + 20);
  header.bit_depth = bytes[24];
  header.colour_type = bytes[25];
  return true;
}

}  // namespace

FlowField make_flow_field(int width, int height) {
  FlowField flow;
  flow.width = width;
  flow.height = height;
  const size_t pixels = static_cast<size_t>(std::max(width, 0)) * std::max(height, 0);
  flow.uv.assign(pixels * 2, 0.f);
  flow.valid.assign(pixels, 1);
  return flow;
}

bool is_consistent(const FlowField& flow) {
  if (flow.width <= 0 || flow.height <= 0) return false;
  const size_t pixels = static_cast<size_t>(flow.width) * static_cast<size_t>(flow.height);
  return flow.uv.size() == pixels * 2 && flow.valid.size() == pixels;
}

// --- .flo ---------------------------------------------------------------------------

Result<FlowField> decode_flo(std::span<const uint8_t> bytes, std::string_view name) {
  if (bytes.size() < kFloHeaderBytes) {
    return format_error(name, size_problem(bytes.size(), kFloHeaderBytes, ".flo header"));
  }
  const float magic = load_f32(bytes.data(), true);
  if (magic != kFloMagic) return format_error(name, "bad .flo magic (expected 202021.25)");
  const auto width = static_cast<int32_t>(load_u32_le(bytes.data() + 4));
  const auto height = static_cast<int32_t>(load_u32_le(bytes.data() + 8));
  if (auto problem = dimension_problem(width, height); !problem.empty()) {
    return format_error(name, problem);
  }
  const uint64_t pixels = uint64_t(width) * uint64_t(height);
  const uint64_t need = kFloHeaderBytes + pixels * 8;
  if (bytes.size() != need)
    return format_error(name, size_problem(bytes.size(), need, ".flo data"));

  return capture([&] {
    FlowField flow = make_flow_field(width, height);
    const uint8_t* data = bytes.data() + kFloHeaderBytes;
    for (size_t i = 0; i < pixels; ++i) {
      const float u = load_f32(data + 8 * i, true);
      const float v = load_f32(data + 8 * i + 4, true);
      // `!(|x| <= t)` is also true for NaN, which is unknown as well.
      const bool unknown =
          !(std::fabs(u) <= kFloUnknownThreshold) || !(std::fabs(v) <= kFloUnknownThreshold);
      flow.uv[2 * i] = unknown ? 0.f : u;
      flow.uv[2 * i + 1] = unknown ? 0.f : v;
      flow.valid[i] = unknown ? 0 : 1;
    }
    return flow;
  });
}

Result<FlowField> read_flo(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return bytes.error();
  return decode_flo(*bytes, path.string());
}

Result<std::vector<uint8_t>> encode_flo(const FlowField& flow) {
  if (!is_consistent(flow)) {
    return Error{ErrorCode::kInvalidArgument, "flow field vectors do not match its size"};
  }
  return capture([&] {
    const size_t pixels = flow.valid.size();
    std::vector<uint8_t> bytes(kFloHeaderBytes + pixels * 8);
    store_f32_le(kFloMagic, bytes.data());
    store_u32_le(static_cast<uint32_t>(flow.width), bytes.data() + 4);
    store_u32_le(static_cast<uint32_t>(flow.height), bytes.data() + 8);
    uint8_t* data = bytes.data() + kFloHeaderBytes;
    for (size_t i = 0; i < pixels; ++i) {
      const bool known = flow.valid[i] != 0;
      store_f32_le(known ? flow.uv[2 * i] : kFloUnknownValue, data + 8 * i);
      store_f32_le(known ? flow.uv[2 * i + 1] : kFloUnknownValue, data + 8 * i + 4);
    }
    return bytes;
  });
}

Status write_flo(const std::filesystem::path& path, const FlowField& flow) {
  if (auto status = check_writable(flow, path); !status) return status;
  auto bytes = encode_flo(flow);
  if (!bytes) return bytes.error();
  return write_file_bytes(path, *bytes);
}

// --- KITTI PNG ----------------------------------------------------------------------

Result<FlowField> decode_kitti_png(std::span<const uint8_t> bytes, std::string_view name) {
  PngHeader header{};
  if (!read_png_header(bytes, header)) return format_error(name, "not a PNG file");
  if (auto problem = dimension_problem(header.width, header.height); !problem.empty()) {
    return format_error(name, problem);
  }
  if (header.width * header.height > kMaxPngPixels) {
    return format_error(name, "image of " + std::to_string(header.width * header.height) +
                                  " pixels exceeds the limit");
  }
  if (header.bit_depth != 16 || header.colour_type != 2) {
    return format_error(name, "not a KITTI flow PNG: need 16-bit RGB, found bit depth " +
                                  std::to_string(header.bit_depth) + ", colour type " +
                                  std::to_string(header.colour_type));
  }
  cv::Mat image;
  try {
    // imdecode does not modify its input; the Mat header just cannot take a const pointer.
    const cv::Mat encoded(1, static_cast<int>(bytes.size()), CV_8U,
                          const_cast<uint8_t*>(bytes.data()));
    image = cv::imdecode(encoded, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return format_error(name, std::string("corrupt PNG: ") + e.what());
  }
  if (image.empty()) return format_error(name, "corrupt PNG data");
  if (image.type() != CV_16UC3 || image.cols != header.width || image.rows != header.height) {
    return format_error(name, "PNG decoded to an unexpected layout");
  }
  return capture([&] {
    FlowField flow = make_flow_field(image.cols, image.rows);
    for (int y = 0; y < image.rows; ++y) {
      const auto* row = image.ptr<uint16_t>(y);  // OpenCV order: B, G, R
      for (int x = 0; x < image.cols; ++x) {
        const size_t i = static_cast<size_t>(y) * image.cols + x;
        flow.uv[2 * i] = static_cast<float>((row[3 * x + 2] - kKittiOffset) / kKittiScale);
        flow.uv[2 * i + 1] = static_cast<float>((row[3 * x + 1] - kKittiOffset) / kKittiScale);
        flow.valid[i] = row[3 * x] != 0 ? 1 : 0;
      }
    }
    return flow;
  });
}

Result<FlowField> read_kitti_png(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return bytes.error();
  return decode_kitti_png(*bytes, path.string());
}

Status write_kitti_png(const std::filesystem::path& path, const FlowField& flow) {
  if (auto status = check_writable(flow, path); !status) return status;
  auto encode = [](float value) -> uint16_t {
    if (!std::isfinite(value)) return static_cast<uint16_t>(kKittiOffset);
    const double code = std::round(value * kKittiScale + kKittiOffset);
    return static_cast<uint16_t>(std::clamp(code, 0.0, 65535.0));
  };
  auto encoded = capture([&] {
    cv::Mat image(flow.height, flow.width, CV_16UC3);
    for (int y = 0; y < flow.height; ++y) {
      auto* row = image.ptr<uint16_t>(y);
      for (int x = 0; x < flow.width; ++x) {
        const size_t i = static_cast<size_t>(y) * flow.width + x;
        const float u = flow.uv[2 * i], v = flow.uv[2 * i + 1];
        const bool valid = flow.valid[i] != 0 && std::isfinite(u) && std::isfinite(v);
        row[3 * x] = valid ? 1 : 0;
        row[3 * x + 1] = encode(v);
        row[3 * x + 2] = encode(u);
      }
    }
    std::vector<uint8_t> png;
    if (!cv::imencode(".png", image, png)) fail(ErrorCode::kInternal, "PNG encoding failed");
    return png;
  });
  if (!encoded) return encoded.error();
  return write_file_bytes(path, *encoded);
}

// --- PFM ----------------------------------------------------------------------------

Result<FlowField> decode_pfm(std::span<const uint8_t> bytes, std::string_view name) {
  if (bytes.size() < 3 || bytes[0] != 'P' || (bytes[1] != 'F' && bytes[1] != 'f') ||
      !is_pfm_space(bytes[2])) {
    return format_error(name, "bad PFM magic (expected PF or Pf)");
  }
  if (bytes[1] == 'f') return format_error(name, "single-channel PFM (Pf) holds no flow");
  size_t pos = 2;
  std::string token;
  int64_t width = 0, height = 0;
  double scale = 0;
  if (!next_token(bytes, pos, token) || !parse_int(token, width) ||
      !next_token(bytes, pos, token) || !parse_int(token, height)) {
    return format_error(name, "bad PFM dimensions");
  }
  if (auto problem = dimension_problem(width, height); !problem.empty()) {
    return format_error(name, problem);
  }
  if (!next_token(bytes, pos, token) || !parse_double(token, scale) || !std::isfinite(scale) ||
      scale == 0) {
    return format_error(name, "bad PFM scale");
  }
  // Exactly one whitespace byte separates the header from the data.
  if (pos >= bytes.size() || !is_pfm_space(bytes[pos])) {
    return format_error(name, "truncated PFM header");
  }
  ++pos;
  const bool little_endian = scale < 0;
  const uint64_t pixels = uint64_t(width) * uint64_t(height);
  const uint64_t data_bytes = bytes.size() - pos;
  int channels = 3;
  if (data_bytes == pixels * 2 * 4) {
    channels = 2;
  } else if (data_bytes != pixels * 3 * 4) {
    return format_error(name, size_problem(data_bytes, pixels * 3 * 4, "PFM data"));
  }
  return capture([&] {
    FlowField flow = make_flow_field(static_cast<int>(width), static_cast<int>(height));
    const uint8_t* data = bytes.data() + pos;
    for (int64_t file_row = 0; file_row < height; ++file_row) {
      const int64_t y = height - 1 - file_row;  // PFM stores the bottom row first
      for (int64_t x = 0; x < width; ++x) {
        const uint8_t* texel = data + (file_row * width + x) * channels * 4;
        const float u = load_f32(texel, little_endian);
        const float v = load_f32(texel + 4, little_endian);
        const size_t i = static_cast<size_t>(y * width + x);
        const bool valid = std::isfinite(u) && std::isfinite(v);
        flow.uv[2 * i] = valid ? u : 0.f;
        flow.uv[2 * i + 1] = valid ? v : 0.f;
        flow.valid[i] = valid ? 1 : 0;
      }
    }
    return flow;
  });
}

Result<FlowField> read_pfm(const std::filesystem::path& path) {
  auto bytes = read_file_bytes(path);
  if (!bytes) return bytes.error();
  return decode_pfm(*bytes, path.string());
}

Result<std::vector<uint8_t>> encode_pfm(const FlowField& flow) {
  if (!is_consistent(flow)) {
    return Error{ErrorCode::kInvalidArgument, "flow field vectors do not match its size"};
  }
  return capture([&] {
    const std::string header =
        "PF\n" + std::to_string(flow.width) + " " + std::to_string(flow.height) + "\n-1\n";
    const size_t pixels = flow.valid.size();
    std::vector<uint8_t> bytes(header.size() + pixels * 12);
    std::memcpy(bytes.data(), header.data(), header.size());
    uint8_t* data = bytes.data() + header.size();
    const float nan = std::numeric_limits<float>::quiet_NaN();
    for (int file_row = 0; file_row < flow.height; ++file_row) {
      const int y = flow.height - 1 - file_row;
      for (int x = 0; x < flow.width; ++x) {
        const size_t i = static_cast<size_t>(y) * flow.width + x;
        uint8_t* texel = data + (static_cast<size_t>(file_row) * flow.width + x) * 12;
        const bool valid = flow.valid[i] != 0;
        store_f32_le(valid ? flow.uv[2 * i] : nan, texel);
        store_f32_le(valid ? flow.uv[2 * i + 1] : nan, texel + 4);
        store_f32_le(0.f, texel + 8);
      }
    }
    return bytes;
  });
}

Status write_pfm(const std::filesystem::path& path, const FlowField& flow) {
  if (auto status = check_writable(flow, path); !status) return status;
  auto bytes = encode_pfm(flow);
  if (!bytes) return bytes.error();
  return write_file_bytes(path, *bytes);
}

// --- by extension -------------------------------------------------------------------

Result<FlowField> read_flow(const std::filesystem::path& path) {
  const std::string ext = lower_extension(path);
  if (ext == ".flo") return read_flo(path);
  if (ext == ".png") return read_kitti_png(path);
  if (ext == ".pfm") return read_pfm(path);
  return Error{ErrorCode::kUnsupported,
               path.string() + ": unknown flow file extension (use .flo, .png or .pfm)"};
}

Status write_flow(const std::filesystem::path& path, const FlowField& flow) {
  const std::string ext = lower_extension(path);
  if (ext == ".flo") return write_flo(path, flow);
  if (ext == ".png") return write_kitti_png(path, flow);
  if (ext == ".pfm") return write_pfm(path, flow);
  return Error{ErrorCode::kUnsupported,
               path.string() + ": unknown flow file extension (use .flo, .png or .pfm)"};
}

}  // namespace vkflow::io
