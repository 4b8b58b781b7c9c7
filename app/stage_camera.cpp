// The camera stage: the tracking camera's RGB-D frame at its rate.
#include <chrono>

#include "app/metrics.hpp"
#include "app/stages.hpp"
#include "physics/camera_noise.hpp"

namespace thorgrasp::app {

bool camera_due(const EpisodeModel& model, double t_s, std::uint64_t next_frame) {
  return t_s + 1e-9 >= static_cast<double>(next_frame) * model.frame_period_s;
}

CameraFrame render_camera(const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
                          std::mt19937_64& rng, std::uint64_t index) {
  using Clock = std::chrono::steady_clock;
  const physics::CameraSpec& camera = model.tracking();
  CameraFrame frame;
  frame.index = index;
  frame.t_s = world.time_s();
  const auto start = Clock::now();
  frame.render = view.render_clean(camera.model, world);
  const auto rendered = Clock::now();
  physics::apply_noise(camera.noise, frame.render.frame, rng);
  frame.noise_ms = ms_since(rendered);
  frame.render_ms = ms_since(start);
  return frame;
}

}  // namespace thorgrasp::app
