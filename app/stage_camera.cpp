// The camera stage: the tracking camera's RGB-D frame at its rate.
#include <chrono>

#include "app/metrics.hpp"
#include "app/stages.hpp"
#include "physics/camera_noise.hpp"

namespace thorgrasp::app {

bool camera_due(const EpisodeModel& model, double t_s, std::uint64_t next_frame) {
  return t_s + 1e-9 >= static_cast<double>(next_frame) * model.frame_period_s;
}

void CameraNoise::reset(std::uint64_t seed) {
  if (next_.valid()) next_.wait();
  next_ = {};
  rng_.seed(seed);
}

void CameraNoise::apply(const physics::CameraSpec& camera, perception::RgbdFrame& frame) {
  if (!camera.noise.enabled) return;
  // This frame's fields (drawn ahead, or now, from the stream's next draw), the dropout from the
  // stream; then the next draw seeds the next frame's fields, as the next call would draw it first.
  const cv::Size size(camera.model.K.width, camera.model.K.height);
  const auto draw = [noise = camera.noise, size](std::uint64_t seed) {
    return physics::draw_noise_fields(noise, seed, size, size, 3);
  };
  const physics::NoiseFields fields = next_.valid() ? next_.get() : draw(rng_());
  physics::apply_noise(camera.noise, frame, fields, rng_);
  next_ = std::async(std::launch::async, draw, rng_());
}

CameraFrame render_camera(const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
                          CameraNoise& noise, std::uint64_t index) {
  using Clock = std::chrono::steady_clock;
  const physics::CameraSpec& camera = model.tracking();
  CameraFrame frame;
  frame.index = index;
  frame.t_s = world.time_s();
  const auto start = Clock::now();
  frame.render = view.render_clean(camera.model, world);
  const auto rendered = Clock::now();
  noise.apply(camera, frame.render.frame);
  frame.noise_ms = ms_since(rendered);
  frame.render_ms = ms_since(start);
  return frame;
}

}  // namespace thorgrasp::app
