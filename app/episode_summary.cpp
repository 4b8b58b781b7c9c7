#include "app/episode_summary.hpp"

#include <opencv2/core.hpp>

#include "app/metrics.hpp"
#include "app/output.hpp"

namespace thorgrasp::app {

namespace {

using nlohmann::json;

const char* status_name(physics::EventState::Status s) {
  switch (s) {
    case physics::EventState::Status::Waiting: return "waiting";
    case physics::EventState::Status::Active: return "active";
    case physics::EventState::Status::Done: return "done";
  }
  return "?";
}

json failure_json(grasp::GraspFailure failure) {
  return failure == grasp::GraspFailure::None ? json(nullptr) : json(grasp::failure_name(failure));
}

json optional_json(const std::optional<double>& value) { return value ? json(*value) : json(nullptr); }

// The obstacle camera's first frame against the truth: an object is found once when exactly one
// detection holds its centre and that detection holds no other object's; a detection holding none
// is extra (a part split off, or something that is no object).
json score_first_detections(const std::vector<perception::OrientedBox>& detections,
                            const std::vector<Eigen::Isometry3d>& T_objects, const Scene& scene) {
  int once = 0, merged = 0, missed = 0, extra = 0;
  std::vector<int> held(detections.size(), 0);
  for (std::size_t d = 0; d < detections.size(); ++d) {
    for (const Eigen::Isometry3d& T : T_objects) held[d] += detections[d].contains(T.translation()) ? 1 : 0;
    extra += held[d] == 0 ? 1 : 0;
  }
  for (const Eigen::Isometry3d& T : T_objects) {
    int holding = 0;
    bool alone = false;
    for (std::size_t d = 0; d < detections.size(); ++d) {
      if (!detections[d].contains(T.translation())) continue;
      ++holding;
      alone = held[d] == 1;
    }
    if (holding == 0) ++missed;
    else if (holding == 1 && alone) ++once;
    else ++merged;
  }
  return {{"objects", scene.objects.size()}, {"detections", detections.size()}, {"found_once", once},
          {"merged", merged}, {"missed", missed}, {"extra", extra},
          {"all_found_once", once == static_cast<int>(scene.objects.size()) && extra == 0}};
}

}  // namespace

double TargetVisibility::fraction(const CameraFrame& frame) {
  const double visible_px = cv::countNonZero(frame.render.segmentation == physics::segment::object(target_));
  if (frame.index == 0) reference_px_ = std::max(1.0, visible_px);
  return visible_px / reference_px_;
}

void EpisodeMetrics::on_reset(const Episode& episode) {
  *this = EpisodeMetrics();
  visibility_ = TargetVisibility(episode.model().target);
  z_at_close_ = episode.model().scene.objects.empty() ? 0.0
                                                      : episode.model().scene.objects[episode.model().target].T_world_object.translation().z();
  collateral_.reset(episode.world(), episode.model().target);
  if (episode.obstacles()) {
    obstacle_frames_ = episode.obstacles()->frames;
    if (obstacle_frames_ > 0) stages_.add("obstacles", episode.obstacles()->ms);
  }
}

void EpisodeMetrics::on_frame(const Episode& episode, const SensedFrame& frame) {
  render_ms_.push_back(frame.camera.render_ms);
  stages_.add("camera_render", frame.camera.render_ms - frame.camera.noise_ms);
  stages_.add("camera_noise", frame.camera.noise_ms);
  min_visible_fraction_ = std::min(min_visible_fraction_, visibility_.fraction(frame.camera));
  // Tracking errors against ground truth, after the detection's fixed offset from the true frame.
  if (frame.track && frame.camera.index > 0) {
    const EpisodeModel& m = episode.model();
    tracker_ms_.push_back(frame.track->ms);
    const perception::TrackResult& r = frame.track->result;
    stages_.add("tracker_2d", r.ms_2d);
    stages_.add("registration", r.ms_registration);
    stages_.add("tracker_mask_cloud", std::max(0.0, r.ms_total - r.ms_2d - r.ms_registration - r.ms_depth_wait));
    stages_.add("tracker_self_filter", frame.track->self_filter_ms);
    stages_.add("tracker_depth_wait", r.ms_depth_wait);
    const PoseError e = pose_error(frame.track->result.T_world_object * episode.tracker().detection->T_detected_true,
                                   episode.world().object_pose(m.target), m.scene.objects[m.target].symmetry);
    position_errors_.push_back(e.position_m);
    rotation_errors_.push_back(e.rotation_rad);
    lost_frames_ += frame.track->result.lost ? 1 : 0;
  }
}

void EpisodeMetrics::on_control(const Episode& episode, const TickOutput& tick) {
  const EpisodeModel& m = episode.model();
  for (std::size_t i = 0; i < tick.control.size(); ++i) {
    const ControlledRobotState& robot = episode.robots()[i];
    control_ms_.push_back(robot.control_ms);
    stages_.add("observer", robot.observe_ms);
    stages_.add("controller", robot.control_ms - robot.observe_ms);
    if (i == m.main && tick.control[i].phase == grasp::GraspPhase::Close) {
      z_at_close_ = episode.world().object_pose(m.target).translation().z();
    }
  }
}

void EpisodeMetrics::on_tick(const Episode& episode, const TickOutput& tick) {
  physics_us_.insert(physics_us_.end(), tick.physics_us.begin(), tick.physics_us.end());
  for (const double us : tick.physics_us) stages_.add("physics_step", 1e-3 * us);
  if (!episode.model().scene.robots.empty()) collateral_.update(episode.world());
  if (episode.obstacles() && episode.obstacles()->frames > obstacle_frames_) {
    obstacle_frames_ = episode.obstacles()->frames;
    stages_.add("obstacles", episode.obstacles()->ms);
  }
}

json EpisodeMetrics::summary(const Episode& episode, double wall_s) const {
  const EpisodeModel& m = episode.model();
  const Scene& scene = m.scene;
  const physics::World& world = episode.world();
  json summary = {{"scene", scene.file.string()},
                  {"scene_name", scene.name},
                  {"seed", episode.seed()},
                  {"sim_time_s", world.time_s()},
                  {"wall_time_s", wall_s},
                  {"real_time_factor", world.time_s() / wall_s},
                  {"physics_steps", m.total_steps},
                  {"physics_dt_s", m.dt_s},
                  {"camera_frames", episode.frames()},
                  {"camera_rate_hz", m.tracking().rate_hz},
                  {"render_ms_per_frame_median", stats(render_ms_).median},
                  {"physics_us_per_step_median", stats(physics_us_).median},
                  {"renderer", episode.renderer()},
                  {"stages_ms", stages_.to_json()}};
  // What the scene's random ranges drew for this episode (randomized runs only).
  if (!scene.sampled.empty()) {
    json& drawn = summary["random"] = json::object();
    for (const auto& [pointer, values] : scene.sampled) drawn[pointer] = values.size() == 1 ? json(values.front()) : json(values);
  }
  summary["events"] = json::array();
  for (const physics::EventState& e : world.events()) {
    summary["events"].push_back({{"name", e.name},
                                 {"type", e.type},
                                 {"status", status_name(e.status)},
                                 {"start_s", e.start_s < 0 ? json(nullptr) : json(e.start_s)},
                                 {"end_s", e.end_s < 0 ? json(nullptr) : json(e.end_s)}});
  }
  summary["objects"] = json::array();
  for (std::size_t o = 0; o < scene.objects.size(); ++o) {
    const Eigen::Isometry3d T_end = world.object_pose(o);
    const Eigen::Isometry3d& T_start = scene.objects[o].T_world_object;
    summary["objects"].push_back({{"name", scene.objects[o].name},
                                  {"final_pose", pose_json(T_end)},
                                  {"displacement_m", (T_end.translation() - T_start.translation()).norm()}});
  }
  if (const perception::ObjectTracker* tracker = episode.tracker().tracker.get()) {
    const Stats ms = stats(tracker_ms_);
    summary["tracking"] = {{"tracker", tracker->name()},
                           {"object", scene.objects[m.target].name},
                           {"detection_error", episode.tracker().detection->error},
                           {"position_error_m", to_json(stats(position_errors_))},
                           {"rotation_error_rad", to_json(stats(rotation_errors_))},
                           {"lost_frames", lost_frames_},
                           {"reacquisitions", episode.tracker().reacquisitions},
                           {"min_visible_fraction", min_visible_fraction_},
                           {"ms_per_frame", {{"median", ms.median}, {"p95", ms.p95}}}};
  }
  // What the robots moved or tipped over besides the target (ground truth), and the obstacle map
  // as it stood at the end.
  const std::vector<std::string> knocked = collateral_.knocked_over_names(world);
  if (!scene.robots.empty()) {
    summary["collateral"] = collateral_.collateral_json(world);
    summary["knocked_over"] = knocked;
  }
  if (episode.obstacles()) {
    summary["detection"] = score_first_detections(episode.obstacles()->first_detections, collateral_.start_poses(), scene);
    summary["obstacles"] = obstacles_json(episode.obstacles()->map);
  }
  if (m.controlled.empty()) return summary;

  // The grasp: success from ground truth (the target held and lifted, or carried to its goal),
  // the rest from the controllers.
  const std::vector<ControlledRobotState>& robots = episode.robots();
  const grasp::GraspController& g = robots[m.main].controller;
  const std::size_t main_robot = m.controlled[m.main].robot;
  const auto held = world.held_object(main_robot);
  const double lift_m = world.object_pose(m.target).translation().z() - z_at_close_;
  const std::vector<Eigen::Isometry3d>& goals = scene.tasks[main_robot].grasp->carry_to;
  const double goal_error_m = goals.empty() ? 0.0 : (world.object_pose(m.target).translation() - goals.back().translation()).norm();
  const bool placed = goals.empty() ? lift_m >= scene.success.lift_m : goal_error_m <= scene.success.goal_tolerance_m;
  const bool success = held && *held == m.target && placed && g.phase() == grasp::GraspPhase::Hold;
  grasp::GraspFailure failure = grasp::GraspFailure::None;
  if (!success) {
    // The reason of the robot that failed: the main one, else a partner that failed first (a
    // hand-over giver that never picked the object up); a robot still waiting at the end for its
    // lost object failed `tracking_lost`.
    grasp::GraspFailure partner_failure = grasp::GraspFailure::None;
    for (const ControlledRobotState& r : robots) {
      if (partner_failure == grasp::GraspFailure::None) partner_failure = r.controller.standing_failure();
    }
    if (g.standing_failure() != grasp::GraspFailure::None) {
      failure = g.standing_failure();
    } else if (partner_failure != grasp::GraspFailure::None) {
      failure = partner_failure;
    } else if (g.phase() == grasp::GraspPhase::Hold) {
      // Held to the end: short of the lift or off the goal; else the object left the hand.
      failure = held && *held == m.target ? grasp::GraspFailure::OffGoal : grasp::GraspFailure::Dropped;
    } else {
      failure = grasp::GraspFailure::Timeout;
    }
  }
  // An object the robot knocked over fails the episode whatever became of the grasp.
  const bool knocked_over = !knocked.empty();
  summary["success"] = success && !knocked_over;
  summary["time_to_grasp_s"] = success && !knocked_over ? optional_json(g.time_lifted_s()) : json(nullptr);
  summary["retries"] = g.retries();
  summary["backsteps"] = g.backsteps();
  summary["detours"] = g.detours();
  summary["failure"] = knocked_over ? json("knocked_over") : success ? json(nullptr) : json(grasp::failure_name(failure));
  summary["target_lift_m"] = lift_m;
  if (!goals.empty()) summary["goal_error_m"] = goal_error_m;
  summary["control_ms_per_tick"] = to_json(stats(control_ms_));
  // Carry segments are planned beside the control loop (not part of a tick): their wall time.
  std::vector<double> carry_plan_ms;
  for (const ControlledRobotState& r : robots) {
    carry_plan_ms.insert(carry_plan_ms.end(), r.controller.carry_plan_ms().begin(), r.controller.carry_plan_ms().end());
  }
  if (!carry_plan_ms.empty()) summary["carry_plan_ms"] = to_json(stats(carry_plan_ms));
  summary["control_rate_hz"] = 1.0 / m.control_dt_s;
  summary["robots"] = json::array();
  for (std::size_t i = 0; i < robots.size(); ++i) {
    const grasp::GraspController& c = robots[i].controller;
    summary["robots"].push_back({{"name", scene.robots[m.controlled[i].robot].name},
                                 {"phase", grasp::phase_name(c.phase())},
                                 {"time_to_grasp_s", optional_json(c.time_lifted_s())},
                                 {"failure", failure_json(c.standing_failure())},
                                 {"retries", c.retries()},
                                 {"backsteps", c.backsteps()},
                                 {"detours", c.detours()},
                                 {"carried_closes", c.carried_closes()},
                                 {"last_retry_reason", grasp::failure_name(c.last_retry_reason())}});
  }
  return summary;
}

}  // namespace thorgrasp::app
