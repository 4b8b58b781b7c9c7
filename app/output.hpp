#pragma once
// Output files of the commands (parent folders are created, failures name the file) and the JSON of poses.

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace thorgrasp::app {

/// Opens `file` for writing (creating its folder); throws std::runtime_error naming it and `what`.
inline std::ofstream open_output(const std::filesystem::path& file, const std::string& what) {
  if (file.has_parent_path()) std::filesystem::create_directories(file.parent_path());
  std::ofstream out(file);
  if (!out) throw std::runtime_error(file.string() + ": cannot write the " + what);
  return out;
}

/// Writes `content` to `file` so that the file is either absent, as before, or complete: written to
/// FILE.partial, flushed to disk (fsync), renamed over FILE, the folder flushed. A process killed at
/// any moment leaves no torn FILE. Creates the folder; throws std::runtime_error naming the file and
/// `what`.
void write_atomically(const std::filesystem::path& file, const std::string& content, const std::string& what);

/// A JSON file's content; nullopt when it is missing or not JSON (a torn or foreign file).
std::optional<nlohmann::json> read_json_file(const std::filesystem::path& file);

/// A vector as a JSON array.
inline nlohmann::json vec_json(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

/// A pose as {"position": [x, y, z], "quat_wxyz": [w, x, y, z]}.
inline nlohmann::json pose_json(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  return {{"position", vec_json(T.translation())}, {"quat_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

}  // namespace thorgrasp::app
