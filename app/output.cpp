#include "app/output.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstring>
#include <fstream>

namespace thorgrasp::app {

void write_atomically(const std::filesystem::path& file, const std::string& content, const std::string& what) {
  const auto fail = [&](const std::string& step) {
    throw std::runtime_error(file.string() + ": cannot write the " + what + " (" + step + ": " + std::strerror(errno) + ")");
  };
  const std::filesystem::path folder = file.has_parent_path() ? file.parent_path() : std::filesystem::path(".");
  std::filesystem::create_directories(folder);
  // A name of its own for each writer: two processes may write the same record at once (an episode
  // left running by a killed campaign and its rerun by the resumed one), and a shared name would
  // let one truncate the other's file or rename it away
  static std::atomic<unsigned> writes{0};
  const std::filesystem::path partial =
      file.string() + ".partial." + std::to_string(::getpid()) + "." + std::to_string(writes.fetch_add(1));
  const int fd = ::open(partial.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail("open");
  for (std::size_t written = 0; written < content.size();) {
    const ssize_t n = ::write(fd, content.data() + written, content.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      ::close(fd);
      fail("write");
    }
    written += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    ::close(fd);
    fail("fsync");
  }
  if (::close(fd) != 0) fail("close");
  if (::rename(partial.c_str(), file.c_str()) != 0) fail("rename");
  // The rename itself is durable once the folder is flushed.
  const int dir = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dir >= 0) {
    ::fsync(dir);
    ::close(dir);
  }
}

std::optional<nlohmann::json> read_json_file(const std::filesystem::path& file) {
  std::ifstream in(file);
  if (!in) return std::nullopt;
  try {
    return nlohmann::json::parse(in);
  } catch (const nlohmann::json::exception&) {
    return std::nullopt;
  }
}

}  // namespace thorgrasp::app
