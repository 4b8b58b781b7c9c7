#include "app/metrics.hpp"

#include <algorithm>
#include <cmath>

#include "perception/pose.hpp"

namespace thorgrasp::app {

PoseError pose_error(const Eigen::Isometry3d& T_estimate, const Eigen::Isometry3d& T_true, physics::Symmetry symmetry) {
  PoseError e;
  e.position_m = (T_estimate.translation() - T_true.translation()).norm();
  if (symmetry == physics::Symmetry::Axial) {
    const double c = std::clamp(T_estimate.linear().col(2).dot(T_true.linear().col(2)), -1.0, 1.0);
    e.rotation_rad = std::acos(c);
  } else {
    e.rotation_rad = perception::rotation_angle_rad(T_estimate.linear(), T_true.linear());
  }
  return e;
}

double box_frame_angle_rad(const Eigen::Matrix3d& R_detected, const Eigen::Matrix3d& R_true) {
  double best = M_PI;
  for (const Eigen::Matrix3d& S : perception::box_rotations()) {
    best = std::min(best, perception::rotation_angle_rad(R_detected * S, R_true));
  }
  return best;
}

double percentile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double rank = std::clamp(q, 0.0, 1.0) * static_cast<double>(values.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(rank));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (rank - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

Stats stats(std::vector<double> values) {
  Stats s;
  if (values.empty()) return s;
  std::sort(values.begin(), values.end());
  s.median = percentile(values, 0.5);
  s.p95 = percentile(values, 0.95);
  s.max = values.back();
  return s;
}

nlohmann::json to_json(const Stats& s) { return {{"median", s.median}, {"p95", s.p95}, {"max", s.max}}; }

double ms_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
}

nlohmann::json StageTimes::to_json() const {
  nlohmann::json out = nlohmann::json::object();
  for (const auto& [stage, samples] : samples_) {
    out[stage] = app::to_json(stats(samples));
    out[stage]["count"] = samples.size();
  }
  return out;
}

}  // namespace thorgrasp::app
