#pragma once
// One episode of a scene: world -> camera -> (tracker) -> (observer) -> (controller) -> motors,
// with the video, the per-frame log and the summary.

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>

#include "app/target_detection.hpp"
#include "physics/renderer.hpp"
#include "physics/scene.hpp"
#include "physics/world.hpp"

namespace thorgrasp::app {

/// One tracking-camera frame of an episode, handed to EpisodeOptions::on_frame (track-eval feeds
/// it to the trackers it compares, with the same kinematic-map guess the episode's tracker got).
struct FrameTap {
  double t_s = 0.0;
  std::uint64_t frame = 0;                      ///< 0: the frame trackers are initialized with
  const physics::RenderOutput* camera = nullptr;
  std::optional<perception::Pose> guess;        ///< the kinematic map while a robot holds the target
  const physics::World* world = nullptr;        ///< ground truth, for scoring only
  std::size_t target = 0;
  const TargetDetection* start = nullptr;       ///< the top-down detection of the target
};

/// What `thorgrasp run` was asked to write and how.
struct EpisodeOptions {
  std::optional<std::filesystem::path> video;    ///< MP4 (H.264, else MPEG-4) at the tracking camera's rate
  std::optional<std::filesystem::path> log;      ///< one JSON line per tracking-camera frame
  std::optional<std::filesystem::path> summary;  ///< the summary JSON
  std::optional<double> duration_s;              ///< overrides the scene's episode length
  bool progress = true;                          ///< progress lines on stderr
  std::string tracker = "thor-gicp";             ///< tracker of the target, or "none"
  std::optional<std::size_t> target;             ///< the tracked object when no robot has a grasp task (default 0)
  std::function<void(const FrameTap&)> on_frame;  ///< optional: called with every tracking-camera frame
};

/// Runs the episode; returns the summary (also written to options.summary when set).
/// Throws std::runtime_error when an output cannot be written.
nlohmann::json run_episode(const physics::Scene& scene, const EpisodeOptions& options);

}  // namespace thorgrasp::app
