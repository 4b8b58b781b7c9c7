#pragma once
// What the grasp tests share: the Panda's URDF and home, configurations drawn within its joint
// limits, rigid poses drawn near the origin, the shipped scenes' table, a standing box and an
// observer settled on it.

#include <Eigen/Geometry>
#include <filesystem>
#include <random>

#include "grasp/observer.hpp"
#include "grasp/robot_model.hpp"

namespace thorgrasp::grasp::test_support {

inline const std::filesystem::path kPandaUrdf = std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/panda/panda.urdf";

/// A configuration drawn uniformly within the joint limits.
inline Eigen::VectorXd random_q(const RobotModel& m, std::mt19937_64& rng) {
  Eigen::VectorXd q(m.dof());
  for (int i = 0; i < m.dof(); ++i) {
    q[i] = std::uniform_real_distribution<double>(m.lower_limits()[i], m.upper_limits()[i])(rng);
  }
  return q;
}

/// A pose with a random rotation and a translation of at most max_offset_m per axis.
inline Eigen::Isometry3d random_pose(std::mt19937_64& rng, double max_offset_m) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(u(rng), u(rng), u(rng), u(rng)).normalized().toRotationMatrix();
  T.translation() = max_offset_m * Eigen::Vector3d(u(rng), u(rng), u(rng));
  return T;
}

/// The Panda's home configuration in the shipped scenes.
inline Eigen::VectorXd home() {
  Eigen::VectorXd q(7);
  q << 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785;
  return q;
}

/// The table of the shipped scenes: top face at z = 0.
inline Environment table_environment() {
  Environment env;
  Cuboid table;
  table.T_world_box.translation() = Eigen::Vector3d(0.45, 0.0, -0.025);
  table.half_extents_m = Eigen::Vector3d(0.6, 0.8, 0.025);
  env.table = table;
  return env;
}

/// A box standing on the table at (x, y) turned by yaw about z.
inline TrackedCuboid standing_box(double x, double y, double yaw_rad, const Eigen::Vector3d& size_m) {
  TrackedCuboid box;
  box.T_world_box.translation() = Eigen::Vector3d(x, y, 0.5 * size_m.z());
  box.T_world_box.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  box.size_m = size_m;
  return box;
}

/// An observer of the Panda at home after 300 ticks (2.5 s at 120 Hz) on `box` on the table.
inline GraspObserver settled_observer(const RobotModel& model, const TrackedCuboid& box, const ObserverConfig& config = {}) {
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config, BacksteppingConfig{});
  const Environment env = table_environment();
  for (int tick = 0; tick < 300; ++tick) observer.update(home(), box, env);
  return observer;
}

}  // namespace thorgrasp::grasp::test_support
