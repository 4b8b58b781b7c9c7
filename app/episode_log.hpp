#pragma once
// The JSONL log of an episode: one line per tracking-camera frame (README, "Command line").

#include <filesystem>
#include <fstream>

#include "app/episode.hpp"
#include "app/episode_summary.hpp"

namespace thorgrasp::app {

class EpisodeLog : public EpisodeSubscriber {
 public:
  /// Opens the file. Throws std::runtime_error naming it when it cannot be written. After a reset
  /// of the episode (the viewer's), the file starts again: it holds the current episode.
  explicit EpisodeLog(const std::filesystem::path& file);
  void on_reset(const Episode& episode) override;
  void on_frame(const Episode& episode, const SensedFrame& frame) override;

 private:
  std::filesystem::path file_;
  std::ofstream out_;
  bool written_ = false;
  TargetVisibility visibility_{0};
};

}  // namespace thorgrasp::app
