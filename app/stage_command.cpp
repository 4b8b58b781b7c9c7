// The command stage: joint and gripper targets to the simulated motors.
#include <algorithm>

#include "app/stages.hpp"

namespace thorgrasp::app {

namespace {
Eigen::VectorXd to_vector(const std::vector<double>& v) {
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}
}  // namespace

physics::RobotCommand scripted_command(const physics::RobotSpec& spec, const std::vector<JointKeyframe>& script, double t) {
  physics::RobotCommand cmd;
  cmd.q_target_rad = to_vector(spec.q_home_rad);
  cmd.gripper_width_m = spec.gripper_width_home_m;
  double t0 = 0.0;
  Eigen::VectorXd q0 = cmd.q_target_rad;
  double g0 = cmd.gripper_width_m;
  for (const JointKeyframe& key : script) {
    const Eigen::VectorXd q1 = to_vector(key.q_rad);
    if (t <= key.t_s) {
      const double s = key.t_s > t0 ? std::clamp((t - t0) / (key.t_s - t0), 0.0, 1.0) : 1.0;
      cmd.q_target_rad = q0 + s * (q1 - q0);
      cmd.gripper_width_m = g0 + s * (key.gripper_width_m - g0);
      return cmd;
    }
    t0 = key.t_s;
    q0 = q1;
    g0 = key.gripper_width_m;
  }
  cmd.q_target_rad = q0;
  cmd.gripper_width_m = g0;
  return cmd;
}

void command_scripted(const EpisodeModel& model, physics::World& world, double t_s) {
  for (std::size_t r = 0; r < model.scene.robots.size(); ++r) {
    const RobotTask& task = model.scene.tasks[r];
    if (!task.grasp) world.command(r, scripted_command(model.scene.robots[r], task.script, t_s));
  }
}

void command_controlled(const EpisodeModel& model, physics::World& world, std::size_t controlled,
                        const grasp::GraspOutput& output) {
  const std::size_t robot = model.controlled[controlled].robot;
  world.command(robot, {output.q_target, output.gripper_width_m});
  // Perturbations waiting for this robot's controller to be in a phase: raised (physics starts them).
  for (const PhaseTrigger& trigger : model.scene.phase_triggers) {
    if ((!trigger.robot || *trigger.robot == robot) && trigger.phase == output.phase) world.raise(trigger.event);
  }
}

}  // namespace thorgrasp::app
