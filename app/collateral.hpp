#pragma once
// What the robot did to the objects around it (ground truth, app/ only): which objects it moved
// or tipped over. An object's movement is the robot's when the robot touched it (with a link, or
// through an object the robot was touching at that instant) within blame_window_s before the
// movement began, and more recently than a person did (a perturbation's hand, or a move/drag of
// that object). Objects moved by the person alone do not count.

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "physics/world.hpp"

namespace thorgrasp::app {

class Collateral {
 public:
  static constexpr double kMovedM = 0.02;          ///< an object moved farther than this (horizontally) moved
  static constexpr double kTippedRad = 0.7853981633974483;  ///< its up axis turned more than this (45°): tipped
  static constexpr double kBlameWindowS = 1.0;

  /// The objects' poses at t = 0; `target` is the object to grasp.
  void reset(const physics::World& world, std::size_t target);
  /// Once per control tick: the contacts of this instant, then what moved or tipped.
  void update(const physics::World& world);

  /// The non-target objects the robot moved by more than kMovedM: [{name, displacement_m, at_s}].
  nlohmann::json collateral_json(const physics::World& world) const;
  /// The objects' poses at t = 0.
  std::vector<Eigen::Isometry3d> start_poses() const {
    std::vector<Eigen::Isometry3d> poses;
    for (const Body& b : bodies_) poses.push_back(b.T_start);
    return poses;
  }
  /// The objects the robot tipped over (the target included) that now lie tipped and not in a
  /// hand: the failure knocked_over when any.
  std::vector<std::string> knocked_over_names(const physics::World& world) const;

 private:
  struct Body {
    Eigen::Isometry3d T_start = Eigen::Isometry3d::Identity();
    double robot_touch_s = -1e9, person_touch_s = -1e9;   ///< last contacts (s)
    bool moved = false, moved_by_robot = false;
    double moved_at_s = 0.0;
    bool tipped = false, tipped_by_robot = false;
  };
  /// Whether the object's last touches blame the robot for what it does at t_s.
  static bool robot_to_blame(const Body& body, double t_s);
  /// Whether the object lies tipped now and no robot holds it.
  bool lies_tipped(const physics::World& world, std::size_t o) const;

  std::size_t target_ = 0;
  std::vector<Body> bodies_;
};

}  // namespace thorgrasp::app
