#pragma once
// Damped least-squares inverse kinematics of the TCP pose (pre-grasp stand-offs, lifting, carrying).

#include <Eigen/Geometry>

#include "grasp/grasp_config.hpp"
#include "grasp/kinematics.hpp"

namespace thorgrasp::grasp {


struct PoseIkResult {
  Eigen::VectorXd q;
  double position_error_m = 0.0;
  double rotation_error_rad = 0.0;
};

/// Moves q_start towards the configuration whose TCP is at T_world_tcp_target (joint limits kept).
/// `kin` is used as scratch (its pose ends at the result).
PoseIkResult solve_tcp_pose(Kinematics& kin, const Eigen::VectorXd& q_start, const Eigen::Isometry3d& T_world_tcp_target,
                            const PoseIkConfig& config = {});

}  // namespace thorgrasp::grasp
