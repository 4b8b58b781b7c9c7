#pragma once
// `thorgrasp track-eval`: runs a scene once, feeds every tracking-camera frame to each tracker and
// scores them against ground truth (the paper's tracking experiments).

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "app/scene.hpp"

namespace thorgrasp::app {

struct TrackEvalOptions {
  std::vector<std::string> trackers{"thor-gicp", "particle"};
  std::string object;                             ///< the target; empty = the scene's first object
  std::optional<std::filesystem::path> csv;       ///< per frame and tracker: errors, lost, time
  std::optional<std::filesystem::path> plot;      ///< PNG: errors over time, occlusion shaded
  std::optional<std::filesystem::path> summary;   ///< JSON: statistics per tracker
  std::optional<double> duration_s;
  bool progress = true;
};

/// Runs the evaluation; returns the summary (also written to options.summary when set).
nlohmann::json run_track_eval(const Scene& scene, const TrackEvalOptions& options);

}  // namespace thorgrasp::app
