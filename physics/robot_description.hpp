#pragma once
// A robot as the simulator builds it, read from its URDF by physics itself (urdfdom). The grasp
// controllers read the same file with their own code (grasp/robot_model.cpp); tests cross-check the
// two. Link-centric, as a Featherstone multibody is: every link but the root carries the joint that
// connects it to its parent.

#include <Eigen/Geometry>
#include <filesystem>
#include <string>
#include <vector>

#include "physics/world_spec.hpp"

namespace thorgrasp::physics {

/// A collision or visual shape of a link.
struct LinkShape {
  ShapeSpec shape;                                                ///< box, cylinder (along z), sphere or mesh (unscaled)
  Eigen::Isometry3d T_link_shape = Eigen::Isometry3d::Identity();
  Eigen::Vector3d scale = Eigen::Vector3d::Ones();                ///< a mesh's per-axis scale
  Eigen::Vector3f color_rgb{0.9f, 0.9f, 0.9f};                    ///< visuals only
  /// Visuals: the URDF gave a <material> colour. Without one, a visual mesh shows the colours and
  /// diffuse textures of its own materials (an OBJ's .mtl, a DAE's effects).
  bool urdf_color = false;
};

/// One body of the multibody and the joint to its parent.
struct RobotLink {
  enum class Joint { Fixed, Revolute, Prismatic };
  std::string name;
  int parent = -1;                     ///< parent link (index into RobotDescription::links); -1 for the root
  Joint joint = Joint::Fixed;
  std::string joint_name;
  /// The joint frame in the parent link's frame; the link frame is this times the joint's motion.
  Eigen::Isometry3d T_parent_joint = Eigen::Isometry3d::Identity();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();   ///< unit, in the joint frame
  double lower = 0.0, upper = 0.0;                   ///< position limits (rad or m)
  double max_velocity = 0.0, max_effort = 0.0;       ///< rad/s or m/s; Nm or N
  int mimics = -1;                                   ///< the link whose joint this one's follows, -1 if independent
  double mimic_multiplier = 1.0;
  double mass_kg = 0.0;
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();               ///< centre of mass in the link frame
  Eigen::Matrix3d inertia_kgm2 = Eigen::Matrix3d::Zero();        ///< about the COM, in the link frame's axes
  std::vector<LinkShape> collisions;
  std::vector<LinkShape> visuals;
};

/// The robot: links breadth-first from the root (a parent before its children), so that link
/// l > 0 is the multibody's link l - 1.
struct RobotDescription {
  std::string name;
  std::filesystem::path urdf_file;
  std::vector<RobotLink> links;
  std::vector<int> arm_links;      ///< links of the independent revolute joints, root to tip: the arm's q
  std::vector<int> finger_links;   ///< links of the prismatic joints, independent ones first
  int tcp_link = -1;               ///< the tool centre point frame

  int link_index(const std::string& link_name) const;   ///< -1 if absent
  int dof() const { return static_cast<int>(arm_links.size()); }
};

/// Reads a URDF. Mesh names may be relative to the URDF, absolute, file:// or package://NAME/...
/// (NAME looked for in each of `package_paths`, as a folder that is NAME or holds it, then in the
/// URDF's folder and its ancestors). The TCP is the link `tcp_link_name`; empty: panda_hand_tcp,
/// else panda_grasptarget. Throws std::runtime_error naming the file and the element.
RobotDescription read_robot_description(const std::filesystem::path& urdf_file, const std::string& tcp_link_name = "",
                                        const std::vector<std::filesystem::path>& package_paths = {});

}  // namespace thorgrasp::physics
