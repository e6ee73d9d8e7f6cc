// Whole-file reads and writes with errors as values (shared by the io readers).
#pragma once

#include <cstdint>
#include <filesystem>
#include <span>
#include <vector>

#include "vkflow/error.hpp"

namespace vkflow::io {

// Files above this are refused before reading (no flow or image file is that large).
inline constexpr uint64_t kMaxFileBytes = uint64_t{1} << 31;

// kIo when the file is missing or unreadable, kTooLarge above kMaxFileBytes.
Result<std::vector<uint8_t>> read_file_bytes(const std::filesystem::path& path);
// kIo when the file cannot be created or written completely.
Status write_file_bytes(const std::filesystem::path& path, std::span<const uint8_t> bytes);

}  // namespace vkflow::io
