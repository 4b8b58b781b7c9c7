#pragma once
// Forward kinematics and geometric Jacobians of one robot, for the grasp observer and the controller.
// A Kinematics is the per-robot state (link poses for the last q) of an immutable RobotModel.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "grasp/robot_model.hpp"

namespace thorgrasp::grasp {

/// Forward kinematics and Jacobians of one robot standing at T_world_base.
class Kinematics {
 public:
  explicit Kinematics(const RobotModel& model, const Eigen::Isometry3d& T_world_base = Eigen::Isometry3d::Identity());
  /// A temporary model would dangle.
  explicit Kinematics(RobotModel&&, const Eigen::Isometry3d& = Eigen::Isometry3d::Identity()) = delete;

  const RobotModel& model() const { return *model_; }  ///< keeps a pointer: the model must outlive it
  const Eigen::Isometry3d& base() const { return T_world_base_; }

  /// Updates all link poses (world) for arm configuration q (size dof) and one finger's opening (m).
  void update(const Eigen::VectorXd& q, double finger_m = 0.04);
  const Eigen::VectorXd& q() const { return q_; }
  double finger_m() const { return finger_m_; }

  const Eigen::Isometry3d& link_pose(int link) const { return T_world_link_[link]; }  ///< world, like model.links
  const Eigen::Isometry3d& tcp_pose() const { return T_world_link_[model_->tcp_link]; }  ///< world

  /// 6 x dof geometric Jacobian w.r.t. the arm joints of a point rigidly attached to `link`, given in
  /// world coordinates: rows 0-2 linear velocity (m/rad), rows 3-5 angular velocity, world frame.
  Eigen::Matrix<double, 6, Eigen::Dynamic> jacobian(int link, const Eigen::Vector3d& p_world) const;
  Eigen::Matrix<double, 6, Eigen::Dynamic> tcp_jacobian() const;  ///< at the TCP origin

  /// n^T * J_linear(p_world) of `link` (1 x dof) into `out` (a row vector or a matrix row) without
  /// forming the Jacobian: the rate of the point's displacement along n_world per joint (m/rad).
  void linear_projection(int link, const Eigen::Vector3d& p_world, const Eigen::Vector3d& n_world,
                         Eigen::Ref<Eigen::RowVectorXd, 0, Eigen::InnerStride<>> out) const;

  /// Whether arm joint i (0..dof-1) moves `link`.
  bool moves(int arm_joint, int link) const { return (link_arm_mask_[link] >> arm_joint) & 1u; }

 private:
  /// A joint on a link's path to the root whose motion follows arm joint `arm` (scaled for mimics).
  struct Ancestor {
    int arm = -1;       ///< index into q
    int joint = -1;     ///< index into model.joints
    double scale = 1.0; ///< d joint position / d q[arm]
  };

  const RobotModel* model_;
  Eigen::Isometry3d T_world_base_;
  Eigen::VectorXd q_;
  double finger_m_ = 0.0;
  Eigen::VectorXd joint_q_;                       ///< every joint's position (fixed ones 0)
  std::vector<Eigen::Isometry3d> T_world_link_;   ///< world pose of each link
  std::vector<Eigen::Vector3d> joint_origin_world_;  ///< each joint's frame origin, world
  std::vector<Eigen::Vector3d> joint_axis_world_;    ///< each joint's unit axis, world
  std::vector<std::vector<Ancestor>> ancestors_;  ///< per link: joints moving it, driven by q
  std::vector<std::uint64_t> link_arm_mask_;      ///< per link: bit i set when arm joint i moves it
};

}  // namespace thorgrasp::grasp
