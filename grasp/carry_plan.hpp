#pragma once
// The plan of one carry segment: how the arm moves a held object to a pose. A pure function of a
// self-contained request (copies of the kinematics, the collision test and the environment), so
// that the controller can compute it beside the control loop and the result does not depend on
// when the computation ran.

#include <Eigen/Geometry>
#include <optional>
#include <vector>

#include "grasp/backstepping.hpp"
#include "grasp/collision_model.hpp"
#include "grasp/ik.hpp"
#include "grasp/kinematics.hpp"

namespace thorgrasp::grasp {

/// A carry segment: configurations at equal steps of a straight line (and slerp) of the object or
/// of the TCP to the goal pose, as far as they are reachable and collision free, or of a
/// joint-space line to an IK solution of the goal.
struct CarryPath {
  std::vector<Eigen::VectorXd> q;   ///< q[0]: the command at the start; q[k]: step k of `steps`
  int steps = 1;
  double distance_m = 0.0, turn_rad = 0.0;   ///< of the whole straight line
  double joint_rad = 0.0;                    ///< joint-space length of q
  double plan_ms = 0.0;                      ///< wall time the planning took
  bool complete() const { return static_cast<int>(q.size()) == steps + 1; }
};

/// Everything the plan needs, owned: it may be computed on another thread while the controller,
/// the other robots and the tracked object move on.
struct CarryRequest {
  Kinematics kinematics;           ///< this robot (scratch)
  BacksteppingController motion;   ///< its collision test against the table, the other robots and the obstacles
  Eigen::VectorXd q_start, q_home;
  Eigen::Isometry3d T_tcp_object = Eigen::Isometry3d::Identity();   ///< the grasp
  Eigen::Vector3d held_size_m = Eigen::Vector3d::Zero();            ///< the held cuboid's size (its symmetries)
  Eigen::Isometry3d T_world_goal = Eigen::Isometry3d::Identity();   ///< where the object goes
  std::optional<Cuboid> table;
  std::vector<Cuboid> obstacles;                 ///< the other objects on the table, as perceived
  std::vector<CollisionModel> robot_collision;   ///< the other robots, as they stood at the request
  std::vector<Kinematics> robot_kinematics;
  PoseIkConfig ik;
  double tolerance_m = 0.01;          ///< a step's IK must be within half of this of its pose
  double turn_tolerance_rad = 0.05;   ///< ... and this near its orientation
  double symmetry_tolerance_m = 0.005;
};

/// A cuboid at pose G is the same cuboid at G * S for each of its symmetries S. For each, a
/// straight line of the object and one of the TCP; of the paths that get there, the one that moves
/// the joints least; if none does, the joint-space line to an IK solution of a goal that gets there;
/// failing that, the straight line that got farthest (the object then ends off the goal, held).
CarryPath plan_carry(CarryRequest request);

}  // namespace thorgrasp::grasp
