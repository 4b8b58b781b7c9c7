#include "perception/obstacle_map.hpp"

#include <algorithm>
#include <cmath>
#include <tuple>
#include <utility>

namespace thorgrasp::perception {

namespace {

/// Edge lengths in ascending order (an object that fell over shows them in another order).
Eigen::Vector3d sorted(Eigen::Vector3d v) {
  std::sort(v.data(), v.data() + 3);
  return v;
}

/// Whether two boxes have like sizes: each sorted edge within the tolerance or the floor.
bool like_size(const Eigen::Vector3d& a_m, const Eigen::Vector3d& b_m, const ObstacleConfig& config) {
  const Eigen::Vector3d a = sorted(a_m), b = sorted(b_m);
  for (int k = 0; k < 3; ++k) {
    if (std::abs(a[k] - b[k]) > std::max(config.match_size_tolerance * std::max(a[k], b[k]), config.match_size_floor_m))
      return false;
  }
  return true;
}

/// Horizontal distance of two box centres (m).
double horizontal_distance(const OrientedBox& a, const OrientedBox& b) {
  return (a.T_world_box.translation() - b.T_world_box.translation()).head<2>().norm();
}

/// Whether the vertical axis of a detection's box (from its bottom face's centre to its top face's)
/// passes through `target` grown by margin_m on every side. A detection's box reaches from the
/// table to the top of what the camera saw, so its axis runs through whatever it saw there.
bool axis_meets(const OrientedBox& detection, const OrientedBox& target, double margin_m) {
  const Eigen::Vector3d up = detection.T_world_box.linear().col(2) * (0.5 * detection.size_m.z());
  const Pose T_target_world = target.T_world_box.inverse();
  const Eigen::Vector3d a = T_target_world * (detection.T_world_box.translation() - up);
  const Eigen::Vector3d d = T_target_world.linear() * (2.0 * up);
  // The segment a + s d, s in [0, 1], against the slabs |x_k| <= half_k + margin.
  double s_min = 0.0, s_max = 1.0;
  for (int k = 0; k < 3; ++k) {
    const double half = 0.5 * target.size_m[k] + margin_m;
    if (std::abs(d[k]) < 1e-12) {
      if (std::abs(a[k]) > half) return false;
      continue;
    }
    double s0 = (-half - a[k]) / d[k], s1 = (half - a[k]) / d[k];
    if (s0 > s1) std::swap(s0, s1);
    s_min = std::max(s_min, s0);
    s_max = std::min(s_max, s1);
    if (s_min > s_max) return false;
  }
  return true;
}

/// Whether a detection (or a known obstacle) is the target or a part of it: it holds the target's
/// centre, or its vertical axis passes through the target's box grown by the margin. The axis
/// counts (not only the centre) for a target held above the table: a part of it seen apart, where
/// the hand hides the middle, is a box from the table up to that part, centred far below it.
bool is_target(const OrientedBox& detection, const OrientedBox& target, double margin_m) {
  return detection.contains(target.T_world_box.translation()) || axis_meets(detection, target, margin_m);
}

}  // namespace

bool OrientedBox::contains(const Eigen::Vector3d& p_world, double margin_m) const {
  const Eigen::Vector3d p = T_world_box.inverse() * p_world;
  return (p.cwiseAbs().array() <= (0.5 * size_m).array() + margin_m).all();
}

void ObstacleMap::reset() {
  obstacles_.clear();
  sightings_.clear();
  next_id_ = 0;
}

bool ObstacleMap::seen_free(const RgbdFrame& frame, const OrientedBox& box) const {
  // A 3 x 3 grid on the top face, inset by a quarter of each edge from the rim.
  const cv::Mat& depth = frame.depth_m;
  const Pose T_cam_world = frame.camera.T_world_cam.inverse();
  const double free_depth_m = std::min(config_.free_depth_m, 0.5 * box.size_m.z());
  int free = 0, samples = 0;
  for (const double fx : {-0.25, 0.0, 0.25}) {
    for (const double fy : {-0.25, 0.0, 0.25}) {
      const Eigen::Vector3d p_box(fx * box.size_m.x(), fy * box.size_m.y(), 0.5 * box.size_m.z());
      const Eigen::Vector3d p_cam = T_cam_world * (box.T_world_box * p_box);
      ++samples;
      if (p_cam.z() <= 0.0) continue;
      const Eigen::Vector2d uv = frame.camera.project(p_cam);
      const int c = static_cast<int>(std::lround(uv.x())), r = static_cast<int>(std::lround(uv.y()));
      if (c < 0 || r < 0 || c >= depth.cols || r >= depth.rows) continue;
      const float z = depth.at<float>(r, c);
      // No return or something nearer (the arm, a hand): nothing known there. A flat object is
      // seen through where the camera sees half its height farther.
      if (std::isfinite(z) && z > 0.0f && z > p_cam.z() + free_depth_m) ++free;
    }
  }
  return free > config_.free_fraction * samples;
}

void ObstacleMap::update(const RgbdFrame& top_down, const std::vector<DetectedObject>& detected,
                         const std::optional<OrientedBox>& target, double t_s, bool target_lost) {
  // 1. The detections that are not the target.
  std::vector<OrientedBox> seen;
  for (const DetectedObject& d : detected) {
    const OrientedBox box{d.T_world_box, d.size_m};
    if (!target || !is_target(box, *target, config_.target_margin_m)) seen.push_back(box);
  }

  // 2. Matches, nearest pair first: like sizes, near, or centred in the known box (a large
  // object that moved by less than its size).
  std::vector<std::tuple<double, std::size_t, std::size_t>> pairs;  // distance, obstacle, detection
  for (std::size_t o = 0; o < obstacles_.size(); ++o) {
    for (std::size_t d = 0; d < seen.size(); ++d) {
      const double distance_m = horizontal_distance(obstacles_[o].box, seen[d]);
      const bool near = distance_m <= config_.match_distance_m ||
                        obstacles_[o].box.contains(seen[d].T_world_box.translation(), config_.part_margin_m);
      if (near && like_size(obstacles_[o].box.size_m, seen[d].size_m, config_)) pairs.emplace_back(distance_m, o, d);
    }
  }
  std::sort(pairs.begin(), pairs.end());
  std::vector<char> obstacle_matched(obstacles_.size(), 0), detection_matched(seen.size(), 0);
  for (const auto& [distance_m, o, d] : pairs) {
    if (obstacle_matched[o] || detection_matched[d]) continue;
    obstacle_matched[o] = detection_matched[d] = 1;
    obstacles_[o].box = seen[d];
    obstacles_[o].last_seen_s = t_s;
  }

  // 4. Known obstacles left over: kept unless their place is seen free, or the target is there now.
  std::vector<Obstacle> kept;
  for (std::size_t o = 0; o < obstacles_.size(); ++o) {
    const Obstacle& obstacle = obstacles_[o];
    if (target && axis_meets(obstacle.box, *target, config_.target_margin_m)) continue;
    if (!obstacle_matched[o] && seen_free(top_down, obstacle.box)) continue;
    kept.push_back(obstacle);
  }

  // 3. Detections left over, largest first: new obstacles, unless centred in one already known
  // (a part of it seen apart, where the arm hides the rest). None while the target is lost: one of
  // them may be the target, away from the stale box.
  std::vector<std::size_t> order;
  if (!target_lost) {
    for (std::size_t d = 0; d < seen.size(); ++d) {
      if (!detection_matched[d]) order.push_back(d);
    }
  }
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return seen[a].size_m.prod() > seen[b].size_m.prod();
  });
  std::vector<Sighting> sightings;
  for (const std::size_t d : order) {
    const bool part = std::any_of(kept.begin(), kept.end(), [&](const Obstacle& o) {
      return o.box.contains(seen[d].T_world_box.translation(), config_.part_margin_m);
    });
    if (part) continue;
    // Seen at rest since the frame before: one more frame towards its confirmation.
    int frames = 1;
    for (const Sighting& s : sightings_) {
      if (horizontal_distance(s.box, seen[d]) < config_.confirm_distance_m && like_size(s.box.size_m, seen[d].size_m, config_))
        frames = std::max(frames, s.frames + 1);
    }
    if (frames >= config_.confirm_frames) {
      kept.push_back({next_id_++, seen[d], t_s, t_s});
    } else {
      sightings.push_back({seen[d], frames});
    }
  }
  sightings_ = std::move(sightings);
  obstacles_ = std::move(kept);
}

}  // namespace thorgrasp::perception
