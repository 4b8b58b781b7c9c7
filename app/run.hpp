#pragma once
// `thorgrasp run`: one episode of a scene driven to its end, with the video, the JSONL log and
// the summary as subscribers of the Episode.

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>

#include "app/episode_model.hpp"
#include "app/scene.hpp"

namespace thorgrasp::app {

/// What `thorgrasp run` was asked to write and how.
struct RunOptions {
  std::optional<std::filesystem::path> video;    ///< MP4 (H.264, else MPEG-4) at the tracking camera's rate
  std::optional<std::filesystem::path> log;      ///< one JSON line per tracking-camera frame
  std::optional<std::filesystem::path> summary;  ///< the summary JSON
  std::optional<double> duration_s;              ///< overrides the scene's episode length
  bool progress = true;                          ///< progress lines on stderr
  TrackerKind tracker = TrackerKind::ThorGicp;   ///< tracker of the target
  std::optional<std::size_t> target;             ///< the tracked object when no robot has a grasp task (default 0)
};

/// Runs the episode; returns the summary (also written to options.summary when set).
/// Throws std::runtime_error when an output cannot be written.
nlohmann::json run_episode(const Scene& scene, const RunOptions& options);

}  // namespace thorgrasp::app
