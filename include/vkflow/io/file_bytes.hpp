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
// Whether `path` can be written by write_file_bytes, checked without writing anything (so a
// tool can refuse a bad output before computing): kInvalidArgument when it names a folder, a
// symbolic link or another non-regular file; kIo (with the OS reason) when its folder is
// missing, not a folder or not writable.
Status check_output_path(const std::filesystem::path& path);
// Writes to a temporary file in the same folder, flushes it to the device, then renames it
// over `path`: on any failure the previous file is untouched and the temporary removed.
// Errors as check_output_path, and kIo naming the OS reason (errno) for a failed write.
Status write_file_bytes(const std::filesystem::path& path, std::span<const uint8_t> bytes);

}  // namespace vkflow::io
