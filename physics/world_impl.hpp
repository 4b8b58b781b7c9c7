#pragma once
// Internal to physics/: the Bullet objects behind World, shared by world.cpp and perturbation.cpp.

#include <btBulletDynamicsCommon.h>
#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>

#include <memory>
#include <unordered_map>

#include "physics/robot_description.hpp"
#include "physics/world.hpp"

namespace thorgrasp::physics {

inline btVector3 to_bt(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }
inline Eigen::Vector3d to_eigen(const btVector3& v) { return {v.x(), v.y(), v.z()}; }
btTransform to_bt(const Eigen::Isometry3d& T);
Eigen::Isometry3d to_eigen(const btTransform& T);
inline Eigen::Matrix3d to_eigen(const btMatrix3x3& R) {
  Eigen::Matrix3d out;
  for (int r = 0; r < 3; ++r) out.row(r) << R[r].x(), R[r].y(), R[r].z();
  return out;
}

/// Builds the Bullet collision shape of a ShapeSpec (margin 1 mm). For meshes, the convex hull of
/// the file's vertices, shifted so that the body frame sits at the hull's centroid.
struct BuiltShape {
  std::unique_ptr<btCollisionShape> shape;
  Eigen::Isometry3d T_body_shape = Eigen::Isometry3d::Identity();  ///< shape (object) frame in the body frame
};
BuiltShape build_shape(const ShapeSpec& spec);

class Actor;

/// One rigid object of the scene.
struct SimObject {
  std::string name;
  std::unique_ptr<btCollisionShape> shape;
  std::unique_ptr<btDefaultMotionState> motion;
  std::unique_ptr<btRigidBody> body;
  Eigen::Isometry3d T_body_object = Eigen::Isometry3d::Identity();  ///< scene object frame in the body (COM) frame
};

/// One robot as a btMultiBody with its motors.
struct SimRobot {
  std::string name;
  RobotDescription description;   ///< read from the URDF by physics (physics/robot_description.hpp)
  Eigen::Isometry3d T_world_base = Eigen::Isometry3d::Identity();
  std::unique_ptr<btMultiBody> body;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btMultiBodyConstraint>> constraints;  ///< limits, gear
  std::vector<btMultiBodyJointMotor*> arm_motors;                  ///< owned by `constraints`
  btMultiBodyJointMotor* finger_motor = nullptr;                   ///< owned by `constraints`
  std::vector<int> arm_links;     ///< Bullet link index of each arm joint
  std::vector<int> finger_links;  ///< Bullet link index of each finger joint
  Eigen::VectorXd q_target;
  Eigen::VectorXd q_lower, q_upper;  ///< arm joint limits
  Eigen::VectorXd motor_max_torque_nm;
  double finger_target_m = 0.04;   ///< commanded position of one finger
  double finger_ramped_m = 0.04;   ///< what the motor is asked for now (ramped at finger_speed)
  double grip_force_n = 30.0;

  /// Bullet link index of a description link (the root is the base, -1).
  static int bullet_link(int link) { return link - 1; }
  Eigen::VectorXd q() const;
  double finger_position_m() const;
  /// World poses of the description's links, from the multibody's state (Bullet's kinematics).
  std::vector<Eigen::Isometry3d> link_poses() const;
  /// Arm joint torques that hold the multibody still against gravity, from its own masses and frames.
  Eigen::VectorXd gravity_torques(const Eigen::Vector3d& gravity_mps2) const;
};

struct World::Impl {
  explicit Impl(const WorldSpec& scene);
  ~Impl();

  WorldSpec scene;
  double time_s = 0.0;
  std::uint64_t step_count = 0;

  // Bullet, in construction order (destroyed in reverse).
  std::unique_ptr<btDefaultCollisionConfiguration> collision_config;
  std::unique_ptr<btCollisionDispatcher> dispatcher;
  std::unique_ptr<btBroadphaseInterface> broadphase;
  std::unique_ptr<btMultiBodyConstraintSolver> solver;
  std::unique_ptr<btMultiBodyDynamicsWorld> world;

  std::vector<std::unique_ptr<btCollisionShape>> static_shapes;
  std::vector<std::unique_ptr<btRigidBody>> static_bodies;
  std::vector<SimObject> objects;
  std::vector<SimRobot> robots;
  std::unordered_map<const btCollisionObject*, std::string> names;  ///< for contact reports

  std::vector<EventState> events;
  std::vector<std::unique_ptr<Actor>> actors;     ///< one per event, created at its start
  std::vector<double> trigger_time_s;             ///< when each waiting event's condition held (+delay)
  std::vector<bool> raised;                       ///< Signal triggers the episode has raised

  void update_timeline();
  Eigen::Isometry3d object_pose(std::size_t i) const;
  std::vector<Eigen::Isometry3d> link_poses(std::size_t robot) const;
};

}  // namespace thorgrasp::physics
