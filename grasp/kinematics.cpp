#include "grasp/kinematics.hpp"

#include <stdexcept>
#include <string>

namespace thorgrasp::grasp {

Kinematics::Kinematics(const RobotModel& model, const Eigen::Isometry3d& T_world_base)
    : model_(&model), T_world_base_(T_world_base) {
  const int dof = model.dof();
  if (dof > 64) throw std::invalid_argument("Kinematics: at most 64 arm joints, the model has " + std::to_string(dof));
  const std::size_t n_links = model.links.size();
  const std::size_t n_joints = model.joints.size();
  joint_q_ = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(n_joints));
  T_world_link_.assign(n_links, T_world_base);
  joint_origin_world_.assign(n_joints, Eigen::Vector3d::Zero());
  joint_axis_world_.assign(n_joints, Eigen::Vector3d::UnitZ());

  // Which arm coordinate drives each joint: the arm joints themselves and the mimics of arm joints.
  std::vector<int> arm_of_joint(n_joints, -1);
  std::vector<double> scale_of_joint(n_joints, 1.0);
  for (int i = 0; i < dof; ++i) arm_of_joint[model.arm_joints[i]] = i;
  for (std::size_t j = 0; j < n_joints; ++j) {
    const Joint& joint = model.joints[j];
    if (joint.mimic_of >= 0 && joint.movable() && arm_of_joint[joint.mimic_of] >= 0) {
      arm_of_joint[j] = arm_of_joint[joint.mimic_of];
      scale_of_joint[j] = joint.mimic_multiplier;
    }
  }

  // Each link's ancestors driven by q, from the root outwards, and their bit mask.
  ancestors_.assign(n_links, {});
  link_arm_mask_.assign(n_links, 0);
  for (std::size_t l = 1; l < n_links; ++l) {
    const int j = model.links[l].parent_joint;
    const int parent = model.joints[j].parent_link;
    ancestors_[l] = ancestors_[parent];
    link_arm_mask_[l] = link_arm_mask_[parent];
    if (arm_of_joint[j] >= 0) {
      ancestors_[l].push_back({arm_of_joint[j], j, scale_of_joint[j]});
      link_arm_mask_[l] |= std::uint64_t{1} << arm_of_joint[j];
    }
  }
  update(Eigen::VectorXd::Zero(dof), 0.0);
}

void Kinematics::update(const Eigen::VectorXd& q, double finger_m) {
  const RobotModel& m = *model_;
  if (q.size() != m.dof()) {
    throw std::invalid_argument("Kinematics::update: q has " + std::to_string(q.size()) + " entries, the arm has " +
                                std::to_string(m.dof()) + " joints");
  }
  q_ = q;
  finger_m_ = finger_m;

  // Joint positions, as joint_positions() computes them (without allocating).
  for (int i = 0; i < m.dof(); ++i) joint_q_[m.arm_joints[i]] = q[i];
  for (int j : m.finger_joints) {
    if (m.joints[j].mimic_of < 0) joint_q_[j] = finger_m;
  }
  for (std::size_t j = 0; j < m.joints.size(); ++j) {
    const Joint& joint = m.joints[j];
    if (joint.mimic_of >= 0) joint_q_[j] = joint.mimic_multiplier * joint_q_[joint.mimic_of] + joint.mimic_offset;
  }

  // Link poses outwards from the base; each joint's world origin and axis for the Jacobians.
  T_world_link_[0] = T_world_base_;
  for (std::size_t l = 1; l < m.links.size(); ++l) {
    const int j = m.links[l].parent_joint;
    const Joint& joint = m.joints[j];
    const Eigen::Isometry3d T_world_joint = T_world_link_[joint.parent_link] * joint.T_parent_joint;
    Eigen::Isometry3d& T = T_world_link_[l];
    T = T_world_joint;
    if (joint.type == Joint::Type::Revolute) {
      T.linear() = T_world_joint.linear() * Eigen::AngleAxisd(joint_q_[j], joint.axis).toRotationMatrix();
    } else if (joint.type == Joint::Type::Prismatic) {
      T.translation() += T_world_joint.linear() * (joint_q_[j] * joint.axis);
    }
    joint_origin_world_[j] = T_world_joint.translation();
    joint_axis_world_[j] = T_world_joint.linear() * joint.axis;
  }
}

Eigen::Matrix<double, 6, Eigen::Dynamic> Kinematics::jacobian(int link, const Eigen::Vector3d& p_world) const {
  Eigen::Matrix<double, 6, Eigen::Dynamic> J = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, model_->dof());
  // Revolute: v = z x (p - o), w = z; prismatic: v = z.
  for (const Ancestor& a : ancestors_[link]) {
    const Eigen::Vector3d& z = joint_axis_world_[a.joint];
    if (model_->joints[a.joint].type == Joint::Type::Revolute) {
      J.col(a.arm).head<3>() += a.scale * z.cross(p_world - joint_origin_world_[a.joint]);
      J.col(a.arm).tail<3>() += a.scale * z;
    } else {
      J.col(a.arm).head<3>() += a.scale * z;
    }
  }
  return J;
}

Eigen::Matrix<double, 6, Eigen::Dynamic> Kinematics::tcp_jacobian() const {
  return jacobian(model_->tcp_link, tcp_pose().translation());
}

void Kinematics::linear_projection(int link, const Eigen::Vector3d& p_world, const Eigen::Vector3d& n_world,
                                   Eigen::Ref<Eigen::RowVectorXd, 0, Eigen::InnerStride<>> out) const {
  out.setZero();
  // n . (z x (p - o)) = z . ((p - o) x n) for revolute joints, n . z for prismatic ones.
  for (const Ancestor& a : ancestors_[link]) {
    const Eigen::Vector3d& z = joint_axis_world_[a.joint];
    if (model_->joints[a.joint].type == Joint::Type::Revolute) {
      out[a.arm] += a.scale * z.dot((p_world - joint_origin_world_[a.joint]).cross(n_world));
    } else {
      out[a.arm] += a.scale * z.dot(n_world);
    }
  }
}

}  // namespace thorgrasp::grasp
