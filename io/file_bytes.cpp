#include "vkflow/io/file_bytes.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <random>
#include <string>
#include <system_error>

namespace vkflow::io {
namespace {

Error io_error(const std::filesystem::path& path, const std::string& what, int error_number) {
  return Error{ErrorCode::kIo,
               "cannot " + what + " " + path.string() + ": " + std::strerror(error_number)};
}

// The folder a relative file name lives in ("" means the current one).
std::filesystem::path parent_folder(const std::filesystem::path& path) {
  const auto parent = path.parent_path();
  return parent.empty() ? std::filesystem::path(".") : parent;
}

// "<dir>/.<name>.<random>.tmp": in the target's folder, so the final rename stays on one file
// system and is atomic.
std::filesystem::path temporary_name(const std::filesystem::path& path) {
  std::random_device entropy;
  std::string name = ".";
  name.append(path.filename().string());
  name.append(".").append(std::to_string(entropy())).append(std::to_string(::getpid()));
  name.append(".tmp");
  return parent_folder(path) / name;
}

// Writes everything or returns errno; retries short writes and EINTR.
int write_all(int fd, std::span<const uint8_t> bytes) {
  size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno;
    }
    done += static_cast<size_t>(n);
  }
  return 0;
}

}  // namespace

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

Status check_output_path(const std::filesystem::path& path) {
  if (path.empty() || path.filename().empty())
    return Error{ErrorCode::kInvalidArgument,
                 "cannot write '" + path.string() + "': not a file name (a folder?)"};
  struct stat info {};
  if (::lstat(path.c_str(), &info) == 0) {
    if (S_ISLNK(info.st_mode))
      return Error{ErrorCode::kInvalidArgument,
                   "refusing to write " + path.string() +
                       ": it is a symbolic link (write to its target's path instead)"};
    if (S_ISDIR(info.st_mode))
      return Error{ErrorCode::kInvalidArgument,
                   "cannot write " + path.string() + ": it is a directory"};
    if (!S_ISREG(info.st_mode))
      return Error{ErrorCode::kInvalidArgument,
                   "cannot write " + path.string() + ": not a regular file"};
  } else if (errno != ENOENT) {
    return io_error(path, "write", errno);
  }
  const auto folder = parent_folder(path);
  struct stat folder_info {};
  if (::stat(folder.c_str(), &folder_info) != 0) return io_error(path, "write", errno);
  if (!S_ISDIR(folder_info.st_mode))
    return Error{ErrorCode::kIo,
                 "cannot write " + path.string() + ": " + folder.string() + " is not a folder"};
  // The temporary file is created in the folder, so the folder itself must be writable.
  if (::access(folder.c_str(), W_OK | X_OK) != 0) return io_error(path, "write", errno);
  return {};
}

Status write_file_bytes(const std::filesystem::path& path, std::span<const uint8_t> bytes) {
  if (auto usable = check_output_path(path); !usable.ok()) return usable;
  const auto temporary = temporary_name(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
  if (fd < 0) return io_error(path, "create a temporary file for", errno);
  // From here on every failure removes the temporary file; the target is untouched.
  auto abandon = [&](const std::string& what, int error_number) {
    ::close(fd);
    ::unlink(temporary.c_str());
    return io_error(path, what, error_number);
  };
  if (const int error_number = write_all(fd, bytes)) return abandon("write", error_number);
  // On the device before the rename, so a crash leaves the old file or the new, never half.
  if (::fsync(fd) != 0) return abandon("flush", errno);
  if (::close(fd) != 0) {
    const int error_number = errno;
    ::unlink(temporary.c_str());
    return io_error(path, "write", error_number);
  }
  if (::rename(temporary.c_str(), path.c_str()) != 0) {
    const int error_number = errno;
    ::unlink(temporary.c_str());
    return io_error(path, "replace", error_number);
  }
  return {};
}

}  // namespace vkflow::io
