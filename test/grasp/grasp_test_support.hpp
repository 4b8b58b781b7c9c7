#pragma once
// What the grasp tests share: the Panda's URDF, configurations drawn within its joint limits and
// rigid poses drawn near the origin.

#include <Eigen/Geometry>
#include <filesystem>
#include <random>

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

}  // namespace thorgrasp::grasp::test_support
