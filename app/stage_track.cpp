// The track stage: THOR + G-ICP (or the baseline) follows the target into each camera frame.
#include <chrono>

#include "app/metrics.hpp"
#include "app/stages.hpp"
#include "perception/detection.hpp"
#include "perception/particle_tracker.hpp"
#include "perception/thor_gicp_tracker.hpp"

namespace thorgrasp::app {

std::unique_ptr<perception::ObjectTracker> make_tracker(TrackerKind kind, const perception::TrackerConfig& config) {
  switch (kind) {
    case TrackerKind::None: return nullptr;
    case TrackerKind::ThorGicp: return std::make_unique<perception::ThorGicpTracker>(config.thor_gicp);
    case TrackerKind::ThorGicpPcl: {
      perception::ThorGicpConfig thor_gicp = config.thor_gicp;
      thor_gicp.registration_backend = perception::RegistrationBackend::Pcl;
      return std::make_unique<perception::ThorGicpTracker>(thor_gicp);
    }
    case TrackerKind::Particle: return perception::make_particle_tracker(config.particle);
  }
  return nullptr;
}

TrackOutput track(TrackerState& state, const CameraFrame& frame, const std::optional<perception::Pose>& guess) {
  TrackOutput out;
  if (frame.index == 0) {
    // The first frame: the tracker takes the detected box as its template.
    state.tracker->initialize(frame.render.frame, state.detection->object);
    out.result.T_world_object = state.detection->object.T_world_box;
  } else {
    const auto start = std::chrono::steady_clock::now();
    out.guess = guess;
    out.result = state.tracker->track(frame.render.frame, guess);
    out.ms = ms_since(start);
  }
  // What the controllers see: the tracked cuboid with the detected size, nothing while lost.
  if (!out.result.lost) out.cuboid = grasp::TrackedCuboid{out.result.T_world_object, state.detection->object.size_m};
  return out;
}

void redetect(TrackerState& state, const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
              const CameraFrame& frame, TrackOutput& out) {
  const perception::DetectionConfig& config = model.scene.tracker.detection;
  const physics::CameraSpec* camera = model.scene.camera_with_role(physics::CameraSpec::Role::Detection);
  if (!out.result.lost || !camera || config.redetect_interval_s <= 0.0 || frame.t_s < state.next_redetect_s) return;
  state.next_redetect_s = frame.t_s + config.redetect_interval_s;
  const physics::RenderOutput top = view.render(*camera, world, state.redetect_rng);
  const std::vector<perception::DetectedObject> detected = perception::detect_objects(top.frame, config);
  const Eigen::Vector3d& size_m = state.detection->object.size_m;
  const std::optional<std::size_t> match = perception::match_detection(
      detected, size_m, out.result.T_world_object.translation(), config.match_size_tolerance, config.match_size_floor_m);
  if (!match) return;
  const std::optional<perception::Pose> pose = state.tracker->reacquire(frame.render.frame, detected[*match]);
  if (!pose) return;
  out.result.T_world_object = *pose;
  out.result.lost = false;
  out.cuboid = grasp::TrackedCuboid{*pose, size_m};
  ++state.reacquisitions;
}

}  // namespace thorgrasp::app
