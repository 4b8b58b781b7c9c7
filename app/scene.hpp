#pragma once
// A scene: the whole experiment of one episode, loaded from JSON and validated once. It is the
// physical world (physics::WorldSpec, which a physics::World is built from) together with what
// physics knows nothing of: each robot's task (a script, or a grasp task), the trackers' and the
// grasp controllers' settings, the success criteria, the triggers that wait for a controller's phase.
//
// Every field has a default and a unit; docs/scene-format.md documents the JSON that fills it.
// The loader (app/scene_loader.cpp, with the JSON reader, the random ranges, the world keys and the
// settings tables beside it) does every check of a user's input, with the file and the JSON pointer.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "grasp/grasp_config.hpp"
#include "grasp/grasp_phase.hpp"
#include "grasp/robot_model.hpp"
#include "perception/tracker_config.hpp"
#include "physics/world_spec.hpp"

namespace thorgrasp::app {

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

/// What drives a robot: its script (joint targets over time), or the grasp controller.
struct RobotTask {
  std::vector<JointKeyframe> script;     ///< interpolated joint targets; empty = hold home
  std::optional<GraspTask> grasp;        ///< set: the grasp controller drives the robot (no script then)
};

/// A perturbation that starts when a robot's grasp controller enters a phase (its physics trigger
/// is a Signal, which the episode raises).
struct PhaseTrigger {
  std::size_t event = 0;              ///< index into WorldSpec::perturbations
  std::optional<std::size_t> robot;   ///< whose controller (index into robots); nullopt: any
  grasp::GraspPhase phase = grasp::GraspPhase::Close;
};

/// When an episode counts as a success.
struct SuccessSpec {
  double lift_m = 0.10;   ///< the target must end held by the robot, at least this far above where it was when the grasp closed
  double goal_tolerance_m = 0.03;  ///< with carry_to poses: the target must end held this near the last one
};

/// The whole experiment: the world and everything around it.
struct Scene : physics::WorldSpec {
  std::string name;
  std::string description;
  double duration_s = 10.0;
  std::uint64_t seed = 1;
  std::vector<RobotTask> tasks;              ///< one per robot, in the order of `robots`
  std::vector<PhaseTrigger> phase_triggers;  ///< the perturbations that wait for a controller's phase
  perception::TrackerConfig tracker;  ///< settings of the trackers and the detection ("tracker" section)
  grasp::GraspConfig grasp;  ///< settings of every robot's grasp controller
  SuccessSpec success;
  /// With Randomize::Yes: each target of the `random` section (a JSON pointer) and the value drawn
  /// for it (one number, or one per element of an array), in the section's order.
  std::vector<std::pair<std::string, std::vector<double>>> sampled;
};

/// How the controllers read a robot's URDF: its TCP link and offset, its package paths.
grasp::UrdfOptions urdf_options(const physics::RobotSpec& robot);

/// The scene format's rotations ({"rpy_deg": [roll, pitch, yaw]}): R = Rz(yaw) Ry(pitch) Rx(roll).
Eigen::Matrix3d rotation_from_rpy_deg(const Eigen::Vector3d& rpy_deg);
/// The angles of a rotation in that convention (pitch in [-90, 90] deg).
Eigen::Vector3d rpy_deg_from_rotation(const Eigen::Matrix3d& R);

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

}  // namespace thorgrasp::app
