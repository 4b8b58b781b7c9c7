#pragma once
// The baseline 6-DoF tracker of the paper's experiments: PCL's KLD-adaptive particle filter
// (pcl::tracking, OpenMP) on XYZ-RPY particles with the approximate nearest-pair distance
// coherence, configured as in PCL's tracking tutorial. PCL stays inside particle_tracker.cpp.
//
// One addition to the tutorial's filter: PCL 1.13's KLD bound evaluates the normal CDF where the
// normal quantile belongs (normalQuantile(0.99) returns 0.84, not 2.33), so a resampling whose
// samples fall into two 0.1-sized bins stops after 5 particles, and the estimate then jumps by
// centimetres (in ~2% of 20-frame runs of the sliding-box test). When a resampling leaves fewer than `min_particles`, the frame is weighted again with
// `initial_particles` fresh particles drawn around the previous estimate with the step noise.
//
// The reference cloud is cut once, at initialize, from the first tracking frame: the points inside
// the detected box (inflated by a margin) and above the table band, in the box frame. The table is
// the detection's support plane, stored at initialize; every observation drops the points less than
// `table_margin_m` above it. The filter's state is T_world_object of that box frame.
//
// `lost` means: the observation near the estimate is (almost) empty, so the filter was not run and
// the previous estimate is repeated; or, after the update, fewer than `min_fit_ratio` of the
// reference points have an observed point within `coherence_max_distance_m` at the estimate (the
// particle weights carry no information). The filter keeps running while lost.

#include <memory>
#include <optional>
#include <string>

#include "perception/tracker.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// The PCL particle-filter baseline behind the ObjectTracker interface (see the file comment).
class ParticleFilterTracker : public ObjectTracker {
 public:
  explicit ParticleFilterTracker(const ParticleFilterConfig& config = {});
  ~ParticleFilterTracker() override;
  ParticleFilterTracker(const ParticleFilterTracker&) = delete;
  ParticleFilterTracker& operator=(const ParticleFilterTracker&) = delete;

  void initialize(const RgbdFrame& frame, const DetectedObject& object) override;
  TrackResult track(const RgbdFrame& frame, const std::optional<Pose>& guess) override;
  std::string name() const override { return "particle"; }

  /// Reference points (object frame) after the voxel grid; empty before initialize.
  PointCloud reference_object() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The baseline as an ObjectTracker.
std::unique_ptr<ObjectTracker> make_particle_tracker(const ParticleFilterConfig& config = {});

}  // namespace thorgrasp::perception
