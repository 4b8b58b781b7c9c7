#include "app/episode_video.hpp"
#include "app/metrics.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>

namespace thorgrasp::app {

namespace {
using Clock = std::chrono::steady_clock;

// The video panel: the tracking view beside the overview scaled to the same height (even sizes for H.264).
cv::Size panel_size(const perception::CameraIntrinsics& tracking, const perception::CameraIntrinsics& overview) {
  const int overview_width = 2 * static_cast<int>(std::lround(0.5 * overview.width * tracking.height / overview.height));
  return {tracking.width + overview_width, tracking.height};
}

}  // namespace

perception::CameraModel scaled_to(perception::CameraModel camera, cv::Size size) {
  perception::CameraIntrinsics& K = camera.K;
  const double sx = static_cast<double>(size.width) / K.width;
  const double sy = static_cast<double>(size.height) / K.height;
  K.fx *= sx;
  K.fy *= sy;
  K.cx = (K.cx + 0.5) * sx - 0.5;
  K.cy = (K.cy + 0.5) * sy - 0.5;
  K.width = size.width;
  K.height = size.height;
  return camera;
}

EpisodeVideo::EpisodeVideo(const std::filesystem::path& file, const EpisodeModel& model)
    : file_(file),
      writer_(file, model.tracking().rate_hz, panel_size(model.tracking().model.K, model.overview.K)),
      tracking_camera_(model.tracking().model),
      overview_camera_(scaled_to(model.overview, {writer_.size().width - model.tracking().model.K.width,
                                                  model.tracking().model.K.height})) {}

EpisodeVideo::~EpisodeVideo() {
  try {
    finish();
  } catch (...) {
    // the caller did not ask; the file stays as far as it was written
  }
}

void EpisodeVideo::on_reset(const Episode& episode) {
  if (worker_.joinable()) return;
  // The worker's renderer and view are built before this returns: the world is read only then.
  worker_ = std::thread([this, &world = episode.world()] { work(world); });
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return ready_ || error_; });
  if (error_) {
    lock.unlock();
    finish();  // rethrows
  }
}

FrameOverlay gather_overlay(const Episode& episode, const SensedFrame& frame) {
  const EpisodeModel& m = episode.model();
  const physics::World& world = episode.world();
  FrameOverlay overlay;

  // The HUD: time, active perturbations, each controller's phase, the tracker.
  const std::vector<std::string> active = world.active_events();
  overlay.hud.time_s = frame.camera.t_s;
  overlay.hud.lines.push_back(active.empty() ? "no perturbation" : "perturbation: " + active.front());
  for (std::size_t i = 1; i < active.size(); ++i) overlay.hud.lines.push_back("              " + active[i]);
  if (m.controlled.empty()) overlay.hud.lines.push_back("controller: scripted joint targets");

  // The grasp candidates while approaching (the followed one highlighted).
  for (std::size_t i = 0; i < episode.robots().size(); ++i) {
    const ControlledRobotState& c = episode.robots()[i];
    const bool approaching = c.last.phase == grasp::GraspPhase::Approach || c.last.phase == grasp::GraspPhase::PreGrasp;
    if (approaching) {
      FrameOverlay::Candidates& shown = overlay.candidates.emplace_back();
      for (const grasp::GraspCandidate& candidate : c.observer.candidates()) shown.markers.push_back({candidate.T_world_tcp, candidate.usable()});
      shown.chosen = c.controller.chosen().value_or(-1);
      // The TCP along T, each joint-space segment in 8 steps.
      const std::vector<Eigen::VectorXd>& T = c.controller.approach_path();
      grasp::Kinematics kin(m.robots[m.controlled[i].robot], m.scene.robots[m.controlled[i].robot].T_world_base);
      for (std::size_t k = 0; k + 1 < T.size(); ++k) {
        for (int j = 0; j < 8; ++j) {
          kin.update(T[k] + (j / 8.0) * (T[k + 1] - T[k]));
          shown.path_world.push_back(kin.tcp_pose().translation());
        }
      }
      if (!T.empty()) {
        kin.update(T.back());
        shown.path_world.push_back(kin.tcp_pose().translation());
      }
    }
    char text[160];
    std::snprintf(text, sizeof text, "%s: %s%s  retries %d  backsteps %d", m.scene.robots[m.controlled[i].robot].name.c_str(),
                  grasp::phase_name(c.last.phase), c.last.backstep ? (" BACKSTEP: " + c.last.blocking).c_str() : "",
                  c.controller.retries(), c.controller.backsteps());
    overlay.hud.lines.push_back(text);
  }

  // The obstacles as the robots believe them.
  if (const std::optional<ObstacleState>& obstacles = episode.obstacles()) {
    for (const perception::Obstacle& o : obstacles->map.obstacles()) overlay.obstacles.push_back(o.box);
    if (!obstacles->map.obstacles().empty()) {
      overlay.hud.lines.push_back("obstacles: " + std::to_string(obstacles->map.obstacles().size()));
    }
  }

  // The tracker's box, mask and estimated axes over the true ones.
  if (frame.track) {
    const perception::TrackResult& tracked = frame.track->result;
    overlay.track = FrameOverlay::Track{tracked, tracked.T_world_object * episode.tracker().detection->T_detected_true,
                                        world.object_pose(m.target)};
    overlay.track->result.mask = tracked.mask.clone();
    char text[128];
    std::snprintf(text, sizeof text, "%s: %s  score %.2f  rmse %.1f mm", episode.tracker().tracker->name().c_str(),
                  tracked.lost ? "LOST" : "tracking", tracked.score_2d, 1e3 * tracked.fitness_rmse_m);
    overlay.hud.lines.push_back(text);
  }
  return overlay;
}

void draw_overlay(cv::Mat& bgr, const perception::CameraModel& camera, const FrameOverlay& overlay, bool tracking_camera) {
  for (const perception::OrientedBox& box : overlay.obstacles) draw_wire_box(bgr, camera, box.T_world_box, box.size_m);
  for (const FrameOverlay::Candidates& c : overlay.candidates) {
    draw_path(bgr, camera, c.path_world);
    draw_candidates(bgr, camera, c.markers, c.chosen, 0.04);
  }
  if (tracking_camera && overlay.track) {
    draw_tracking(bgr, overlay.track->result, camera, overlay.track->T_world_estimate, overlay.track->T_world_true, 0.06);
  }
}

void EpisodeVideo::on_frame(const Episode& episode, const SensedFrame& frame) {
  const auto start = Clock::now();
  Job job;
  job.world = physics::snapshot(episode.world());
  job.tracking_view = frame.camera.render.frame.rgb.clone();
  job.overlay = gather_overlay(episode, frame);

  // Hand over; wait while the worker is kQueueCapacity frames behind.
  bool failed = false;
  {
    std::unique_lock lock(mutex_);
    changed_.wait(lock, [&] { return queue_.size() < kQueueCapacity || error_ || closing_; });
    failed = error_ != nullptr;
    if (!failed && !closing_) queue_.push_back(std::move(job));
  }
  changed_.notify_all();
  handover_times_.add("video_handover", ms_since(start));
  if (failed) finish();  // rethrows the worker's error
}

void EpisodeVideo::finish() {
  {
    std::lock_guard lock(mutex_);
    closing_ = true;
  }
  changed_.notify_all();
  if (worker_.joinable()) worker_.join();
  if (!finished_) writer_.close();
  finished_ = true;
  if (error_) {
    const std::exception_ptr error = error_;
    error_ = nullptr;
    std::rethrow_exception(error);
  }
}

void EpisodeVideo::work(const physics::World& world) {
  // Own EGL context and meshes, current on this thread only.
  std::optional<physics::Renderer> renderer;
  std::optional<physics::WorldView> view;
  try {
    renderer.emplace();
    view.emplace(*renderer, world);
  } catch (...) {
    std::lock_guard lock(mutex_);
    error_ = std::current_exception();
    changed_.notify_all();
    return;
  }
  {
    std::lock_guard lock(mutex_);
    ready_ = true;
  }
  changed_.notify_all();

  // Frame by frame in order, until finish() and the queue is empty.
  for (;;) {
    Job job;
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [&] { return !queue_.empty() || closing_; });
      if (queue_.empty()) break;
      job = std::move(queue_.front());
      queue_.pop_front();
    }
    changed_.notify_all();
    try {
      draw(*view, job);
    } catch (...) {
      std::lock_guard lock(mutex_);
      error_ = std::current_exception();
      queue_.clear();
      changed_.notify_all();
      return;
    }
  }
}

void EpisodeVideo::draw(physics::WorldView& view, Job& job) {
  const auto start = Clock::now();
  cv::Mat overview_view = view.render_clean(overview_camera_, job.world, physics::RenderImages::Colour).frame.rgb;
  worker_times_.add("overview_render", ms_since(start));

  const auto drawing = Clock::now();
  draw_overlay(job.tracking_view, tracking_camera_, job.overlay, true);
  draw_overlay(overview_view, overview_camera_, job.overlay, false);
  writer_.write(compose_panel(job.tracking_view, overview_view, job.overlay.hud, writer_.size()));
  worker_times_.add("video_encode", ms_since(drawing));
}

nlohmann::json EpisodeVideo::summary() const {
  return {{"file", file_.string()}, {"codec", writer_.codec()}, {"frames", writer_.frames()}};
}

nlohmann::json EpisodeVideo::stage_times() const {
  nlohmann::json out = worker_times_.to_json();
  out.update(handover_times_.to_json());
  return out;
}

}  // namespace thorgrasp::app
