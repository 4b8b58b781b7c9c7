#pragma once
// The description of the physical world a World is built from: the table, the objects, the
// robots (URDF, base, home, motors), the cameras and the perturbation timeline. The experiment
// around it (the tracker's and the grasp controllers' settings, the robots' tasks, the success
// criteria) is app::Scene, which extends this with them; its loader fills both from JSON.
//
// Every field has a default and a unit; docs/scene-format.md documents the JSON that fills it.

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "perception/camera_model.hpp"
#include "physics/camera_noise.hpp"
#include "physics/renderer.hpp"

namespace thorgrasp::physics {

/// Geometry of an object or a proxy body.
struct ShapeSpec {
  enum class Kind { Box, Cylinder, Sphere, Capsule, Mesh };
  Kind kind = Kind::Box;
  Eigen::Vector3d size_m{0.05, 0.05, 0.05};  ///< box: full edge lengths
  double radius_m = 0.03;                    ///< cylinder, sphere, capsule
  double height_m = 0.1;                     ///< cylinder: full height; capsule: length between cap centres
  std::filesystem::path mesh_file;           ///< mesh: absolute path (resolved against the scene file)
  double mesh_scale = 1.0;                   ///< mesh: uniform scale applied to the file's units

  static ShapeSpec sphere(double radius_m) {
    ShapeSpec s;
    s.kind = Kind::Sphere;
    s.radius_m = radius_m;
    return s;
  }
  static ShapeSpec box(const Eigen::Vector3d& size_m) {
    ShapeSpec s;
    s.kind = Kind::Box;
    s.size_m = size_m;
    return s;
  }
};

/// How far the shape, turned by R about its frame's origin, reaches below that origin along world z
/// (the support distance in -z): an object at height h above a plane, origin at h + this, touches it.
/// Exact for the primitives; for a mesh, its lowest vertex.
double reach_below_origin(const ShapeSpec& shape, const Eigen::Matrix3d& R);

/// Rotations that leave an object looking the same (for evaluating rotation errors).
enum class Symmetry {
  None,   ///< every rotation counts
  Axial,  ///< rotations about the object's z axis do not count (cans, rolls)
};

/// A rigid object on the table. Unknown to the tracker and the grasp planner; ground truth for metrics.
struct ObjectSpec {
  std::string name;
  ShapeSpec shape;
  double mass_kg = 0.1;
  double friction = 1.0;
  double spinning_friction = 0.005;
  double rolling_friction = 0.01;  ///< m; damps the rim rocking that Bullet's cylinder contacts otherwise sustain
  double restitution = 0.0;
  Eigen::Vector3f color_rgb{0.8f, 0.8f, 0.8f};
  std::filesystem::path texture_file;  ///< optional image mapped with the mesh's uvs
  Surface surface = Surface::Matte;
  Symmetry symmetry = Symmetry::None;  ///< default: Axial for cylinders, None otherwise
  Eigen::Isometry3d T_world_object = Eigen::Isometry3d::Identity();
};

/// The table: a static box whose top face is the plane z = top_z_m.
struct TableSpec {
  Eigen::Vector3d size_m{1.2, 1.6, 0.05};      ///< full extents; the top face is at top_z_m
  Eigen::Vector2d center_xy_m{0.45, 0.0};
  double top_z_m = 0.0;
  double friction = 0.5;  ///< Bullet multiplies frictions: 0.5 x an object's 1.0 slides before a tall can tips
  Eigen::Vector3f color_rgb{0.55f, 0.42f, 0.30f};
  double floor_z_m = -0.75;                    ///< a static ground plane below the table
};

/// One robot: a URDF, where it stands, and how it starts.
struct RobotSpec {
  std::string name;
  std::filesystem::path urdf_file;
  /// The TCP link; empty: panda_hand_tcp, else panda_grasptarget (a URDF with neither is refused).
  std::string tcp_link;
  Eigen::Isometry3d T_link_tcp = Eigen::Isometry3d::Identity();  ///< the TCP in the TCP link's frame
  /// Folders searched for the URDF's package://NAME/... meshes before its own folder and ancestors.
  std::vector<std::filesystem::path> package_paths;
  Eigen::Isometry3d T_world_base = Eigen::Isometry3d::Identity();
  std::vector<double> q_home_rad;        ///< home configuration of the arm joints
  double gripper_width_home_m = 0.08;
  std::vector<double> motor_max_torque_nm;  ///< per arm joint (Nm): above this the arm yields; empty = URDF effort limits
  double grip_force_n = 30.0;            ///< gripper force limit
};

/// A pinhole RGB-D camera in the scene.
struct CameraSpec {
  enum class Role { Tracking, Detection, Overview };
  std::string name;
  Role role = Role::Tracking;
  perception::CameraModel model;  ///< intrinsics, pose and range
  double rate_hz = 30.0;
  NoiseModel noise;
};

/// When a perturbation starts.
struct Trigger {
  enum class Kind { AtTime, TcpWithin, Signal, After };
  Kind kind = Kind::AtTime;
  double at_s = 0.0;          ///< AtTime: simulated time (s)
  std::string robot;          ///< TcpWithin: whose TCP (Signal: raised by the episode with World::raise, e.g. when
                              ///< a robot's controller enters a phase; physics knows no controller)
  std::string object;         ///< TcpWithin: which object
  double distance_m = 0.1;    ///< TcpWithin: fires when |p_tcp - p_object| < distance
  std::string after;          ///< After: fires when this perturbation has ended
  double delay_s = 0.0;       ///< added to any condition before the perturbation starts

  static Trigger at_time(double t_s) {
    Trigger t;
    t.at_s = t_s;
    return t;
  }
  static Trigger tcp_within(std::string robot_name, std::string object_name, double d_m) {
    Trigger t;
    t.kind = Kind::TcpWithin;
    t.robot = std::move(robot_name);
    t.object = std::move(object_name);
    t.distance_m = d_m;
    return t;
  }
};

/// The kinematic hand that pushes, carries or drags; drawn in the video.
struct HandSpec {
  ShapeSpec shape = ShapeSpec::sphere(0.04);
  Eigen::Vector3f color_rgb{0.87f, 0.68f, 0.55f};
};

/// The hand pushes an object: a min-jerk path into the object at human speed, then retracts.
struct PushObject {
  std::string object;
  Eigen::Vector3d direction{0.0, 1.0, 0.0};  ///< push direction in the world (normalized on load)
  double distance_m = 0.1;       ///< how far the hand travels past first contact
  double speed_mps = 0.25;       ///< mean speed along the path
  double height_m = 0.0;         ///< contact height above the object's centre
  double clearance_m = 0.05;     ///< the hand starts this far from the object's surface
  HandSpec hand;
};

/// The hand takes an object, carries it to a new pose, and lets go.
struct MoveObject {
  std::string object;
  Eigen::Isometry3d T_world_goal = Eigen::Isometry3d::Identity();  ///< where the object is put
  double duration_s = 2.0;       ///< carrying time (min-jerk in position and orientation)
  double max_force_n = 60.0;     ///< the hand lets go when pulled harder
  HandSpec hand;
};

/// The hand grabs a robot link with a bounded-force spring and drags it, or holds it still.
struct DisplaceArm {
  std::string robot;
  std::string link;
  Eigen::Vector3d offset_m = Eigen::Vector3d::Zero();        ///< grab point in the link frame
  Eigen::Vector3d displacement_m{0.0, 0.15, 0.0};            ///< world displacement of the grab point
  double move_s = 1.0;           ///< min-jerk time to reach the displacement
  double hold_s = 1.0;           ///< time held at the displacement before letting go
  double stiffness_n_per_m = 5000.0;  ///< the human's grip spring
  double damping_n_s_per_m = 80.0;
  double max_force_n = 150.0;         ///< a firm two-handed pull
  HandSpec hand;
};

/// A body that moves through the camera's view along waypoints.
struct Occluder {
  ShapeSpec shape = ShapeSpec::box({0.08, 0.02, 0.08});
  Eigen::Vector3f color_rgb{0.2f, 0.35f, 0.8f};
  std::vector<Eigen::Vector3d> waypoints_m;  ///< world positions; min-jerk between consecutive ones
  double segment_s = 1.0;                    ///< time per segment
  double hold_s = 0.0;                       ///< pause at each interior waypoint
  bool collides = false;                     ///< whether it pushes things it touches
};

/// The hand grabs a body (an object, or a robot link) at a point and pulls it towards a target
/// that moves as a person's hand does: a bounded-force spring-damper between the grab point and
/// the target. `thorgrasp view` records a mouse drag as one; a scene can script one.
struct DragBody {
  struct Target {
    double t_s = 0.0;  ///< since the drag started
    Eigen::Vector3d position_m = Eigen::Vector3d::Zero();  ///< world position the grab point is pulled to
  };
  std::string object;                                  ///< the dragged object, or empty for a robot link
  std::string robot, link;                             ///< the dragged robot link (when `object` is empty)
  Eigen::Vector3d grab_m = Eigen::Vector3d::Zero();    ///< grab point in the object's (link's) frame
  std::vector<Target> path;  ///< non-empty, t_s non-decreasing from 0: the target jumps to each position at its time and holds it
  double duration_s = 1.0;   ///< lets go this long after the start
  double stiffness_n_per_m = 1000.0;  ///< objects; a robot link's default is displace_arm's 5000
  double damping_n_s_per_m = 30.0;    ///< objects; a robot link's default is 80
  double max_force_n = 40.0;          ///< a one-handed pull; a robot link's default is 150
  HandSpec hand;

  /// Spring settings for a robot link (those of displace_arm).
  static DragBody for_link() {
    DragBody drag;
    drag.stiffness_n_per_m = 5000.0;
    drag.damping_n_s_per_m = 80.0;
    drag.max_force_n = 150.0;
    return drag;
  }
  /// The target at `t_s` since the start (the last one at or before it).
  const Eigen::Vector3d& target_at(double t_s) const;
};

/// One entry of the perturbation timeline.
struct PerturbationSpec {
  std::string name;  ///< unique; defaults to "<type><index>"
  Trigger trigger;
  std::variant<PushObject, MoveObject, DisplaceArm, Occluder, DragBody> action;
  std::string type_name() const;
  /// What it acts on: an object's name, "<robot>/<link>", or "" (an occluder).
  std::string body() const;
};

/// Perturbation type names (the JSON's "type"), in the order of PerturbationSpec::action's alternatives.
inline constexpr std::array<std::string_view, 5> kPerturbationTypes = {"push_object", "move_object", "displace_arm",
                                                                       "occluder", "drag"};
static_assert(kPerturbationTypes.size() == std::variant_size_v<decltype(PerturbationSpec::action)>);

/// Bullet settings (see docs/design.md for why these defaults).
struct PhysicsSpec {
  double dt_s = 1.0 / 240.0;
  int solver_iterations = 50;
  Eigen::Vector3d gravity_mps2{0.0, 0.0, -9.81};
};

/// The physical world.
struct WorldSpec {
  std::filesystem::path file;  ///< the JSON file it came from (for messages and relative paths)
  PhysicsSpec physics;
  TableSpec table;
  Light light;
  std::vector<ObjectSpec> objects;
  std::vector<RobotSpec> robots;
  std::vector<CameraSpec> cameras;
  std::vector<PerturbationSpec> perturbations;

  /// Index of the named object, or nullopt.
  std::optional<std::size_t> find_object(const std::string& name) const;
  std::optional<std::size_t> find_robot(const std::string& name) const;
  /// The first camera with this role, or nullptr.
  const CameraSpec* camera_with_role(CameraSpec::Role role) const;
};

}  // namespace thorgrasp::physics
