#pragma once
// The obstacle map: the objects on the table other than the target, as the robot believes them,
// kept current from the top-down detection camera (docs/grasping.md, "Obstacles").
//
// Each detection frame (detect_objects, with the robots' own points filtered out):
//   1. a detection that holds the target's centre, or whose vertical axis (table to top) passes
//      through the target's box, is the target (also when merged with something it touches, or a
//      part of a target held above the table, seen apart), never an obstacle;
//   2. detections are matched to the known obstacles, nearest first, by like size (sorted edges,
//      so a box that fell over in place still matches) and nearness (horizontally within
//      match_distance_m, or centred in the known box: a large object moved by less than its size):
//      a match replaces the obstacle's box (it moved, settled or fell over in place);
//   3. a detection left over is a new obstacle (one that arrived, or one that moved or fell too far
//      to match) once it has been seen at rest in confirm_frames frames in a row (a person's hand
//      passing by, an object still rolling, are not obstacles), unless its centre lies in a known
//      obstacle's box (a part of it seen apart, where the arm hides the rest);
//   4. a known obstacle left over is looked for where it was: samples of its top face are projected
//      into the depth image; where the camera sees farther than its top (by free_depth_m, or half
//      its height for a flat object), that sample is free.
//      Mostly free: it is gone (moved away, fallen over, taken). Otherwise it is kept: hidden
//      behind the arm, or merged into another detection, it is still there for all the robot knows.
// Known obstacles whose axis comes to pass through the target's box are dropped (the target moved
// there).
// While the tracker has lost the target, its box is where it was last seen, and a detection apart
// from it may be the target itself (in a hand, moved on): no new obstacle is confirmed then.
// Nothing but the detection camera's frame, its detections and the tracked target's box.

#include <Eigen/Core>
#include <optional>
#include <vector>

#include "perception/pose.hpp"
#include "perception/rgbd_frame.hpp"
#include "perception/tracker.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// An oriented box: centre pose (axes along the edges) and edge lengths.
struct OrientedBox {
  Pose T_world_box = Pose::Identity();
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();
  /// Whether a world point lies inside the box grown by margin_m on every side.
  bool contains(const Eigen::Vector3d& p_world, double margin_m = 0.0) const;
};

/// An obstacle as the robot believes it.
struct Obstacle {
  int id = 0;              ///< unique within the map's life; a new id for each newly seen object
  OrientedBox box;
  double first_seen_s = 0.0;
  double last_seen_s = 0.0;  ///< last frame a detection matched it
};

class ObstacleMap {
 public:
  explicit ObstacleMap(ObstacleConfig config = {}) : config_(config) {}

  /// Forgets every obstacle (ids start again at 0).
  void reset();
  /// One detection frame: `detected` are detect_objects' boxes of `top_down` (the robots' points
  /// removed), `target` the target's box as the tracker last had it (nullopt: not known),
  /// `target_lost` whether the tracker has lost it since (the box is then a stale one).
  void update(const RgbdFrame& top_down, const std::vector<DetectedObject>& detected,
              const std::optional<OrientedBox>& target, double t_s, bool target_lost = false);

  const std::vector<Obstacle>& obstacles() const { return obstacles_; }
  const ObstacleConfig& config() const { return config_; }

 private:
  /// Whether most samples of the obstacle's top face are seen through in the frame.
  bool seen_free(const RgbdFrame& top_down, const OrientedBox& box) const;

  ObstacleConfig config_;
  std::vector<Obstacle> obstacles_;
  struct Sighting {
    OrientedBox box;
    int frames = 1;   ///< frames in a row it was seen at rest
  };
  std::vector<Sighting> sightings_;   ///< new objects not yet confirmed
  int next_id_ = 0;
};

}  // namespace thorgrasp::perception
