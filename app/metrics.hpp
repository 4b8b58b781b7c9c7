#pragma once
// Pose errors against ground truth (app/ only: the trackers never see ground truth).

#include <Eigen/Geometry>
#include <chrono>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "physics/world_spec.hpp"

namespace thorgrasp::app {

/// Position (m) and geodesic rotation (rad) error of an estimate against the truth.
struct PoseError {
  double position_m = 0.0;
  double rotation_rad = 0.0;
};

/// Error of `T_estimate` against `T_true`; for Symmetry::Axial rotations about the object's z axis
/// do not count (the rotation error is the angle between the two z axes).
PoseError pose_error(const Eigen::Isometry3d& T_estimate, const Eigen::Isometry3d& T_true, physics::Symmetry symmetry);

/// The smallest rotation angle between two frames over the 24 proper axis permutations of the
/// first (a box's edges do not say which is x): how far a detected box frame is from a true frame.
double box_frame_angle_rad(const Eigen::Matrix3d& R_detected, const Eigen::Matrix3d& R_true);

/// Percentile q in [0, 1] of a sample with linear interpolation between order statistics (0 for
/// an empty sample): the one definition of every "median" and "p95" that thorgrasp prints.
double percentile(std::vector<double> values, double q);

/// Median, 95th percentile (both by percentile()) and maximum of a sample (0 for an empty one).
struct Stats {
  double median = 0.0, p95 = 0.0, max = 0.0;
};
Stats stats(std::vector<double> values);
/// {"median": .., "p95": .., "max": ..}
nlohmann::json to_json(const Stats& s);

/// Milliseconds of wall time since `start`: every stage timing of app/ (perception's trackers time
/// themselves).
double ms_since(std::chrono::steady_clock::time_point start);

/// Wall time of each stage, one sample per run of it (ms), for the summary's `stages_ms`
/// (docs/performance.md names each stage).
class StageTimes {
 public:
  void add(const std::string& stage, double ms) { samples_[stage].push_back(ms); }
  /// {stage: {"median", "p95", "max", "count"}}.
  nlohmann::json to_json() const;

 private:
  std::map<std::string, std::vector<double>> samples_;
};

}  // namespace thorgrasp::app
