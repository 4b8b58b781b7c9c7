#include "app/episode_video.hpp"

#include <cmath>
#include <cstdio>

namespace thorgrasp::app {

namespace {
// The video panel: the tracking view beside the overview scaled to the same height (even sizes for H.264).
cv::Size panel_size(const perception::CameraIntrinsics& tracking, const perception::CameraIntrinsics& overview) {
  const int overview_width = 2 * static_cast<int>(std::lround(0.5 * overview.width * tracking.height / overview.height));
  return {tracking.width + overview_width, tracking.height};
}
}  // namespace

EpisodeVideo::EpisodeVideo(const std::filesystem::path& file, const EpisodeModel& model)
    : file_(file), writer_(file, model.tracking().rate_hz, panel_size(model.tracking().model.K, model.overview.K)) {}

void EpisodeVideo::on_frame(const Episode& episode, const SensedFrame& frame) {
  const EpisodeModel& m = episode.model();
  const physics::World& world = episode.world();
  const perception::CameraModel& tracking = m.tracking().model;
  const physics::RenderOutput overview_out = episode.view().render_clean(m.overview, world);

  // The HUD: time, active perturbations, each controller's phase, the tracker.
  const std::vector<std::string> active = world.active_events();
  Hud hud{frame.camera.t_s, {}};
  hud.lines.push_back(active.empty() ? "no perturbation" : "perturbation: " + active.front());
  for (std::size_t i = 1; i < active.size(); ++i) hud.lines.push_back("              " + active[i]);
  if (m.controlled.empty()) hud.lines.push_back("controller: scripted joint targets");
  cv::Mat tracking_view = frame.camera.render.frame.rgb.clone();
  cv::Mat overview_view = overview_out.frame.rgb.clone();

  // The grasp candidates while approaching (the followed one highlighted).
  for (std::size_t i = 0; i < episode.robots().size(); ++i) {
    const ControlledRobotState& c = episode.robots()[i];
    std::vector<CandidateMarker> markers;
    for (const grasp::GraspCandidate& candidate : c.observer.candidates()) markers.push_back({candidate.T_world_tcp, candidate.usable()});
    const bool approaching = c.last.phase == grasp::GraspPhase::Approach || c.last.phase == grasp::GraspPhase::PreGrasp;
    if (approaching) {
      const int chosen = c.controller.chosen().value_or(-1);
      draw_candidates(tracking_view, tracking, markers, chosen, 0.04);
      draw_candidates(overview_view, m.overview, markers, chosen, 0.04);
    }
    char text[160];
    std::snprintf(text, sizeof text, "%s: %s%s  retries %d  backsteps %d", m.scene.robots[m.controlled[i].robot].name.c_str(),
                  grasp::phase_name(c.last.phase), c.last.backstep ? (" BACKSTEP: " + c.last.blocking).c_str() : "",
                  c.controller.retries(), c.controller.backsteps());
    hud.lines.push_back(text);
  }

  // The tracker's box, mask and estimated axes over the true ones.
  if (frame.track) {
    const perception::TrackResult& tracked = frame.track->result;
    draw_tracking(tracking_view, tracked, tracking, tracked.T_world_object * episode.tracker().detection->T_detected_true,
                  world.object_pose(m.target), 0.06);
    char text[128];
    std::snprintf(text, sizeof text, "%s: %s  score %.2f  rmse %.1f mm", episode.tracker().tracker->name().c_str(),
                  tracked.lost ? "LOST" : "tracking", tracked.score_2d, 1e3 * tracked.fitness_rmse_m);
    hud.lines.push_back(text);
  }
  writer_.write(compose_panel(tracking_view, overview_view, hud, writer_.size()));
}

nlohmann::json EpisodeVideo::summary() const {
  return {{"file", file_.string()}, {"codec", writer_.codec()}, {"frames", writer_.frames()}};
}

}  // namespace thorgrasp::app
