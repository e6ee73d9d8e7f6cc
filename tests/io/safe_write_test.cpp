// Output files are replaced atomically: written to a temporary file in the same folder, flushed,
// then renamed over the target. A failed write leaves the previous file as it was and no
// temporary behind; symbolic links and folders are refused; errors carry the OS reason.
#include <gtest/gtest.h>
#include <linux/capability.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "io_test_util.hpp"
#include "vkflow/io/file_bytes.hpp"
#include "vkflow/io/flow_io.hpp"
#include "vkflow/io/image_io.hpp"

namespace vkflow::io {
namespace {

namespace fs = std::filesystem;
using vkflow::testing::asymmetric_flow;
using vkflow::testing::ScratchDir;

std::vector<uint8_t> bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::string text_of(const fs::path& path) {
  const auto bytes = bytes_of(path);
  return {bytes.begin(), bytes.end()};
}

std::vector<std::string> names_in(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir)) names.push_back(entry.path().filename());
  std::sort(names.begin(), names.end());
  return names;
}

void expect_message_has(const Status& status, const std::string& part) {
  ASSERT_FALSE(status.ok()) << "expected an error containing " << part;
  EXPECT_NE(status.error().message.find(part), std::string::npos)
      << "\"" << status.error().message << "\" lacks \"" << part << "\"";
}

// Files may grow to `bytes` at most while alive: a write past it fails with EFBIG, as a full
// disk fails with ENOSPC, after the file was created and partly written.
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    previous_signal_ = std::signal(SIGXFSZ, SIG_IGN);
    ::getrlimit(RLIMIT_FSIZE, &previous_);
    rlimit limit = previous_;
    limit.rlim_cur = bytes;
    ::setrlimit(RLIMIT_FSIZE, &limit);
  }
  ~FileSizeLimit() {
    ::setrlimit(RLIMIT_FSIZE, &previous_);
    std::signal(SIGXFSZ, previous_signal_);
  }
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;

 private:
  rlimit previous_{};
  void (*previous_signal_)(int) = SIG_DFL;
};

TEST(SafeWrite, ReplacesTheFileAndLeavesNoTemporary) {
  ScratchDir dir;
  ASSERT_TRUE(write_flow(dir / "a.flo", asymmetric_flow(3, 2)).ok());
  const auto second = asymmetric_flow(5, 4);
  ASSERT_TRUE(write_flow(dir / "a.flo", second).ok());
  EXPECT_EQ(bytes_of(dir / "a.flo"), encode_flo(second).value());
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"a.flo"});
}

TEST(SafeWrite, KeepsTheOldFileWhenTheWriteFails) {
  ScratchDir dir;
  const fs::path target = dir / "a.flo";
  ASSERT_TRUE(write_flow(target, asymmetric_flow(3, 2)).ok());
  const auto old_bytes = bytes_of(target);
  Status status;
  {
    const FileSizeLimit limit(1024);  // the new file needs 64·64·8 + 12 bytes
    status = write_flow(target, asymmetric_flow(64, 64));
  }
  expect_message_has(status, std::strerror(EFBIG));
  expect_message_has(status, target.string());
  EXPECT_EQ(status.error().code, ErrorCode::kIo);
  EXPECT_EQ(bytes_of(target), old_bytes) << "the previous file was damaged";
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"a.flo"}) << "temporary left behind";
}

TEST(SafeWrite, RefusesASymbolicLink) {
  ScratchDir dir;
  const fs::path victim = dir / "victim.txt";
  std::ofstream(victim) << "keep me";
  fs::create_symlink(victim, dir / "link.flo");
  const Status status = write_flow(dir / "link.flo", asymmetric_flow(2, 2));
  EXPECT_EQ(status.error().code, ErrorCode::kInvalidArgument);
  expect_message_has(status, "symbolic link");
  EXPECT_EQ(text_of(victim), "keep me");
  EXPECT_TRUE(fs::is_symlink(dir / "link.flo"));
  // The image writer goes the same way.
  fs::create_symlink(victim, dir / "link.png");
  expect_message_has(write_png(dir / "link.png", make_image(2, 2)), "symbolic link");
  EXPECT_EQ(text_of(victim), "keep me");
}

TEST(SafeWrite, RefusesAFolderAsTarget) {
  ScratchDir dir;
  fs::create_directory(dir / "out.flo");
  expect_message_has(write_flow(dir / "out.flo", asymmetric_flow(2, 2)), "is a directory");
  EXPECT_TRUE(fs::is_directory(dir / "out.flo"));
  EXPECT_TRUE(fs::is_empty(dir / "out.flo"));
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"out.flo"});
}

TEST(SafeWrite, NamesTheOsReasonForAMissingFolder) {
  ScratchDir dir;
  const Status status = write_flow(dir / "absent" / "a.flo", asymmetric_flow(2, 2));
  EXPECT_EQ(status.error().code, ErrorCode::kIo);
  expect_message_has(status, std::strerror(ENOENT));
  EXPECT_FALSE(fs::exists(dir / "absent"));
}

// Root passes folder permissions through CAP_DAC_OVERRIDE (CI containers often run as root).
// Capabilities belong to a thread, so a thread that drops it sees what an ordinary user sees.
Status write_flow_as_ordinary_user(const fs::path& path, const FlowField& flow) {
  std::optional<Status> status;
  std::thread([&] {
    __user_cap_header_struct header{_LINUX_CAPABILITY_VERSION_3, 0};
    __user_cap_data_struct caps[2]{};
    ASSERT_EQ(::syscall(SYS_capget, &header, caps), 0) << std::strerror(errno);
    for (const int cap : {CAP_DAC_OVERRIDE, CAP_DAC_READ_SEARCH})
      caps[cap / 32].effective &= ~(1u << (cap % 32));
    ASSERT_EQ(::syscall(SYS_capset, &header, caps), 0) << std::strerror(errno);
    status = write_flow(path, flow);
  }).join();
  if (!status) return Error{ErrorCode::kInternal, "the writing thread failed"};
  return *status;
}

TEST(SafeWrite, NamesTheOsReasonForAReadOnlyFolder) {
  ScratchDir dir;
  fs::create_directory(dir / "ro");
  ASSERT_TRUE(write_flow(dir / "ro" / "a.flo", asymmetric_flow(2, 2)).ok());
  const auto old_bytes = bytes_of(dir / "ro" / "a.flo");
  fs::permissions(dir / "ro", fs::perms::owner_read | fs::perms::owner_exec);
  const Status status = write_flow_as_ordinary_user(dir / "ro" / "a.flo", asymmetric_flow(4, 4));
  fs::permissions(dir / "ro", fs::perms::owner_all);
  expect_message_has(status, std::strerror(EACCES));
  EXPECT_EQ(bytes_of(dir / "ro" / "a.flo"), old_bytes);
}

TEST(CheckOutputPath, AcceptsANewOrRegularFileAndWritesNothing) {
  ScratchDir dir;
  EXPECT_TRUE(check_output_path(dir / "new.flo").ok());
  std::ofstream(dir / "old.flo") << "x";
  EXPECT_TRUE(check_output_path(dir / "old.flo").ok());
  EXPECT_EQ(names_in(dir.path()), std::vector<std::string>{"old.flo"});
}

TEST(CheckOutputPath, RefusesWhatCannotBeWritten) {
  ScratchDir dir;
  fs::create_directory(dir / "sub");
  std::ofstream(dir / "file") << "x";
  fs::create_symlink(dir / "file", dir / "link.flo");
  expect_message_has(check_output_path(dir / "sub"), "is a directory");
  expect_message_has(check_output_path(dir.path() / "sub" / ""), "not a file name");
  expect_message_has(check_output_path(dir / "link.flo"), "symbolic link");
  expect_message_has(check_output_path(dir / "absent" / "a.flo"), std::strerror(ENOENT));
  expect_message_has(check_output_path(dir / "file" / "a.flo"), std::strerror(ENOTDIR));
}

}  // namespace
}  // namespace vkflow::io
