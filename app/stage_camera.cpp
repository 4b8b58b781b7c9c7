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
  current_ = {};
  rng_.seed(seed);
}

namespace {
physics::NoiseFields draw_fields(const physics::NoiseModel& noise, cv::Size size, std::uint64_t seed) {
  return physics::draw_noise_fields(noise, seed, size, size, 3);
}
cv::Size image_size(const physics::CameraSpec& camera) { return {camera.model.K.width, camera.model.K.height}; }
}  // namespace

void CameraNoise::apply(const physics::CameraSpec& camera, perception::RgbdFrame& frame) {
  if (!camera.noise.enabled) return;
  begin(camera);
  physics::apply_noise(camera.noise, frame, current_, rng_);
  finish(camera);
}

void CameraNoise::begin(const physics::CameraSpec& camera) {
  // This frame's fields (drawn ahead, or now, from the stream's next draw); the dropout then draws
  // from the stream, and the draw after it seeds the next frame's fields, as the next call would
  // draw it first.
  if (!camera.noise.enabled) return;
  current_ = next_.valid() ? next_.get() : draw_fields(camera.noise, image_size(camera), rng_());
}

void CameraNoise::apply_depth(const physics::CameraSpec& camera, cv::Mat& depth_m) {
  if (camera.noise.enabled) physics::apply_depth_noise(camera.noise, depth_m, current_, rng_);
}

void CameraNoise::apply_colour(const physics::CameraSpec& camera, cv::Mat& rgb) const {
  if (camera.noise.enabled) physics::apply_colour_noise(camera.noise, rgb, current_);
}

void CameraNoise::finish(const physics::CameraSpec& camera, Worker* worker) {
  // this frame's fields stay until the next begin(): the colour half may still be reading them
  if (!camera.noise.enabled) return;
  const std::uint64_t seed = rng_();
  if (worker != nullptr) {
    next_ = worker->run([noise = camera.noise, size = image_size(camera), seed] {
      return draw_fields(noise, size, seed);
    });
  } else {
    next_ = std::async(std::launch::async, draw_fields, camera.noise, image_size(camera), seed);
  }
}

CameraFrame render_camera(const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
                          std::uint64_t index) {
  const auto start = std::chrono::steady_clock::now();
  CameraFrame frame;
  frame.index = index;
  frame.t_s = world.time_s();
  frame.render = view.render_clean(model.tracking().model, world);
  frame.render_ms = ms_since(start);
  return frame;
}

}  // namespace thorgrasp::app
