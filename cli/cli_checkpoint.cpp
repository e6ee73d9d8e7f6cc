#include "cli/cli_checkpoint.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "vkflow/error.hpp"

extern char** environ;

namespace vkflow::cli {

namespace fs = std::filesystem;

namespace {

// FNV-1a over the file: a cache key, not a security measure (the cache is the user's own).
std::string content_key(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(ErrorCode::kIo, "cannot open " + path.string());
  uint64_t hash = 1469598103934665603ull;
  std::vector<char> block(1 << 16);
  while (in) {
    in.read(block.data(), static_cast<std::streamsize>(block.size()));
    for (std::streamsize i = 0; i < in.gcount(); ++i) {
      hash ^= static_cast<unsigned char>(block[static_cast<size_t>(i)]);
      hash *= 1099511628211ull;
    }
  }
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(hash));
  return text;
}

fs::path cache_dir() {
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg && *xdg) return fs::path(xdg) / "vkflow";
  if (const char* home = std::getenv("HOME"); home && *home)
    return fs::path(home) / ".cache" / "vkflow";
  return fs::temp_directory_path() / "vkflow-cache";
}

// The converter installed beside the tool (<prefix>/share/vkflow), else the source tree's.
std::optional<fs::path> find_converter() {
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  std::vector<fs::path> places;
  if (!error) places.push_back(exe.parent_path().parent_path() / "share" / "vkflow" / "convert.py");
  places.push_back(VKFLOW_SOURCE_CONVERTER);
  for (const auto& place : places)
    if (fs::is_regular_file(place, error)) return place;
  return std::nullopt;
}

std::vector<std::string> python_candidates() {
  // A Python named by the user is the only one tried.
  if (const char* python = std::getenv("VKFLOW_PYTHON"); python && *python) return {python};
  // The first python3 on PATH may lack torch where the system's has it.
  return {"python3", "/usr/bin/python3"};
}

// Runs argv with stdout and stderr into `log`; the exit status, or -1 when it could not start.
int run_logged(const std::vector<std::string>& argv, const fs::path& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int spawned = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) return -1;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::string last_line_of(const fs::path& log) {
  std::ifstream in(log);
  std::string line, last;
  while (std::getline(in, line))
    if (!line.empty()) last = line;
  return last;
}

}  // namespace

fs::path converted_checkpoint(const fs::path& checkpoint) {
  const std::string by_hand =
      "convert it with the converter of vkflow's source tree:\n"
      "  python3 -m weights.convert " +
      checkpoint.string() + " -o " + checkpoint.stem().string() +
      ".safetensors\nand pass that with --weights";
  const auto converter = find_converter();
  if (!converter)
    fail(ErrorCode::kFormat, checkpoint.string() +
                                 " is a PyTorch checkpoint and the converter is not installed; " +
                                 by_hand);
  const fs::path dir = cache_dir();
  const fs::path cached =
      dir / (checkpoint.stem().string() + "-" + content_key(checkpoint) + ".safetensors");
  std::error_code error;
  if (fs::is_regular_file(cached, error)) return cached;
  fs::create_directories(dir, error);
  if (error)
    fail(ErrorCode::kIo,
         "cannot make the cache folder " + dir.string() + ": " + error.message() + "; " + by_hand);

  // Written under a temporary name and renamed, so an interrupted conversion is never reused.
  const fs::path partial = cached.string() + ".partial." + std::to_string(::getpid());
  const fs::path log = cached.string() + ".log";
  std::string failures;
  for (const auto& python : python_candidates()) {
    const int status =
        run_logged({python, converter->string(), checkpoint.string(), partial.string()}, log);
    if (status == 0) {
      fs::rename(partial, cached, error);
      if (error) fail(ErrorCode::kIo, "cannot keep " + cached.string() + ": " + error.message());
      fs::remove(log, error);
      std::fprintf(stderr, "vkflow: converted the PyTorch checkpoint %s; kept as %s\n",
                   checkpoint.string().c_str(), cached.string().c_str());
      return cached;
    }
    failures +=
        "\n  " + python + ": " + (status < 0 ? std::string("not found") : last_line_of(log));
  }
  fs::remove(partial, error);
  fail(ErrorCode::kFormat, checkpoint.string() +
                               " is a PyTorch checkpoint and no Python could convert it (it "
                               "needs torch):" +
                               failures + "\n" + by_hand);
}

}  // namespace vkflow::cli
