#include "app/episode.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <stdexcept>

#include "app/metrics.hpp"
#include "app/output.hpp"
#include "app/target_detection.hpp"
#include "app/track_eval.hpp"
#include "app/video.hpp"
#include "grasp/grasp_controller.hpp"
#include "physics/renderer.hpp"
#include "physics/world.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

double seconds_since(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

json vec_json(const Eigen::VectorXd& v) { return std::vector<double>(v.data(), v.data() + v.size()); }

json pose_json(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  return {{"position", vec_json(T.translation())}, {"quat_wxyz", {q.w(), q.x(), q.y(), q.z()}}};
}

// Joint targets of a robot's script at time t: linear between keyframes, from home before the first.
physics::RobotCommand scripted_command(const physics::RobotSpec& spec, double t) {
  physics::RobotCommand cmd;
  cmd.q_target_rad = Eigen::Map<const Eigen::VectorXd>(spec.q_home_rad.data(), static_cast<Eigen::Index>(spec.q_home_rad.size()));
  cmd.gripper_width_m = spec.gripper_width_home_m;
  double t0 = 0.0;
  Eigen::VectorXd q0 = cmd.q_target_rad;
  double g0 = cmd.gripper_width_m;
  for (const physics::JointKeyframe& key : spec.script) {
    const Eigen::VectorXd q1 = Eigen::Map<const Eigen::VectorXd>(key.q_rad.data(), static_cast<Eigen::Index>(key.q_rad.size()));
    if (t <= key.t_s) {
      const double s = key.t_s > t0 ? std::clamp((t - t0) / (key.t_s - t0), 0.0, 1.0) : 1.0;
      cmd.q_target_rad = q0 + s * (q1 - q0);
      cmd.gripper_width_m = g0 + s * (key.gripper_width_m - g0);
      return cmd;
    }
    t0 = key.t_s;
    q0 = q1;
    g0 = key.gripper_width_m;
  }
  cmd.q_target_rad = q0;
  cmd.gripper_width_m = g0;
  return cmd;
}

const char* status_name(physics::EventState::Status s) {
  switch (s) {
    case physics::EventState::Status::Waiting: return "waiting";
    case physics::EventState::Status::Active: return "active";
    case physics::EventState::Status::Done: return "done";
  }
  return "?";
}

// The overview camera of the scene, or a default one looking at the table from the front right.
perception::CameraModel overview_camera(const physics::Scene& scene, const perception::CameraModel& tracking) {
  if (const auto* cam = scene.camera_with_role(physics::CameraSpec::Role::Overview)) return cam->model;
  perception::CameraModel model;
  model.K = tracking.K;
  model.T_world_cam = perception::look_at({1.5, -1.1, 0.9}, {0.35, 0.0, 0.2});
  return model;
}

// The video panel: the tracking view beside the overview scaled to the same height (even sizes for H.264).
cv::Size panel_size(const perception::CameraIntrinsics& tracking, const perception::CameraIntrinsics& overview) {
  const int overview_width = 2 * static_cast<int>(std::lround(0.5 * overview.width * tracking.height / overview.height));
  return {tracking.width + overview_width, tracking.height};
}

// The table as the controllers know it (static workspace calibration): a cuboid.
grasp::Cuboid table_cuboid(const physics::TableSpec& table) {
  grasp::Cuboid box;
  box.T_world_box.translation() = Eigen::Vector3d(table.center_xy_m.x(), table.center_xy_m.y(), table.top_z_m - 0.5 * table.size_m.z());
  box.half_extents_m = 0.5 * table.size_m;
  return box;
}

Eigen::VectorXd to_vector(const std::vector<double>& v) {
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()));
}

// One robot driven by the grasp controller, and its last output.
struct ControlledRobot {
  std::size_t robot = 0;
  std::unique_ptr<grasp::GraspController> controller;
  grasp::GraspOutput last;
};

}  // namespace

json run_episode(const physics::Scene& scene, const EpisodeOptions& options) {
  const auto wall_start = Clock::now();
  const double duration_s = options.duration_s.value_or(scene.duration_s);
  const physics::CameraSpec* tracking = scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  if (!tracking) throw std::runtime_error(scene.file.string() + ": the scene has no tracking camera");

  // The world, the renderer and what it draws.
  physics::World world(scene);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world);
  std::mt19937_64 camera_rng(scene.seed * 0x9E3779B97F4A7C15ull + 17);
  const perception::CameraModel overview = overview_camera(scene, tracking->model);

  // Outputs.
  std::optional<VideoWriter> video;
  if (options.video) {
    video.emplace(*options.video, tracking->rate_hz, panel_size(tracking->model.K, overview.K));
  }
  std::ofstream log;
  if (options.log) log = open_output(*options.log, "log");

  // The target: the object of the first grasp task, else the one asked for, else the first object.
  std::size_t target = options.target.value_or(0);
  for (const physics::RobotSpec& robot : scene.robots) {
    if (robot.grasp) {
      target = *scene.find_object(robot.grasp->object);
      break;
    }
  }

  // The grasp controllers of the robots that have a grasp task; every robot's collision model and
  // kinematics, for keeping the others away.
  std::vector<ControlledRobot> controlled;
  std::vector<grasp::CollisionModel> robot_collision;
  std::vector<grasp::Kinematics> robot_kinematics;
  for (std::size_t r = 0; r < world.robot_count(); ++r) {
    robot_collision.emplace_back(world.robot_model(r));
    robot_kinematics.emplace_back(world.robot_model(r), scene.robots[r].T_world_base);
  }
  for (std::size_t r = 0; r < world.robot_count(); ++r) {
    if (!scene.robots[r].grasp) continue;
    const physics::GraspTask& task = *scene.robots[r].grasp;
    grasp::GraspConfig config = scene.grasp;
    config.observer.seed = scene.seed * 0x9E3779B97F4A7C15ull + 101 + r;
    config.observer.grasp_height_fraction = task.height_fraction;
    if (task.min_approach_alignment) config.observer.min_approach_alignment = *task.min_approach_alignment;
    // In a hand-over each robot grasps from its own side, approaching towards the partner's base,
    // so the other half of the object stays free for the partner's hand.
    const std::string& partner_name = !task.give_to.empty() ? task.give_to : task.take_from;
    const physics::RobotSpec* partner = nullptr;
    if (const std::optional<std::size_t> p = partner_name.empty() ? std::nullopt : scene.find_robot(partner_name)) {
      partner = &scene.robots[*p];
    }
    if (partner) {
      Eigen::Vector3d towards = partner->T_world_base.translation() - scene.robots[r].T_world_base.translation();
      towards.z() = 0.0;
      if (towards.norm() > 1e-6) config.observer.approach_direction = towards.normalized();
    }
    controlled.push_back({r, std::make_unique<grasp::GraspController>(world.robot_model(r), scene.robots[r].T_world_base,
                                                                       to_vector(scene.robots[r].q_home_rad), config),
                          {}});
    grasp::GraspPlan plan{task.carry_to, !task.give_to.empty(), !task.take_from.empty(), std::nullopt};
    // A taker knows where its partner will present the object: the end of the partner's carry.
    if (plan.take && partner) {
      const std::vector<Eigen::Isometry3d>& giver_carry = partner->grasp->carry_to;
      if (!giver_carry.empty()) plan.meet_at = giver_carry.back();
    }
    controlled.back().controller->set_plan(std::move(plan));
  }
  // The controller of a robot by name (hand-over partners), and the one whose result counts: the
  // taker of a hand-over, else the first.
  const auto controller_of = [&](const std::string& name) -> grasp::GraspController* {
    for (ControlledRobot& c : controlled) {
      if (scene.robots[c.robot].name == name) return c.controller.get();
    }
    return nullptr;
  };
  std::size_t main_index = 0;
  for (std::size_t i = 0; i < controlled.size(); ++i) {
    if (!scene.robots[controlled[i].robot].grasp->take_from.empty()) main_index = i;
  }
  const grasp::Cuboid table = table_cuboid(scene.table);
  std::vector<double> control_ms;
  double visible_px_start = 1.0, min_visible_fraction = 1.0;
  double z_at_close = scene.objects[target].T_world_object.translation().z();  // where the last grasp closed

  // The tracker of the target, started from the top-down detection.
  std::unique_ptr<perception::ObjectTracker> tracker;
  std::optional<TargetDetection> start;
  if ((options.tracker != "none" || options.on_frame) && !scene.objects.empty()) {
    if (options.tracker != "none") tracker = make_tracker(options.tracker, scene.tracker);
    std::mt19937_64 detection_rng(scene.seed * 0x9E3779B97F4A7C15ull + 29);
    start = detect_target(scene, world, view, target, detection_rng);
  }
  std::vector<double> position_errors, rotation_errors, tracker_ms;
  int lost_frames = 0;
  std::optional<grasp::TrackedCuboid> tracked_cuboid;  // what the controllers see; nullopt while lost

  // The loop: physics at dt; the tracking camera (and everything fed by it) at its rate.
  const double dt = world.dt_s();
  const auto total_steps = static_cast<std::uint64_t>(std::llround(duration_s / dt));
  const double frame_period_s = 1.0 / tracking->rate_hz;
  const auto steps_per_control = static_cast<std::uint64_t>(std::max(1L, std::lround(1.0 / (scene.grasp.control_rate_hz * dt))));
  const double control_dt = static_cast<double>(steps_per_control) * dt;
  std::uint64_t frame = 0;
  std::vector<double> render_ms, physics_us;
  double last_progress_s = 0.0;
  for (std::uint64_t step = 0; step < total_steps; ++step) {
    const double t = world.time_s();

    // Camera frame due: render, (track, observe), log, video.
    if (t + 1e-9 >= static_cast<double>(frame) * frame_period_s) {
      const auto render_start = Clock::now();
      const physics::RenderOutput camera_out = view.render(*tracking, world, camera_rng);
      render_ms.push_back(1e3 * seconds_since(render_start));
      // Ground truth for the summary: the share of the target's first-frame pixels visible now.
      const double visible_px = cv::countNonZero(camera_out.segmentation == physics::segment::object(target));
      if (frame == 0) visible_px_start = std::max(1.0, visible_px);
      min_visible_fraction = std::min(min_visible_fraction, visible_px / visible_px_start);

      // Perception: the tracker follows the target; while a robot holds it, the kinematic map
      // T_world_tcp(q) * T_tcp_object is the initial guess.
      perception::TrackResult tracked;
      std::optional<perception::Pose> guess;
      for (ControlledRobot& c : controlled) {
        if (!guess) guess = c.controller->kinematic_map(world.robot_state(c.robot).q_rad);
      }
      if (tracker) {
        const auto track_start = Clock::now();
        if (frame == 0) {
          tracker->initialize(camera_out.frame, start->object);
          tracked.T_world_object = start->object.T_world_box;
        } else {
          tracked = tracker->track(camera_out.frame, guess);
          tracker_ms.push_back(1e3 * seconds_since(track_start));
          const PoseError e = pose_error(tracked.T_world_object * start->T_detected_true, world.object_pose(target),
                                         scene.objects[target].symmetry);
          position_errors.push_back(e.position_m);
          rotation_errors.push_back(e.rotation_rad);
          lost_frames += tracked.lost ? 1 : 0;
        }
        if (tracked.lost) {
          tracked_cuboid.reset();
        } else {
          tracked_cuboid = grasp::TrackedCuboid{tracked.T_world_object, start->object.size_m};
        }
      }
      if (options.on_frame) {
        options.on_frame({t, frame, &camera_out, frame == 0 ? std::nullopt : guess, &world, target, &*start});
      }

      const std::vector<std::string> active = world.active_events();
      if (log.is_open()) {
        json line = {{"t", t}, {"frame", frame}, {"active_events", active},
                     {"target_visible_fraction", visible_px / visible_px_start}};
        for (std::size_t r = 0; r < world.robot_count(); ++r) {
          const physics::RobotState state = world.robot_state(r);
          const auto held = world.held_object(r);
          line["robots"].push_back({{"name", scene.robots[r].name},
                                    {"q", vec_json(state.q_rad)},
                                    {"gripper_width_m", state.gripper_width_m},
                                    {"tcp", pose_json(state.T_world_tcp)},
                                    {"held_object", held ? json(scene.objects[*held].name) : json(nullptr)}});
        }
        for (const ControlledRobot& c : controlled) {
          json& robot = line["robots"][c.robot];
          robot["phase"] = grasp::phase_name(c.last.phase);
          robot["backstep"] = c.last.backstep;
          if (c.last.backstep) robot["blocking"] = c.last.blocking;
          robot["retries"] = c.controller->retries();
          const auto chosen = c.controller->chosen();
          robot["candidate"] = chosen ? json(*chosen) : json(nullptr);
          robot["q_command"] = vec_json(c.last.q_target);
          if (chosen) {
            const grasp::GraspCandidate& g = c.controller->observer().candidates()[static_cast<std::size_t>(*chosen)];
            robot["followed"] = {{"q", vec_json(g.q)},
                                 {"age", g.age},
                                 {"feasible", g.feasible},
                                 {"inside", g.inside},
                                 {"centre_distance_m", g.centre_distance_m},
                                 {"min_distance_m", g.min_distance_m},
                                 {"tcp", pose_json(g.T_world_tcp)}};
          }
        }
        for (std::size_t o = 0; o < scene.objects.size(); ++o) {
          json pose = pose_json(world.object_pose(o));
          pose["name"] = scene.objects[o].name;
          line["objects"].push_back(pose);
        }
        if (tracker) {
          line["tracker"] = {{"name", tracker->name()},
                             {"pose", pose_json(tracked.T_world_object * start->T_detected_true)},
                             {"lost", tracked.lost},
                             {"score_2d", tracked.score_2d},
                             {"rmse_m", tracked.fitness_rmse_m}};
        }
        log << line.dump() << '\n';
      }
      if (video) {
        const physics::RenderOutput overview_out = view.render_clean(overview, world);
        Hud hud{t, {}};
        hud.lines.push_back(active.empty() ? "no perturbation" : "perturbation: " + active.front());
        for (std::size_t i = 1; i < active.size(); ++i) hud.lines.push_back("              " + active[i]);
        if (controlled.empty()) hud.lines.push_back("controller: scripted joint targets");
        cv::Mat tracking_view = camera_out.frame.rgb.clone();
        cv::Mat overview_view = overview_out.frame.rgb.clone();
        for (const ControlledRobot& c : controlled) {
          const grasp::GraspController& g = *c.controller;
          std::vector<CandidateMarker> markers;
          for (const grasp::GraspCandidate& candidate : g.observer().candidates()) {
            markers.push_back({candidate.T_world_tcp, candidate.usable()});
          }
          const bool approaching = c.last.phase == grasp::GraspPhase::Approach || c.last.phase == grasp::GraspPhase::PreGrasp;
          if (approaching) {
            const int chosen = g.chosen().value_or(-1);
            draw_candidates(tracking_view, tracking->model, markers, chosen, 0.04);
            draw_candidates(overview_view, overview, markers, chosen, 0.04);
          }
          char text[160];
          std::snprintf(text, sizeof text, "%s: %s%s  retries %d  backsteps %d", scene.robots[c.robot].name.c_str(),
                        grasp::phase_name(c.last.phase), c.last.backstep ? (" BACKSTEP: " + c.last.blocking).c_str() : "", g.retries(),
                        g.backsteps());
          hud.lines.push_back(text);
        }
        if (tracker) {
          draw_tracking(tracking_view, tracked, tracking->model, tracked.T_world_object * start->T_detected_true,
                        world.object_pose(target), 0.06);
          char text[128];
          std::snprintf(text, sizeof text, "%s: %s  score %.2f  rmse %.1f mm", tracker->name().c_str(),
                        tracked.lost ? "LOST" : "tracking", tracked.score_2d, 1e3 * tracked.fitness_rmse_m);
          hud.lines.push_back(text);
        }
        video->write(compose_panel(tracking_view, overview_view, hud, video->size()));
      }
      ++frame;
    }

    // Control: scripted robots follow their keyframes; the others their grasp controller, at the
    // control rate, from joint angles, the gripper width and the tracked cuboid.
    for (std::size_t r = 0; r < world.robot_count(); ++r) {
      if (!scene.robots[r].grasp) world.command(r, scripted_command(scene.robots[r], t));
    }
    if (!controlled.empty() && step % steps_per_control == 0) {
      for (std::size_t r = 0; r < world.robot_count(); ++r) robot_kinematics[r].update(world.robot_state(r).q_rad);
      for (ControlledRobot& c : controlled) {
        const physics::RobotState state = world.robot_state(c.robot);
        grasp::GraspInput input;
        input.t_s = t;
        input.q = state.q_rad;
        input.gripper_width_m = state.gripper_width_m;
        input.object = tracked_cuboid;
        input.environment.table = table;
        for (std::size_t r = 0; r < world.robot_count(); ++r) {
          if (r != c.robot) input.environment.robots.push_back({&robot_collision[r], &robot_kinematics[r]});
        }
        // Hand-over signals between the partners (what they would tell each other over the network).
        const physics::GraspTask& task = *scene.robots[c.robot].grasp;
        if (const grasp::GraspController* giver = task.take_from.empty() ? nullptr : controller_of(task.take_from)) {
          input.partner_coming = giver->phase() == grasp::GraspPhase::Lift || giver->phase() == grasp::GraspPhase::Carry ||
                                 giver->phase() == grasp::GraspPhase::Present;
          input.partner_presenting = giver->phase() == grasp::GraspPhase::Present &&
                                     t - giver->phase_start_s() > giver->config().present_settle_s;
          // Released once the giver's open fingers are off the object: carrying it away earlier
          // drags it through them (the bar was twisted out of the taker's grip).
          input.partner_released = giver->let_go();
        }
        if (const grasp::GraspController* taker = task.give_to.empty() ? nullptr : controller_of(task.give_to)) {
          input.partner_holding = taker->phase() == grasp::GraspPhase::TakeOver;
        }
        const auto control_start = Clock::now();
        c.last = c.controller->step(input, control_dt);
        if (c.last.phase == grasp::GraspPhase::Close && c.robot == controlled[main_index].robot) {
          z_at_close = world.object_pose(target).translation().z();
        }
        control_ms.push_back(1e3 * seconds_since(control_start));
        world.command(c.robot, {c.last.q_target, c.last.gripper_width_m});
        world.set_phase(c.robot, grasp::phase_name(c.last.phase));
      }
    }

    const auto physics_start = Clock::now();
    world.step();
    physics_us.push_back(1e6 * seconds_since(physics_start));

    // Progress.
    if (options.progress && seconds_since(wall_start) - last_progress_s > 2.0) {
      last_progress_s = seconds_since(wall_start);
      std::fprintf(stderr, "\r[thorgrasp] t = %6.2f / %.2f s  (%3.0f %%, %.2fx real time)", world.time_s(), duration_s,
                   100.0 * world.time_s() / duration_s, world.time_s() / last_progress_s);
    }
  }
  if (options.progress && last_progress_s > 0.0) std::fprintf(stderr, "\n");

  // Summary.
  const double wall_s = seconds_since(wall_start);
  json summary = {{"scene", scene.file.string()},
                  {"scene_name", scene.name},
                  {"seed", scene.seed},
                  {"sim_time_s", world.time_s()},
                  {"wall_time_s", wall_s},
                  {"real_time_factor", world.time_s() / wall_s},
                  {"physics_steps", total_steps},
                  {"physics_dt_s", dt},
                  {"camera_frames", frame},
                  {"camera_rate_hz", tracking->rate_hz},
                  {"render_ms_per_frame_median", stats(render_ms).median},
                  {"physics_us_per_step_median", stats(physics_us).median},
                  {"renderer", renderer.description()}};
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
  if (tracker) {
    const Stats ms = stats(tracker_ms);
    summary["tracking"] = {{"tracker", tracker->name()},
                           {"object", scene.objects[target].name},
                           {"detection_error", start->error},
                           {"position_error_m", to_json(stats(position_errors))},
                           {"rotation_error_rad", to_json(stats(rotation_errors))},
                           {"lost_frames", lost_frames},
                           {"min_visible_fraction", min_visible_fraction},
                           {"ms_per_frame", {{"median", ms.median}, {"p95", ms.p95}}}};
  }
  // The grasp: success from ground truth (the target held and lifted), the rest from the controllers.
  if (!controlled.empty()) {
    const ControlledRobot& main = controlled[main_index];
    const grasp::GraspController& g = *main.controller;
    const auto held = world.held_object(main.robot);
    const double lift_m = world.object_pose(target).translation().z() - z_at_close;
    const std::vector<Eigen::Isometry3d>& goals = scene.robots[main.robot].grasp->carry_to;
    const double goal_error_m =
        goals.empty() ? 0.0 : (world.object_pose(target).translation() - goals.back().translation()).norm();
    const bool placed = goals.empty() ? lift_m >= scene.success.lift_m : goal_error_m <= scene.success.goal_tolerance_m;
    const bool success = held && *held == target && placed && g.phase() == grasp::GraspPhase::Hold;
    grasp::GraspFailure failure = grasp::GraspFailure::None;
    if (!success) {
      // The reason of the robot that failed: the main one, else a partner that failed first
      // (a hand-over giver that never picked the object up).
      grasp::GraspFailure partner_failure = grasp::GraspFailure::None;
      for (const ControlledRobot& c : controlled) {
        if (partner_failure == grasp::GraspFailure::None) partner_failure = c.controller->failure();
      }
      if (g.failure() != grasp::GraspFailure::None) {
        failure = g.failure();
      } else if (partner_failure != grasp::GraspFailure::None) {
        failure = partner_failure;
      } else if (g.phase() == grasp::GraspPhase::Hold) {
        // Held to the end: short of the lift or off the goal; else the object left the hand.
        failure = held && *held == target ? grasp::GraspFailure::OffGoal : grasp::GraspFailure::Dropped;
      } else {
        failure = grasp::GraspFailure::Timeout;
      }
    }
    summary["success"] = success;
    summary["time_to_grasp_s"] = success && g.time_lifted_s() ? json(*g.time_lifted_s()) : json(nullptr);
    summary["retries"] = g.retries();
    summary["backsteps"] = g.backsteps();
    summary["detours"] = g.detours();
    summary["failure"] = success ? json(nullptr) : json(grasp::failure_name(failure));
    summary["target_lift_m"] = lift_m;
    if (!goals.empty()) summary["goal_error_m"] = goal_error_m;
    summary["control_ms_per_tick"] = to_json(stats(control_ms));
    // Carry segments are planned beside the control loop (not part of a tick): their wall time.
    std::vector<double> carry_plan_ms;
    for (const ControlledRobot& c : controlled) {
      carry_plan_ms.insert(carry_plan_ms.end(), c.controller->carry_plan_ms().begin(), c.controller->carry_plan_ms().end());
    }
    if (!carry_plan_ms.empty()) summary["carry_plan_ms"] = to_json(stats(carry_plan_ms));
    summary["control_rate_hz"] = 1.0 / control_dt;
    summary["robots"] = json::array();
    for (const ControlledRobot& c : controlled) {
      summary["robots"].push_back({{"name", scene.robots[c.robot].name},
                                   {"phase", grasp::phase_name(c.controller->phase())},
                                   {"time_to_grasp_s", c.controller->time_lifted_s() ? json(*c.controller->time_lifted_s()) : json(nullptr)},
                                   {"failure", c.controller->failure() == grasp::GraspFailure::None
                                                   ? json(nullptr)
                                                   : json(grasp::failure_name(c.controller->failure()))},
                                   {"retries", c.controller->retries()},
                                   {"backsteps", c.controller->backsteps()},
                                   {"detours", c.controller->detours()},
                                   {"last_retry_reason", grasp::failure_name(c.controller->last_retry_reason())}});
    }
  }
  if (video) {
    summary["video"] = {{"file", options.video->string()}, {"codec", video->codec()}, {"frames", video->frames()}};
  }
  if (options.summary) {
    open_output(*options.summary, "summary") << summary.dump(2) << '\n';
  }
  return summary;
}

}  // namespace thorgrasp::app
