// The steppable Episode: a tick is steps_per_control physics steps with the camera at its rate;
// stepping it tick by tick is the batch run of `thorgrasp run`; reset gives the first tick again.
#include "app/episode.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/videoio.hpp>
#include <random>
#include <string>
#include <vector>

#include "app/episode_summary.hpp"
#include "app/run.hpp"
#include "app/stages.hpp"
#include "grasp/ik.hpp"
#include "grasp/kinematics.hpp"
#include "grasp/robot_model.hpp"
#include "perception/detection.hpp"
#include "physics/world.hpp"
#include "physics/world_view.hpp"
#include "physics/camera_noise.hpp"

namespace thorgrasp::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kScenes = fs::path(THORGRASP_SOURCE_DIR) / "scenes";

// The summary without what depends on the machine (wall times, per-stage milliseconds).
json without_timings(json summary) {
  for (const char* key : {"wall_time_s", "real_time_factor", "render_ms_per_frame_median", "physics_us_per_step_median",
                          "control_ms_per_tick", "carry_plan_ms", "video", "stages_ms"}) {
    summary.erase(key);
  }
  if (summary.contains("tracking")) summary["tracking"].erase("ms_per_frame");
  return summary;
}

// What a subscriber sees of every frame: each robot's measured q and the tracked pose.
struct FrameRecorder : EpisodeSubscriber {
  struct Record {
    double t_s;
    std::vector<Eigen::VectorXd> q;
    Eigen::Isometry3d T_tracked;
  };
  std::vector<Record> records;
  void on_frame(const Episode& episode, const SensedFrame& frame) override {
    Record r{frame.camera.t_s, {}, frame.track ? frame.track->result.T_world_object : Eigen::Isometry3d::Identity()};
    for (std::size_t i = 0; i < episode.model().scene.robots.size(); ++i) r.q.push_back(episode.world().robot_state(i).q_rad);
    records.push_back(r);
  }
};

TEST(Episode, ATickIsTheControlPeriodWithTheCameraAtItsRate) {
  // 1 s of yellow_cuboid: 240 physics steps at 1/240 s, a tick every 2 of them (120 Hz), a frame
  // every 8 (30 Hz), so every fourth tick has one frame and the others none.
  const EpisodeModel model =
      make_episode_model(app::load_scene(kScenes / "yellow_cuboid.json"), {1.0, TrackerKind::ThorGicp, {}, false});
  ASSERT_EQ(model.steps_per_control, 2);
  Episode episode(model);
  EpisodeMetrics metrics;
  episode.subscribe(metrics);
  int ticks = 0;
  while (!episode.done()) {
    const double t0 = episode.time();
    episode.step();
    const TickOutput& tick = episode.last_tick();
    EXPECT_EQ(tick.tick, static_cast<std::uint64_t>(ticks));
    EXPECT_NEAR(tick.t_s, t0, 1e-12);
    EXPECT_NEAR(episode.time() - t0, model.control_dt_s, 1e-12);
    EXPECT_EQ(tick.physics_us.size(), 2u);
    EXPECT_TRUE(tick.controlled);
    ASSERT_EQ(tick.control.size(), 1u);
    EXPECT_EQ(tick.frames.size(), ticks % 4 == 0 ? 1u : 0u) << "tick " << ticks;
    ++ticks;
  }
  EXPECT_EQ(ticks, 120);
  EXPECT_EQ(episode.frames(), 30u);
  EXPECT_NEAR(episode.time(), 1.0, 1e-9);
  // No grasp closed in the first second: the target's lift is its rise from where the scene put
  // it, about nothing for a cuboid at rest (not its height above the table).
  const json summary = metrics.summary(episode, 1.0);
  EXPECT_EQ(summary["success"], false);
  EXPECT_LT(std::abs(summary["target_lift_m"].get<double>()), 0.002) << summary["target_lift_m"];
}

TEST(Episode, SteppedTickByTickItIsTheBatchRun) {
  // The batch run (`thorgrasp run` in process, with its JSONL log) and an Episode stepped by hand
  // with subscribers: every frame's joint angles and tracked pose, and the summary, agree exactly.
  const fs::path dir = fs::temp_directory_path() / "thorgrasp_episode_test";
  fs::create_directories(dir);
  const app::Scene scene = app::load_scene(kScenes / "collaborative.json");
  RunOptions options;
  options.duration_s = 2.5;
  options.progress = false;
  options.log = dir / "log.jsonl";
  const json batch = run_episode(scene, options);

  const EpisodeModel model = make_episode_model(scene, {2.5, TrackerKind::ThorGicp, {}, false});
  Episode episode(model);
  EpisodeMetrics metrics;
  FrameRecorder frames;
  episode.subscribe(metrics);
  episode.subscribe(frames);
  while (!episode.done()) episode.step();
  EXPECT_EQ(without_timings(metrics.summary(episode, 1.0)), without_timings(batch));

  std::ifstream log(dir / "log.jsonl");
  std::string line;
  std::size_t n = 0;
  for (; std::getline(log, line); ++n) {
    ASSERT_LT(n, frames.records.size());
    const json logged = json::parse(line);
    const FrameRecorder::Record& r = frames.records[n];
    EXPECT_EQ(logged["t"].get<double>(), r.t_s);
    const std::vector<double> q = logged["robots"][0]["q"];
    for (std::size_t j = 0; j < q.size(); ++j) EXPECT_EQ(q[j], r.q[0][static_cast<Eigen::Index>(j)]) << "frame " << n;
    const std::vector<double> p = logged["tracker"]["pose"]["position"];
    const Eigen::Vector3d tracked = (r.T_tracked * episode.tracker().detection->T_detected_true).translation();
    for (int k = 0; k < 3; ++k) EXPECT_EQ(p[static_cast<std::size_t>(k)], tracked[k]) << "frame " << n;
  }
  EXPECT_EQ(n, frames.records.size());
  EXPECT_EQ(n, 75u);   // 2.5 s at 30 Hz
}

// The first tick of an episode: the controller's command and the first frame's tracked pose.
struct FirstTick {
  Eigen::VectorXd q_target, q_after;
  Eigen::Isometry3d T_tracked;
  cv::Mat depth;
};
FirstTick first_tick(Episode& episode) {
  episode.step();
  const TickOutput& tick = episode.last_tick();
  EXPECT_EQ(tick.tick, 0u);
  EXPECT_EQ(tick.t_s, 0.0);
  return {tick.control.at(0).q_target, episode.world().robot_state(0).q_rad, tick.frames.at(0).track->result.T_world_object,
          tick.frames.at(0).camera.render.frame.depth_m.clone()};
}

TEST(Episode, ResetGivesTheFirstTickAgain) {
  const EpisodeModel model =
      make_episode_model(app::load_scene(kScenes / "pringles_push.json"), {3.0, TrackerKind::ThorGicp, {}, false});
  Episode episode(model);
  const FirstTick first = first_tick(episode);
  for (int i = 0; i < 200; ++i) episode.step();   // the arm is well on its way
  ASSERT_GT((episode.world().robot_state(0).q_rad - first.q_after).norm(), 0.05);

  // Reset: the same first tick, bit for bit.
  episode.reset();
  EXPECT_EQ(episode.time(), 0.0);
  EXPECT_EQ(episode.frames(), 0u);
  const FirstTick again = first_tick(episode);
  EXPECT_EQ(again.q_target, first.q_target);
  EXPECT_EQ(again.q_after, first.q_after);
  EXPECT_TRUE(again.T_tracked.isApprox(first.T_tracked, 0.0));
  EXPECT_EQ(cv::norm(again.depth, first.depth, cv::NORM_INF), 0.0);

  // Another seed draws other camera noise; back to the scene's seed, the first tick once more.
  episode.reset(model.scene.seed + 1);
  EXPECT_GT(cv::norm(first_tick(episode).depth, first.depth, cv::NORM_INF), 0.0);
  episode.reset(model.scene.seed);
  EXPECT_EQ(cv::norm(first_tick(episode).depth, first.depth, cv::NORM_INF), 0.0);
}

TEST(Episode, APhaseTriggerStartsItsPerturbationWhenTheControllerEntersThePhase) {
  // yellow_cuboid with one more perturbation that waits for the Panda's controller to close: the
  // episode raises it on the control tick whose output is "close", and physics starts it on that
  // tick's first step, not before.
  Scene scene = load_scene(kScenes / "yellow_cuboid.json");
  physics::PushObject push;
  push.object = scene.objects[0].name;
  push.distance_m = 0.01;
  physics::Trigger signal;
  signal.kind = physics::Trigger::Kind::Signal;
  scene.perturbations.push_back({"nudge_during_close", signal, push});
  scene.phase_triggers.push_back({scene.perturbations.size() - 1, 0, grasp::GraspPhase::Close});
  const EpisodeModel model = make_episode_model(scene, {8.0, TrackerKind::ThorGicp, {}, false});
  Episode episode(model);
  std::optional<double> closed_s;
  const std::size_t nudge = scene.perturbations.size() - 1;
  while (!episode.done() && episode.world().events()[nudge].status == physics::EventState::Status::Waiting) {
    episode.step();
    const TickOutput& tick = episode.last_tick();
    if (!closed_s && tick.control.at(0).phase == grasp::GraspPhase::Close) closed_s = tick.t_s;
    // Waiting until the controller has closed.
    if (!closed_s) {
      EXPECT_EQ(episode.world().events()[nudge].status, physics::EventState::Status::Waiting);
    }
  }
  ASSERT_TRUE(closed_s.has_value()) << "the controller never closed in 8 s";
  EXPECT_NEAR(episode.world().events()[nudge].start_s, *closed_s, 1e-9);
}

TEST(Episode, TheVideoChangesNothingAndHasEveryFrame) {
  // The video renders and encodes on its own thread from snapshots: the episode with it is the
  // episode without it, and the file holds one panel per tracking-camera frame.
  const fs::path dir = fs::temp_directory_path() / "thorgrasp_episode_video_test";
  fs::create_directories(dir);
  const app::Scene scene = app::load_scene(kScenes / "pringles_push.json");
  RunOptions options;
  options.duration_s = 2.5;  // through the push, which starts at 2 s
  options.progress = false;
  const json without_video = run_episode(scene, options);
  options.video = dir / "episode.mp4";
  const json with_video = run_episode(scene, options);
  EXPECT_EQ(without_timings(with_video), without_timings(without_video));
  EXPECT_EQ(with_video["video"]["frames"], with_video["camera_frames"]);
  for (const char* stage : {"overview_render", "video_encode"}) {
    EXPECT_EQ(with_video["stages_ms"][stage]["count"], with_video["camera_frames"]) << stage;
  }
  cv::VideoCapture written((dir / "episode.mp4").string());
  ASSERT_TRUE(written.isOpened());
  EXPECT_EQ(static_cast<int>(written.get(cv::CAP_PROP_FRAME_COUNT)), with_video["camera_frames"].get<int>());
  cv::Mat panel;
  ASSERT_TRUE(written.read(panel));
  EXPECT_EQ(panel.cols, 1280);
  EXPECT_EQ(panel.rows, 480);
}

TEST(Episode, TheMeshPandaGraspsTheCanAsThePrimitiveOneDoes) {
  // The Pringles push with the robot described by meshes (assets/panda_mesh_description: collision
  // hulls, package:// paths, TCP link panda_grasptarget): the can is grasped and lifted, and the TCP
  // is where the primitive Panda's is (both descriptions put it at the same point of the hand).
  std::ifstream in(kScenes / "pringles_push.json");
  json document = json::parse(in);
  document["robots"][0]["urdf"] = "../assets/panda_mesh_description/urdf/panda.urdf";
  const Scene mesh_scene = parse_scene(document.dump(), kScenes / "pringles_push.json");
  RunOptions options;
  options.progress = false;
  const json summary = run_episode(mesh_scene, options);
  EXPECT_TRUE(summary["success"].get<bool>()) << summary.dump(2);
  EXPECT_GT(summary["target_lift_m"].get<double>(), 0.1);

  const Scene primitive_scene = load_scene(kScenes / "pringles_push.json");
  physics::World mesh_world(mesh_scene), primitive_world(primitive_scene);
  const Eigen::Isometry3d a = mesh_world.robot_state(0).T_world_tcp, b = primitive_world.robot_state(0).T_world_tcp;
  EXPECT_LT((a.matrix() - b.matrix()).norm(), 1e-9);
}

// ---- Clutter: obstacles from perception, collateral from ground truth ----

// The clutter scene as written (its random ranges not drawn).
json clutter_document() {
  std::ifstream in(kScenes / "clutter_pick.json");
  return json::parse(in);
}

TEST(Episode, TheObstacleMapHoldsEveryOtherObjectOnceAndTheRobotGraspsWithoutMovingThem) {
  // clutter_pick as written: the target box between two neighbours 11 cm away, a cereal box behind
  // it and three more around. From the second detection frame on (a new object is an obstacle once
  // seen at rest twice), the map holds one box per neighbour (its centre within 1.5 cm of the true
  // one, horizontally) and none at the target; the robot grasps and lifts the target, moving no
  // neighbour and tipping nothing.
  const Scene scene = load_scene(kScenes / "clutter_pick.json");
  const EpisodeModel model = make_episode_model(scene, {scene.duration_s, TrackerKind::ThorGicp, {}, false});
  Episode episode(model);
  EpisodeMetrics metrics;
  episode.subscribe(metrics);
  ASSERT_TRUE(episode.obstacles().has_value());
  while (episode.obstacles()->frames < 2) episode.step();
  const std::vector<perception::Obstacle>& obstacles = episode.obstacles()->map.obstacles();
  ASSERT_EQ(obstacles.size(), scene.objects.size() - 1);
  for (std::size_t o = 0; o < scene.objects.size(); ++o) {
    const Eigen::Vector3d p = episode.world().object_pose(o).translation();
    int near = 0;
    for (const perception::Obstacle& obstacle : obstacles) {
      near += (obstacle.box.T_world_box.translation() - p).head<2>().norm() < 0.015 ? 1 : 0;
      if (o == model.target) {
        EXPECT_FALSE(obstacle.box.contains(p)) << "an obstacle holds the target";
      }
    }
    EXPECT_EQ(near, o == model.target ? 0 : 1) << scene.objects[o].name;
  }
  while (!episode.done()) episode.step();
  const json summary = metrics.summary(episode, 1.0);
  EXPECT_TRUE(summary.at("success").get<bool>()) << summary.dump(2);
  EXPECT_TRUE(summary.at("collateral").empty()) << summary.at("collateral").dump();
  EXPECT_TRUE(summary.at("knocked_over").empty());
  for (std::size_t o = 0; o < scene.objects.size(); ++o) {
    if (o == model.target) continue;
    EXPECT_LT(summary.at("objects")[o].at("displacement_m").get<double>(), 0.02) << scene.objects[o].name;
  }
}

// The tracker reads the tracking camera's depth without the robot's own points: in the frames
// where the closing hand is at the Pringles can, the depth points taken out are the robot's (by
// the renderer's segmentation, which the pipeline never reads), the robot's points near the can are
// taken out, and the can keeps nearly all of its points. Off, the tracker reads the depth as rendered.
struct SelfFilterFrames : EpisodeSubscriber {
  int frames = 0;
  long removed = 0, removed_robot = 0, robot_near = 0, robot_near_removed = 0, can = 0, can_removed = 0, changed = 0;
  void on_frame(const Episode& episode, const SensedFrame& frame) override {
    const grasp::GraspPhase phase = episode.robots().front().controller.phase();
    const cv::Mat& seg = frame.camera.render.segmentation;
    const cv::Mat& raw = frame.camera.render.frame.depth_m;
    const cv::Mat& read = episode.tracker().input.depth_m;
    for (int v = 0; v < raw.rows; ++v)
      for (int u = 0; u < raw.cols; ++u) changed += raw.at<float>(v, u) != read.at<float>(v, u) ? 1 : 0;
    if (phase != grasp::GraspPhase::Close && phase != grasp::GraspPhase::Verify) return;
    ++frames;
    // The can's image, grown by 10 px: where the hand's points would join its cloud.
    const std::int32_t can_id = physics::segment::object(episode.model().target);
    cv::Rect can_box;
    for (int v = 0; v < seg.rows; ++v)
      for (int u = 0; u < seg.cols; ++u)
        if (seg.at<std::int32_t>(v, u) == can_id) can_box |= cv::Rect(u, v, 1, 1);
    can_box = cv::Rect(can_box.x - 10, can_box.y - 10, can_box.width + 20, can_box.height + 20) & cv::Rect(0, 0, seg.cols, seg.rows);
    for (int v = 0; v < raw.rows; ++v) {
      for (int u = 0; u < raw.cols; ++u) {
        if (!(raw.at<float>(v, u) > 0.0f)) continue;
        const std::int32_t id = seg.at<std::int32_t>(v, u);
        const bool robot = id >= physics::segment::kRobotBase && id < physics::segment::kHand;
        const bool taken = read.at<float>(v, u) == 0.0f;
        removed += taken ? 1 : 0;
        removed_robot += taken && robot ? 1 : 0;
        if (robot && can_box.contains(cv::Point(u, v))) ++robot_near, robot_near_removed += taken ? 1 : 0;
        if (id == can_id) ++can, can_removed += taken ? 1 : 0;
      }
    }
  }
};

TEST(Episode, TheTrackerReadsTheDepthWithoutTheRobotsOwnPoints) {
  Scene scene = load_scene(kScenes / "pringles_push.json");
  {
    const EpisodeModel model = make_episode_model(scene, {12.0, TrackerKind::ThorGicp, {}, false});
    Episode episode(model);
    SelfFilterFrames seen;
    episode.subscribe(seen);
    while (!episode.done() && seen.frames < 10) episode.step();
    ASSERT_EQ(seen.frames, 10) << "the hand never closed on the can";
    EXPECT_GT(seen.robot_near, 1000);
    EXPECT_GT(seen.robot_near_removed, 0.98 * seen.robot_near);
    // Within the padding (5 mm) of the shapes: at most a thin band of the can beside the fingers.
    EXPECT_GT(seen.removed_robot, 0.98 * seen.removed);
    EXPECT_LT(seen.can_removed, 0.02 * seen.can);
  }
  scene.tracker.self_filter.enabled = false;
  const EpisodeModel model = make_episode_model(scene, {3.0, TrackerKind::ThorGicp, {}, false});
  Episode episode(model);
  SelfFilterFrames seen;
  episode.subscribe(seen);
  while (!episode.done()) episode.step();
  EXPECT_EQ(seen.changed, 0);
}

// The Pringles scene's world and view with the Panda's hand moved by IK: what the self-filter
// tests render and filter.
struct HandNearTheCan {
  const EpisodeModel model = make_episode_model(load_scene(kScenes / "pringles_push.json"), {1.0, TrackerKind::ThorGicp, {}, false});
  physics::World world{model.scene};
  physics::Renderer renderer;
  physics::WorldView view{renderer, world};
  RobotsInView robots = make_robots_in_view(model);
  const Eigen::Vector3d can = world.object_pose(0).translation();
  const Eigen::VectorXd q_home = world.robot_state(0).q_rad;
  const Eigen::Isometry3d T_home = world.robot_state(0).T_world_tcp;  // pointing down

  // The TCP at can + offset, pointing down as at home; the tracker's self-filters at the new joints.
  std::vector<grasp::SelfFilter> hand_at(const Eigen::Vector3d& offset) {
    Eigen::Isometry3d T_hand = T_home;
    T_hand.translation() = can + offset;
    const grasp::PoseIkResult ik = grasp::solve_tcp_pose(robots.kinematics[0], q_home, T_hand);
    EXPECT_LT(ik.position_error_m, 1e-3) << offset.transpose();
    world.set_joint_positions(0, ik.q, 0.04);
    update_robots_in_view(robots, world);
    std::vector<grasp::SelfFilter> filters = make_tracker_self_filters(model, robots);
    EXPECT_EQ(filters.size(), 1u);
    for (grasp::SelfFilter& filter : filters) filter.update(robots.kinematics[0]);
    return filters;
  }
};

// The re-detection while the tracker is lost reads the detection camera without the robots' own
// points. Seen from above, the hand held low 12 cm beside the can joins it in one cluster, not of
// the can's size; held 20 cm beside it, the hand is an object of about the can's size of its own.
// With the self-filters the can is detected as with the arm at home, and nothing else is.
TEST(Episode, TheRedetectionSeesTheCanAndNotTheHandBesideIt) {
  HandNearTheCan scene;
  const perception::DetectionConfig& config = scene.model.scene.tracker.detection;
  std::mt19937_64 rng(1);
  const physics::CameraSpec& camera = *scene.model.scene.camera_with_role(physics::CameraSpec::Role::Detection);
  const std::vector<perception::DetectedObject> at_home =
      detect_without_robots(scene.view.render(camera, scene.world, rng).frame, config, {});
  ASSERT_EQ(at_home.size(), 1u);
  // How many detections pass for the can (its size as detected with the arm at home).
  const auto can_matches = [&](const std::vector<perception::DetectedObject>& detected) {
    return perception::match_detections(detected, at_home[0].size_m, scene.can, config.match_size_tolerance,
                                        config.match_size_floor_m).size();
  };
  // The hand at the can's height, `beside_m` towards -y; the frame's detections without and with the filters.
  const auto detections = [&](double beside_m) {
    const std::vector<grasp::SelfFilter> filters = scene.hand_at(Eigen::Vector3d(0.0, -beside_m, 0.0));
    const perception::RgbdFrame top = scene.view.render(camera, scene.world, rng).frame;
    return std::make_pair(detect_without_robots(top, config, {}), detect_without_robots(top, config, filters));
  };
  for (const double beside_m : {0.12, 0.2}) {
    const auto [all, own_removed] = detections(beside_m);
    EXPECT_EQ(can_matches(all), beside_m < 0.15 ? 0u : 2u) << beside_m;
    ASSERT_EQ(own_removed.size(), 1u) << beside_m;
    EXPECT_EQ(can_matches(own_removed), 1u) << beside_m;
    EXPECT_LT((own_removed[0].T_world_box.translation() - at_home[0].T_world_box.translation()).norm(), 0.005) << beside_m;
    EXPECT_LT((own_removed[0].size_m - at_home[0].size_m).cwiseAbs().maxCoeff(), 0.005) << beside_m;
  }
}

// The tracking camera's self-filter takes exactly the pixels whose points a robot's shapes hold,
// pixel by pixel as the filters' contains() says, with the hand reaching down beside the can, over
// it and far from it, over the whole image and over the region about a last tracked box.
TEST(Episode, TheSelfFilterTakesExactlyThePixelsOnTheRobot) {
  HandNearTheCan scene;
  std::mt19937_64 rng(3);
  const physics::CameraSpec& camera = *scene.model.scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  const std::optional<grasp::TrackedCuboid> last =
      grasp::TrackedCuboid{scene.world.object_pose(0), Eigen::Vector3d(0.075, 0.075, 0.23)};
  int taken_total = 0;
  for (const Eigen::Vector3d& offset : {Eigen::Vector3d(0.0, -0.09, 0.0), Eigen::Vector3d(0.0, 0.0, 0.2),
                                        Eigen::Vector3d(-0.15, 0.25, 0.15)}) {
    const std::vector<grasp::SelfFilter> filters = scene.hand_at(offset);
    ASSERT_EQ(filters.size(), 1u);
    const perception::RgbdFrame frame = scene.view.render(camera, scene.world, rng).frame;
    // Over the whole image: exactly the robot's pixels
    int removed = -1;
    const perception::RgbdFrame filtered = without_robot_points(frame, filters, std::nullopt, &removed);
    const auto on_robot = [&](int u, int v) {
      const float z = frame.depth_m.at<float>(v, u);
      return z > 0.0f && std::isfinite(z) && filters[0].contains(frame.camera.back_project_world(u, v, z));
    };
    const auto taken = [&](const perception::RgbdFrame& f, int u, int v) {
      return f.depth_m.at<float>(v, u) == 0.0f && frame.depth_m.at<float>(v, u) != 0.0f;
    };
    int expected = 0, mismatches = 0;
    for (int v = 0; v < frame.depth_m.rows; ++v) {
      for (int u = 0; u < frame.depth_m.cols; ++u) {
        expected += on_robot(u, v) ? 1 : 0;
        mismatches += taken(filtered, u, v) != on_robot(u, v) ? 1 : 0;
      }
    }
    EXPECT_EQ(mismatches, 0) << offset.transpose();
    EXPECT_EQ(removed, expected) << offset.transpose();
    taken_total += removed;

    // About the last box: the robot's pixels over the box's own image all taken, nothing else
    const perception::RgbdFrame near_box = without_robot_points(frame, filters, last, &removed);
    cv::Rect box_image;
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3d sign((corner & 1) ? 0.5 : -0.5, (corner & 2) ? 0.5 : -0.5, (corner & 4) ? 0.5 : -0.5);
      const Eigen::Vector2d uv = frame.camera.project_world(last->T_world_box * sign.cwiseProduct(last->size_m));
      box_image |= cv::Rect(static_cast<int>(uv.x()), static_cast<int>(uv.y()), 1, 1);
    }
    box_image &= cv::Rect(0, 0, frame.depth_m.cols, frame.depth_m.rows);
    int wrong = 0, over_box = 0;
    for (int v = 0; v < frame.depth_m.rows; ++v) {
      for (int u = 0; u < frame.depth_m.cols; ++u) {
        if (taken(near_box, u, v) && !on_robot(u, v)) ++wrong;
        if (box_image.contains(cv::Point(u, v)) && on_robot(u, v)) wrong += taken(near_box, u, v) ? 0 : 1, ++over_box;
      }
    }
    EXPECT_EQ(wrong, 0) << offset.transpose();
    EXPECT_LE(removed, expected);
    EXPECT_GE(removed, over_box);
  }
  EXPECT_GT(taken_total, 3000) << "the arm is in view";
}

TEST(Episode, CollateralIsWhatTheRobotMovedNotWhatThePersonMoved) {
  // A scripted Panda lowers its hand onto a neighbour (the robot's doing: collateral, and tipped
  // over it is knocked_over), while a person's hand pushes another neighbour 10 cm (not the
  // robot's doing: moved, but not collateral).
  json document = clutter_document();
  document.erase("random");
  json& robot = document["robots"][0];
  robot.erase("grasp");
  const std::vector<double> q_low = {0.0, 0.70, 0.0, -1.75, 0.0, 2.0, 0.785};
  robot["script"] = {{{"t_s", 0.0}, {"q_rad", robot["q_home_rad"]}}, {{"t_s", 3.0}, {"q_rad", q_low}}};
  const Scene probe = parse_scene(document.dump(), kScenes / "clutter_pick.json");
  const grasp::RobotModel panda = grasp::load_urdf(probe.robots[0].urdf_file);
  grasp::Kinematics kin(panda);
  kin.update(Eigen::Map<const Eigen::VectorXd>(q_low.data(), 7));
  const Eigen::Vector3d tcp = kin.tcp_pose().translation();
  ASSERT_LT(tcp.z(), 0.08) << "the hand must end low";
  // The robot's victim: neighbour 1 stands where the hand comes down; neighbour 2, out of the
  // arm's way, is pushed by the person; the target stands aside.
  document["objects"] = {document["objects"][0], document["objects"][1], document["objects"][2]};
  document["objects"][1]["pose"]["position"] = {tcp.x(), tcp.y(), 0.0};
  document["objects"][1]["mass_kg"] = 0.1;
  document["objects"][2]["pose"]["position"] = {0.45, -0.25, 0.0};
  document["objects"][0]["pose"]["position"] = {0.3, 0.3, 0.0};
  document["perturbations"] = {{{"type", "push_object"}, {"name", "person"}, {"at_s", 0.5}, {"object", "neighbour2"},
                                {"direction", {0.0, -1.0, 0.0}}, {"distance_m", 0.1}, {"speed_mps", 0.15}}};
  const Scene scene = parse_scene(document.dump(), kScenes / "clutter_pick.json");
  RunOptions options;
  options.progress = false;
  options.duration_s = 5.0;
  options.tracker = TrackerKind::None;
  const json summary = run_episode(scene, options);
  ASSERT_TRUE(summary.contains("collateral")) << summary.dump(2);
  EXPECT_GT(summary.at("objects")[2].at("displacement_m").get<double>(), 0.05) << "the person's push moved it";
  std::vector<std::string> moved;
  for (const json& c : summary.at("collateral")) {
    moved.push_back(c.at("name").get<std::string>());
    EXPECT_GT(c.at("displacement_m").get<double>(), 0.02);
  }
  EXPECT_EQ(moved, std::vector<std::string>{"neighbour1"}) << summary.at("collateral").dump();
}

TEST(CameraNoise, DrawnAheadItIsTheNoiseDrawnInPlace) {
  // The camera stage draws the next frame's Gaussian fields on another thread; frame after frame
  // the result is, bit for bit, physics::apply_noise with the same stream.
  const app::Scene scene = app::load_scene(kScenes / "pringles_push.json");
  const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  ASSERT_TRUE(camera.noise.enabled);
  physics::World world(scene);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world);
  const perception::RgbdFrame clean = view.render_clean(camera.model, world).frame;
  const auto copy = [](const perception::RgbdFrame& f) {
    perception::RgbdFrame c = f;
    c.rgb = f.rgb.clone();
    c.depth_m = f.depth_m.clone();
    return c;
  };
  CameraNoise ahead;
  ahead.reset(7);
  std::mt19937_64 in_place(7);
  cv::Mat previous_rgb;
  for (int frame = 0; frame < 4; ++frame) {
    perception::RgbdFrame a = copy(clean), b = copy(clean);
    ahead.apply(camera, a);
    physics::apply_noise(camera.noise, b, in_place);
    EXPECT_EQ(cv::norm(a.rgb, b.rgb, cv::NORM_INF), 0.0) << "frame " << frame;
    EXPECT_EQ(cv::countNonZero(a.depth_m != b.depth_m), 0) << "frame " << frame;
    EXPECT_GT(cv::norm(a.rgb, clean.rgb, cv::NORM_L1), 0.0) << "the noise is there";
    if (!previous_rgb.empty()) {
      EXPECT_GT(cv::norm(a.rgb, previous_rgb, cv::NORM_L1), 0.0) << "and new every frame";
    }
    previous_rgb = a.rgb;
  }
}

}  // namespace
}  // namespace thorgrasp::app
