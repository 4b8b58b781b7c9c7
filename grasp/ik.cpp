#include "grasp/ik.hpp"

#include <cmath>

namespace thorgrasp::grasp {

namespace {

// Position error and rotation error (axis * angle, world frame) from the current TCP to the target.
Eigen::Matrix<double, 6, 1> pose_error(const Eigen::Isometry3d& T_current, const Eigen::Isometry3d& T_target) {
  Eigen::Matrix<double, 6, 1> e;
  e.head<3>() = T_target.translation() - T_current.translation();
  const Eigen::AngleAxisd aa(T_target.linear() * T_current.linear().transpose());
  e.tail<3>() = aa.angle() * aa.axis();
  return e;
}

}  // namespace

PoseIkResult solve_tcp_pose(Kinematics& kin, const Eigen::VectorXd& q_start, const Eigen::Isometry3d& T_target,
                            const PoseIkConfig& config) {
  const RobotModel& model = kin.model();
  const Eigen::VectorXd lower = model.lower_limits(), upper = model.upper_limits();
  Eigen::VectorXd q = q_start;
  const double w = config.orientation_weight_m;
  for (int it = 0; it < config.iterations; ++it) {
    kin.update(q);
    Eigen::Matrix<double, 6, 1> e = pose_error(kin.tcp_pose(), T_target);
    e.tail<3>() *= w;
    if (e.norm() < config.tolerance_m) break;
    Eigen::Matrix<double, 6, Eigen::Dynamic> J = kin.tcp_jacobian();
    J.bottomRows<3>() *= w;
    // dq = J^T (J J^T + mu I)^-1 e, capped per joint, kept inside the limits.
    const Eigen::Matrix<double, 6, 6> A = J * J.transpose() + config.damping * Eigen::Matrix<double, 6, 6>::Identity();
    Eigen::VectorXd dq = J.transpose() * A.ldlt().solve(e);
    const double largest = dq.cwiseAbs().maxCoeff();
    if (largest > config.max_step_rad) dq *= config.max_step_rad / largest;
    if (!dq.allFinite()) break;
    q = (q + dq).cwiseMax(lower).cwiseMin(upper);
  }
  kin.update(q);
  const Eigen::Matrix<double, 6, 1> e = pose_error(kin.tcp_pose(), T_target);
  return {q, e.head<3>().norm(), e.tail<3>().norm()};
}

}  // namespace thorgrasp::grasp
