// The physics stage: one Bullet step with the perturbation actors and the motors.
#include <chrono>

#include "app/stages.hpp"

namespace thorgrasp::app {

double step_physics(physics::World& world) {
  const auto start = std::chrono::steady_clock::now();
  world.step();
  return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace thorgrasp::app
