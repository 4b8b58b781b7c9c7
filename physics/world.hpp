#pragma once
// The simulated world: Bullet (double precision, btMultiBodyDynamicsWorld) with a table, a floor,
// objects, robots as multibodies, and the perturbation actors of the scene's timeline.

#include <Eigen/Geometry>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "physics/robot_description.hpp"
#include "physics/world_spec.hpp"

namespace thorgrasp::physics {

/// What a robot is told to do: arm joint targets and a gripper width.
struct RobotCommand {
  Eigen::VectorXd q_target_rad;   ///< arm joint position targets
  double gripper_width_m = 0.08;  ///< opening between the fingers (0 .. 0.08 for a Panda)
};

/// The measured state of one simulated robot (what its joint encoders would report).
struct RobotState {
  Eigen::VectorXd q_rad;
  Eigen::VectorXd dq_radps;
  double gripper_width_m = 0.0;
  Eigen::Isometry3d T_world_tcp = Eigen::Isometry3d::Identity();
};

/// A pair of bodies touching. Names: object names, "table", "floor", "<robot>/<link>", "hand:<event>".
struct Contact {
  std::string a, b;
  Eigen::Vector3d point_world = Eigen::Vector3d::Zero();
  double normal_force_n = 0.0;
};

/// Where a timeline entry stands.
struct EventState {
  enum class Status { Waiting, Active, Done };
  std::string name;
  std::string type;  ///< push_object, move_object, displace_arm, occluder, drag
  Status status = Status::Waiting;
  double start_s = -1.0;  ///< when it started, -1 before
  double end_s = -1.0;    ///< when it ended, -1 before
  /// The human's force on the last step (N, world): the spring of a drag, displace_arm or
  /// move_object; zero for the kinematic hands (their push is a contact) and occluders.
  Eigen::Vector3d force_n = Eigen::Vector3d::Zero();
};

/// A body to draw that is not an object or a robot link: the human's hand, an occluder.
struct ProxyVisual {
  std::string event;  ///< the perturbation it belongs to
  ShapeSpec shape;
  Eigen::Isometry3d T_world_body = Eigen::Isometry3d::Identity();
  Eigen::Vector3f color_rgb{0.87f, 0.68f, 0.55f};
  bool occluder = false;
};

class World {
 public:
  /// Builds the world from a validated description. Throws std::runtime_error (naming the file)
  /// when a mesh or URDF it names cannot be loaded.
  explicit World(const WorldSpec& scene);
  ~World();
  World(const World&) = delete;
  World& operator=(const World&) = delete;

  /// Advances by one physics step (scene.physics.dt_s): triggers and actors, motors, Bullet.
  void step();
  double time_s() const;
  double dt_s() const;
  const WorldSpec& scene() const;

  // ---- robots ----
  std::size_t robot_count() const;
  /// The robot as the simulator read it from its URDF.
  const RobotDescription& robot_description(std::size_t robot) const;
  /// The arm torques that gravity compensation adds now (Nm), computed by Bullet's multibody.
  Eigen::VectorXd gravity_torques(std::size_t robot) const;
  RobotState robot_state(std::size_t robot) const;
  void command(std::size_t robot, const RobotCommand& command);
  /// Puts the arm at q_rad and each finger at finger_m, at rest, with the motors holding there
  /// (a reset of the robot, not a motion: nothing in between is simulated).
  void set_joint_positions(std::size_t robot, const Eigen::VectorXd& q_rad, double finger_m);
  /// World poses of all links of a robot (indexed like RobotDescription::links), from the simulation.
  std::vector<Eigen::Isometry3d> link_poses(std::size_t robot) const;

  // ---- ground truth (evaluation only: never handed to perception or grasp) ----
  Eigen::Isometry3d object_pose(std::size_t object) const;
  Eigen::Vector3d object_velocity(std::size_t object) const;
  std::vector<Contact> contacts() const;
  /// The object a robot holds: touched by both fingers. nullopt when none.
  std::optional<std::size_t> held_object(std::size_t robot) const;

  // ---- timeline ----
  /// Raises the Signal trigger of a timeline entry: it starts (after its delay) on the next step.
  void raise(std::size_t event);
  const std::vector<EventState>& events() const;
  /// Names of the events active now.
  std::vector<std::string> active_events() const;
  /// The human's hands and the occluders as they are now.
  std::vector<ProxyVisual> proxies() const;

  // ---- the human in the loop (thorgrasp view): the timeline grows and changes while it runs ----
  /// Appends a perturbation to the timeline; it starts when its trigger holds (an `at_s` of now:
  /// on the next step). The world's scene().perturbations then holds it, so that a scene written
  /// from them replays the episode. Throws std::invalid_argument for a name already used or a body
  /// (object, robot, link) the world does not have.
  std::size_t add_perturbation(PerturbationSpec perturbation);
  /// Replaces the action of a perturbation with one of the same type. A drag's targets and
  /// duration and an occluder's waypoints and times apply from the next step, also while it runs;
  /// other types read theirs when they start. Throws std::invalid_argument for another type.
  void update_perturbation(std::size_t event, PerturbationSpec perturbation);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

/// Bullet collision shape dimensions and render meshes of a ShapeSpec are built from the same numbers.
TriangleMesh render_mesh(const ShapeSpec& shape);

}  // namespace thorgrasp::physics
