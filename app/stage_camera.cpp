// The camera stage: the tracking camera's RGB-D frame at its rate.
#include <chrono>

#include "app/stages.hpp"

namespace thorgrasp::app {

bool camera_due(const EpisodeModel& model, double t_s, std::uint64_t next_frame) {
  return t_s + 1e-9 >= static_cast<double>(next_frame) * model.frame_period_s;
}

CameraFrame render_camera(const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
                          std::mt19937_64& rng, std::uint64_t index) {
  const auto start = std::chrono::steady_clock::now();
  CameraFrame frame;
  frame.index = index;
  frame.t_s = world.time_s();
  frame.render = view.render(model.tracking(), world, rng);
  frame.render_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return frame;
}

}  // namespace thorgrasp::app
