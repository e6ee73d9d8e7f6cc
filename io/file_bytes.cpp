#include "vkflow/io/file_bytes.hpp"

#include <fstream>
#include <string>
#include <system_error>

namespace vkflow::io {

Result<std::vector<uint8_t>> read_file_bytes(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return Error{ErrorCode::kIo, "cannot read " + path.string() + ": no such file"};
  }
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) return Error{ErrorCode::kIo, "cannot read " + path.string() + ": " + ec.message()};
  if (size > kMaxFileBytes) {
    return Error{ErrorCode::kTooLarge, path.string() + ": file of " + std::to_string(size) +
                                           " bytes is larger than any supported file"};
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error{ErrorCode::kIo, "cannot open " + path.string()};
  std::vector<uint8_t> bytes(static_cast<size_t>(size));
  in.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (in.gcount() != static_cast<std::streamsize>(bytes.size())) {
    return Error{ErrorCode::kIo, "short read from " + path.string()};
  }
  return bytes;
}

Status write_file_bytes(const std::filesystem::path& path, std::span<const uint8_t> bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) return Error{ErrorCode::kIo, "cannot create " + path.string()};
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
  out.close();
  if (!out) return Error{ErrorCode::kIo, "cannot write " + path.string()};
  return {};
}

}  // namespace vkflow::io
