#pragma once
// The metrics of an episode and its summary: a subscriber that records what each stage produced
// (timings, tracking errors against ground truth, where the grasp closed) and, at the end, judges
// the grasp from ground truth. The only place where ground truth meets the controllers' results.

#include <nlohmann/json.hpp>
#include <vector>

#include "app/collateral.hpp"
#include "app/episode.hpp"
#include "app/metrics.hpp"

namespace thorgrasp::app {

/// The share of the target's first-frame pixels that a frame shows (ground truth, from the segmentation).
class TargetVisibility {
 public:
  explicit TargetVisibility(std::size_t target) : target_(target) {}
  /// The fraction for this frame; frame 0 sets the reference.
  double fraction(const CameraFrame& frame);

 private:
  std::size_t target_;
  double reference_px_ = 1.0;
};

class EpisodeMetrics : public EpisodeSubscriber {
 public:
  void on_reset(const Episode& episode) override;
  void on_frame(const Episode& episode, const SensedFrame& frame) override;
  void on_control(const Episode& episode, const TickOutput& tick) override;
  void on_tick(const Episode& episode, const TickOutput& tick) override;

  /// The summary of the episode as it stands (README, "Reactive grasping", lists the fields).
  nlohmann::json summary(const Episode& episode, double wall_time_s) const;

 private:
  TargetVisibility visibility_{0};
  double min_visible_fraction_ = 1.0;
  std::vector<double> render_ms_, physics_us_, tracker_ms_, control_ms_;
  StageTimes stages_;
  std::vector<double> position_errors_, rotation_errors_;
  int lost_frames_ = 0;
  double z_at_close_ = 0.0;   // the target's height when the main robot's last grasp closed
  Collateral collateral_;     // what the robots moved or tipped besides the target
  std::uint64_t obstacle_frames_ = 0;   // detection frames of the obstacle map timed so far
};

}  // namespace thorgrasp::app
