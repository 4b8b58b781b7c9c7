#pragma once
// A scene: the static description of one episode, loaded from JSON and validated once.
//
// Every field has a default and a unit; docs/scene-format.md documents the JSON that fills it.

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <variant>
#include <vector>

#include "grasp/grasp_controller.hpp"
#include "perception/camera_model.hpp"
#include "perception/tracker_config.hpp"
#include "physics/camera_noise.hpp"
#include "physics/renderer.hpp"

namespace thorgrasp::physics {

/// A scene file that cannot be used: names the file, the JSON pointer and what was expected.
class SceneError : public std::runtime_error {
 public:
  SceneError(std::filesystem::path file, std::string pointer, std::string message)
      : std::runtime_error(file.string() + ": " + (pointer.empty() ? "/" : pointer) + ": " + message),
        file_(std::move(file)), pointer_(std::move(pointer)), message_(std::move(message)) {}
  const std::filesystem::path& file() const { return file_; }
  const std::string& pointer() const { return pointer_; }  ///< RFC 6901 pointer, "" for the root
  const std::string& message() const { return message_; }  ///< what was expected

 private:
  std::filesystem::path file_;
  std::string pointer_;
  std::string message_;
};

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

/// A scripted joint-space keyframe for a robot (used until the grasp controller drives it).
struct JointKeyframe {
  double t_s = 0.0;
  std::vector<double> q_rad;  ///< arm joints, one per actuated revolute joint
  double gripper_width_m = 0.08;
};

/// The grasp controller's task for a robot: grasp this object and lift it, then optionally carry it
/// through poses and hand it over to another robot.
struct GraspTask {
  std::string object;                          ///< the target (tracked by the tracking camera)
  std::vector<Eigen::Isometry3d> carry_to;     ///< object poses (world) after the lift; the last one is the goal
  std::string give_to;                         ///< robot that takes the object over at the last carry_to pose
  std::string take_from;                       ///< robot that hands the object over to this one
  /// Where along the object's height to grasp: the grasp point is the centre moved along the box
  /// axis nearest vertical by this share of that extent (-0.5 bottom .. 0.5 top). A hand-over
  /// gives from one half and takes at the other, so the hands do not meet.
  double height_fraction = 0.0;
  /// This robot's min_approach_alignment (see grasp::ObserverConfig), replacing the scene-wide
  /// value of grasp.observer; absent: that value. Lets a hand-over taker approach straight towards
  /// its partner while the giver keeps the half-space.
  std::optional<double> min_approach_alignment;
};

/// One robot: a URDF, where it stands, and how it starts.
struct RobotSpec {
  std::string name;
  std::filesystem::path urdf_file;
  Eigen::Isometry3d T_world_base = Eigen::Isometry3d::Identity();
  std::vector<double> q_home_rad;        ///< home configuration of the arm joints
  double gripper_width_home_m = 0.08;
  std::vector<double> motor_max_torque_nm;  ///< per arm joint (Nm): above this the arm yields; empty = URDF effort limits
  double grip_force_n = 30.0;            ///< gripper force limit
  std::vector<JointKeyframe> script;     ///< joint targets over time (interpolated); empty = hold home
  std::optional<GraspTask> grasp;        ///< set: the grasp controller drives the robot (no script then)
};

/// When an episode counts as a success.
struct SuccessSpec {
  double lift_m = 0.10;   ///< the target must end held by the robot, at least this far above where it was when the grasp closed
  double goal_tolerance_m = 0.03;  ///< with carry_to poses: the target must end held this near the last one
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
  enum class Kind { AtTime, TcpWithin, Phase, After };
  Kind kind = Kind::AtTime;
  double at_s = 0.0;          ///< AtTime: simulated time (s)
  std::string robot;          ///< TcpWithin: whose TCP
  std::string object;         ///< TcpWithin: which object
  double distance_m = 0.1;    ///< TcpWithin: fires when |p_tcp - p_object| < distance
  std::string phase;          ///< Phase: fires when the grasp controller enters this phase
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

/// One entry of the perturbation timeline.
struct PerturbationSpec {
  std::string name;  ///< unique; defaults to "<type><index>"
  Trigger trigger;
  std::variant<PushObject, MoveObject, DisplaceArm, Occluder> action;
  std::string type_name() const;
};

/// Bullet settings (see docs/design.md for why these defaults).
struct PhysicsSpec {
  double dt_s = 1.0 / 240.0;
  int solver_iterations = 50;
  Eigen::Vector3d gravity_mps2{0.0, 0.0, -9.81};
};

/// The whole scene.
struct Scene {
  std::filesystem::path file;  ///< the JSON file it came from
  std::string name;
  std::string description;
  double duration_s = 10.0;
  std::uint64_t seed = 1;
  PhysicsSpec physics;
  TableSpec table;
  Light light;
  std::vector<ObjectSpec> objects;
  std::vector<RobotSpec> robots;
  std::vector<CameraSpec> cameras;
  std::vector<PerturbationSpec> perturbations;
  perception::TrackerConfig tracker;  ///< settings of the trackers and the detection ("tracker" section)
  grasp::GraspConfig grasp;  ///< settings of every robot's grasp controller
  SuccessSpec success;

  /// Index of the named object, or nullopt.
  std::optional<std::size_t> find_object(const std::string& name) const;
  std::optional<std::size_t> find_robot(const std::string& name) const;
  /// The first camera with this role, or nullptr.
  const CameraSpec* camera_with_role(CameraSpec::Role role) const;
};

/// Whether the scene's `random` ranges are sampled (stress tests) or the nominal values used.
enum class Randomize { No, Yes };

/// Loads and validates a scene. `seed` overrides the file's seed (Scene::seed holds the effective
/// one). With Randomize::Yes the `random` section is sampled with that seed before validation; with
/// Randomize::No the section is checked but the nominal values are kept. Throws SceneError.
Scene load_scene(const std::filesystem::path& file, std::optional<std::uint64_t> seed = std::nullopt,
                 Randomize randomize = Randomize::No);

/// Same, from JSON text; `file` is used for messages and to resolve relative paths.
Scene parse_scene(const std::string& json_text, const std::filesystem::path& file,
                  std::optional<std::uint64_t> seed = std::nullopt, Randomize randomize = Randomize::No);

}  // namespace thorgrasp::physics
