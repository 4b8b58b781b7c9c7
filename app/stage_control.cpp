// The control stage: backstepping towards the best candidate and the grasp phases of each controlled robot.
#include <chrono>

#include "app/metrics.hpp"
#include "app/stages.hpp"

namespace thorgrasp::app {

const grasp::GraspOutput& control(ControlledRobotState& robot, const grasp::GraspInput& input, double dt_s) {
  const auto start = std::chrono::steady_clock::now();
  robot.last = robot.controller.act(input, robot.observer, dt_s);
  // A candidate whose way collides is given up: the observer starts it anew where the arm is.
  if (robot.last.given_up) robot.observer.reseed(robot.last.given_up->candidate, robot.last.given_up->q);
  robot.message = robot.controller.message();
  robot.control_ms += ms_since(start);
  return robot.last;
}

}  // namespace thorgrasp::app
