#pragma once
// Damped least-squares inverse kinematics of the TCP pose (pre-grasp stand-offs, lifting, carrying).

#include <Eigen/Geometry>
#include <vector>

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

/// q_from, whose TCP is at T_from, then configurations whose TCP is T_from raised by rise_m in
/// steps of at most step_m, each solved from the one below. The rise ends below the first pose the
/// IK misses by more than tolerance_m or tolerance_rad (a joint limit, the edge of the workspace):
/// every configuration returned holds its pose, so the result may rise less than rise_m.
std::vector<Eigen::VectorXd> solve_vertical_rise(Kinematics& kin, const Eigen::VectorXd& q_from,
                                                 const Eigen::Isometry3d& T_from, double rise_m, double step_m,
                                                 double tolerance_m, double tolerance_rad,
                                                 const PoseIkConfig& config = {});

}  // namespace thorgrasp::grasp
