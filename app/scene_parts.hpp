#pragma once
// The parts of the scene loader (internal to app/scene_*.cpp), each in its own file:
//   app/scene_json.*      the validating JSON reader (Node, Range, pointer-exact errors)
//   app/scene_random.cpp  the `random` ranges, sampled into the document before validation
//   app/scene_world.cpp   the world keys: physics, table, light, objects, robots, cameras, perturbations
//   app/scene_settings.cpp the settings tables: grasp, success, tracker
//   app/scene_loader.cpp  the top level and the cross-checks between sections

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "app/scene_json.hpp"
#include "grasp/robot_model.hpp"

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

// ---- Random ranges (app/scene_random.cpp) ----

/// A value replaced by the random section, for the note on later errors.
struct SampledValue {
  std::string target;          ///< pointer into the scene
  std::string random_pointer;  ///< "/random/<escaped target>"
  std::vector<double> values;  ///< what was drawn: the numbers, a choice's index, a count
};
/// Samples the document's `random` section into it with `seed`; returns what was drawn.
std::vector<SampledValue> apply_random(json& document, const Context& context, std::uint64_t seed);

// ---- World keys (app/scene_world.cpp) ----

Eigen::Isometry3d read_pose(const Node& node);
ObjectSpec read_object(const Node& node, const TableSpec& table);
void read_physics(const Node& node, PhysicsSpec& physics);
void read_table(const Node& node, TableSpec& table);
void read_light(const Node& node, Light& light);
/// A robot's physical description; its "script" and "grasp" keys are read by read_script and the loader.
/// A robot entry, the link names of its URDF (read once here, for the perturbations that name a
/// link) and the controllers' model of it (its gripper's opening, its collision model).
struct RobotEntry {
  RobotSpec spec;
  std::vector<std::string> link_names;
  grasp::RobotModel model;
};
RobotEntry read_robot(const Node& node);
/// The robot's home configuration must be clear of the table (by the controllers' collision model).
void check_home_clear_of_table(const Node& node, const RobotSpec& robot, const grasp::RobotModel& model, const TableSpec& table);
/// The robot's scripted keyframes (empty without a "script" key).
std::vector<JointKeyframe> read_script(const Node& node, const RobotSpec& robot);
CameraSpec read_camera(const Node& node);

/// Names of the things a perturbation may refer to, the "after" references to resolve later and
/// the triggers that wait for a controller's phase.
struct Timeline {
  const Scene& scene;
  std::vector<std::string> object_names;
  std::vector<std::string> robot_names;
  std::vector<std::vector<std::string>> robot_links;  ///< per robot, in scene order: its URDF's link names
  std::vector<std::pair<std::size_t, std::string>> after_pointers;  ///< perturbation index, pointer of "after"
  std::vector<PhaseTrigger> phase_triggers;
};
PerturbationSpec read_perturbation(const Node& node, std::size_t index, Timeline& timeline);
/// "after" triggers must name another perturbation and must not wait on each other in a cycle.
void resolve_after(const Context& context, const std::vector<PerturbationSpec>& perturbations, const Timeline& timeline);

// ---- Settings tables (app/scene_settings.cpp) ----

void read_grasp_settings(const Node& node, grasp::GraspConfig& config);
void read_success(const Node& node, SuccessSpec& success);
void read_tracker_settings(const Node& node, perception::TrackerConfig& config);

}  // namespace thorgrasp::app::scene_io
