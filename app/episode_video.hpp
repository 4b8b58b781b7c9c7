#pragma once
// The video of an episode: at every tracking-camera frame, the tracking view beside the overview,
// with the tracker's box, mask and axes, the grasp candidates and a HUD (README, "Command line").

#include <filesystem>
#include <nlohmann/json.hpp>

#include "app/episode.hpp"
#include "app/video.hpp"

namespace thorgrasp::app {

class EpisodeVideo : public EpisodeSubscriber {
 public:
  /// Opens the MP4 for the model's tracking camera rate and panel size. Throws std::runtime_error
  /// naming the file when no codec can write it.
  EpisodeVideo(const std::filesystem::path& file, const EpisodeModel& model);
  void on_frame(const Episode& episode, const SensedFrame& frame) override;
  /// {"file", "codec", "frames"} for the summary.
  nlohmann::json summary() const;

 private:
  std::filesystem::path file_;
  VideoWriter writer_;
};

}  // namespace thorgrasp::app
