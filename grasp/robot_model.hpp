#pragma once
// The robot's kinematic and inertial description, read from a URDF: the one source of truth for
// both the simulated multibody and the controller's kinematics.

#include <Eigen/Geometry>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace thorgrasp::grasp {

struct ConvexHull;

/// A URDF that cannot be used; the message names the file and the element.
class RobotModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A collision or visual primitive attached to a link.
struct Geometry {
  enum class Kind { Box, Cylinder, Sphere, Mesh };
  Kind kind = Kind::Box;
  Eigen::Isometry3d T_link_geometry = Eigen::Isometry3d::Identity();
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();  ///< box: full edge lengths
  double radius_m = 0.0;                            ///< cylinder (along its z) and sphere
  double length_m = 0.0;                            ///< cylinder
  std::filesystem::path mesh_file;                  ///< mesh: resolved absolute path
  Eigen::Vector3d mesh_scale = Eigen::Vector3d::Ones();
  /// A collision mesh: the convex hull of each of its parts (scaled, in the mesh's frame), cut to
  /// UrdfOptions::hull_max_vertices; shared between models loaded from the same file.
  std::vector<std::shared_ptr<const ConvexHull>> hulls;
  Eigen::Vector4f color_rgba{0.9f, 0.9f, 0.9f, 1.0f};  ///< visuals only
};

/// A rigid link with its inertia (about the centre of mass, in the link frame).
struct Link {
  std::string name;
  int parent_joint = -1;  ///< index into RobotModel::joints; -1 for the root
  double mass_kg = 0.0;
  Eigen::Vector3d com_m = Eigen::Vector3d::Zero();
  Eigen::Matrix3d inertia_kgm2 = Eigen::Matrix3d::Zero();
  std::vector<Geometry> collisions;
  std::vector<Geometry> visuals;
};

/// A joint between a parent and a child link. The child frame is T_parent_joint * motion(q).
struct Joint {
  enum class Type { Fixed, Revolute, Prismatic };
  std::string name;
  Type type = Type::Fixed;
  int parent_link = -1;
  int child_link = -1;
  Eigen::Isometry3d T_parent_joint = Eigen::Isometry3d::Identity();
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();  ///< unit axis in the joint frame
  double lower = 0.0, upper = 0.0;                  ///< position limits (rad or m)
  double max_velocity = 0.0;                        ///< rad/s or m/s
  double max_effort = 0.0;                          ///< Nm or N
  int mimic_of = -1;          ///< index of the joint this one mimics, -1 if independent
  double mimic_multiplier = 1.0;
  double mimic_offset = 0.0;
  bool movable() const { return type != Type::Fixed; }
};

/// A tree of links and joints in topological order: links[0] is the root and every joint's
/// parent link comes before its child link.
struct RobotModel {
  std::string name;
  std::filesystem::path urdf_file;
  std::vector<Link> links;
  std::vector<Joint> joints;
  std::vector<int> arm_joints;      ///< independent revolute joints in chain order: the arm's q
  std::vector<int> finger_joints;   ///< prismatic joints (independent first, then mimics)
  int tcp_link = -1;                ///< the tool centre point frame
  /// The gripper's largest opening (m): the sum of the finger joints' upper limits (a mimic's
  /// through its multiplier and offset); 0 without finger joints.
  double max_opening_m = 0.0;

  int link_index(const std::string& link_name) const;   ///< -1 if absent
  int joint_index(const std::string& joint_name) const; ///< -1 if absent
  int dof() const { return static_cast<int>(arm_joints.size()); }
  Eigen::VectorXd lower_limits() const;     ///< of the arm joints
  Eigen::VectorXd upper_limits() const;
  Eigen::VectorXd velocity_limits() const;
  Eigen::VectorXd effort_limits() const;
};

/// How a URDF is read.
struct UrdfOptions {
  /// The TCP link. Empty: a link named panda_hand_tcp, else one named panda_grasptarget; a URDF
  /// with neither (or without the link named) is refused.
  std::string tcp_link;
  /// The TCP in the TCP link's frame. When it is not the identity, the model gets a fixed link
  /// "<tcp_link>_offset" at that pose, and that link is the TCP.
  Eigen::Isometry3d T_link_tcp = Eigen::Isometry3d::Identity();
  /// Folders searched for package://NAME/... before the URDF's folder and its ancestors: a folder
  /// that is NAME itself, or holds NAME.
  std::vector<std::filesystem::path> package_paths;
  /// Vertex budget of a collision mesh part's hull (0: the exact hull).
  int hull_max_vertices = 32;
};

/// Reads a URDF with urdfdom. Mesh file names may be relative to the URDF, absolute, file:// or
/// package://NAME/... (see UrdfOptions::package_paths). Collision meshes are read (assimp) and
/// their parts' convex hulls computed. Throws RobotModelError naming the file and the element.
RobotModel load_urdf(const std::filesystem::path& file, const UrdfOptions& options = {});

/// Where a URDF's mesh name is on disk: package://NAME/rest is looked for in each of
/// `package_paths` (a folder that is NAME, or holds NAME), then in the URDF's folder and its
/// ancestors; file:// and plain names are paths (relative ones to the URDF's folder). Throws
/// std::runtime_error naming the URDF, the mesh and where it was looked for.
std::filesystem::path resolve_mesh_uri(const std::string& name, const std::filesystem::path& urdf_file,
                                       const std::vector<std::filesystem::path>& package_paths);

/// Position of every joint (the joint-space vector of all joints, fixed ones ignored) from the
/// arm configuration and the width of one finger; mimic joints follow their master.
Eigen::VectorXd joint_positions(const RobotModel& model, const Eigen::VectorXd& q_arm, double finger_m = 0.0);

/// Poses of all links in the robot's base (root link) frame for the arm configuration q_arm.
std::vector<Eigen::Isometry3d> forward_kinematics(const RobotModel& model, const Eigen::VectorXd& q_arm,
                                                  double finger_m = 0.0);

/// Joint torques that hold the arm still against gravity (Nm), given the base's gravity vector.
Eigen::VectorXd gravity_torques(const RobotModel& model, const Eigen::VectorXd& q_arm,
                                const Eigen::Vector3d& gravity_base_mps2, double finger_m = 0.0);

}  // namespace thorgrasp::grasp
