// The observe stage: the grasp configuration observer of each controlled robot, beside its controller.
#include <chrono>

#include "app/metrics.hpp"
#include "app/stages.hpp"

namespace thorgrasp::app {

ControlledRobotState make_controlled_robot(const EpisodeModel& model, std::size_t controlled, std::uint64_t seed) {
  const ControlledRobotModel& c = model.controlled[controlled];
  const physics::RobotSpec& spec = model.scene.robots[c.robot];
  const grasp::RobotModel& robot = model.robots[c.robot];
  const Eigen::VectorXd q_home =
      Eigen::Map<const Eigen::VectorXd>(spec.q_home_rad.data(), static_cast<Eigen::Index>(spec.q_home_rad.size()));
  grasp::GraspConfig config = c.config;
  config.observer.seed = observer_seed(seed, c.robot);
  ControlledRobotState state{grasp::GraspObserver(robot, spec.T_world_base, q_home, config.observer, config.motion),
                             grasp::GraspController(robot, spec.T_world_base, q_home, config),
                             {},
                             {},
                             0.0};
  state.controller.set_plan(c.plan);
  state.message = state.controller.message();
  return state;
}

RobotsInView make_robots_in_view(const EpisodeModel& model) {
  RobotsInView robots;
  for (std::size_t r = 0; r < model.robots.size(); ++r) {
    robots.collision.emplace_back(model.robots[r]);
    robots.kinematics.emplace_back(model.robots[r], model.scene.robots[r].T_world_base);
  }
  return robots;
}

void update_robots_in_view(RobotsInView& robots, const physics::World& world) {
  for (std::size_t r = 0; r < robots.kinematics.size(); ++r) robots.kinematics[r].update(world.robot_state(r).q_rad);
}

grasp::GraspInput control_input(const EpisodeModel& model, std::size_t controlled, const physics::World& world,
                                const std::optional<grasp::TrackedCuboid>& cuboid, const RobotsInView& robots,
                                const std::vector<grasp::Cuboid>& obstacles,
                                const std::vector<ControlledRobotState>& states, double t_s) {
  const ControlledRobotModel& c = model.controlled[controlled];
  const physics::RobotState measured = world.robot_state(c.robot);
  grasp::GraspInput input;
  input.t_s = t_s;
  input.q = measured.q_rad;
  input.gripper_width_m = measured.gripper_width_m;
  input.object = cuboid;
  input.environment.table = model.table;
  input.environment.obstacles = obstacles;
  for (std::size_t r = 0; r < robots.kinematics.size(); ++r) {
    if (r != c.robot) input.environment.robots.push_back({&robots.collision[r], &robots.kinematics[r]});
  }
  // Hand-over: the partners' latest messages (what they would tell each other over the network).
  if (c.giver) input.giver = states[*c.giver].message;
  if (c.taker) input.taker = states[*c.taker].message;
  return input;
}

void observe(ControlledRobotState& robot, const grasp::GraspInput& input, double dt_s) {
  const auto start = std::chrono::steady_clock::now();
  // From the measured joint angles q_t, as in the paper.
  if (const std::optional<grasp::TrackedCuboid> wanted = robot.controller.sense(input, dt_s)) {
    robot.observer.update(input.q, *wanted, input.environment);
  }
  robot.observe_ms = ms_since(start);
  robot.control_ms = robot.observe_ms;
}

}  // namespace thorgrasp::app
