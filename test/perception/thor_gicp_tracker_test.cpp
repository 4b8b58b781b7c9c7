// THOR + G-ICP on simulated frames: the mask keeps the occluder out, the pose follows the object
// through an occlusion and a tumble, and the hypotheses re-acquire an object put down elsewhere.
#include "perception/thor_gicp_tracker.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "app/scene.hpp"
#include "perception/detection.hpp"
#include "physics/world.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::perception {
namespace {

const std::filesystem::path kScenes = std::filesystem::path(THORGRASP_SOURCE_DIR) / "scenes";

// Detect from the top-down camera, as the episode loop does; the detection nearest the object.
DetectedObject detect(const app::Scene& scene, const physics::World& world, physics::WorldView& view) {
  std::mt19937_64 rng(5);
  const auto top = view.render(*scene.camera_with_role(physics::CameraSpec::Role::Detection), world, rng);
  const auto detected = detect_objects(top.frame, {});
  EXPECT_FALSE(detected.empty());
  const Eigen::Vector3d p = world.object_pose(0).translation();
  DetectedObject best = detected.front();
  for (const auto& d : detected) {
    if ((d.T_world_box.translation() - p).norm() < (best.T_world_box.translation() - p).norm()) best = d;
  }
  return best;
}

TEST(ThorGicpTracker, OcclusionSceneMaskNeverContainsTheOccluderAndThePoseHolds) {
  const app::Scene scene = app::load_scene(kScenes / "occlusion.json");
  physics::World world(scene);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world);
  const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(scene, world, view);
  const Pose T_detected_true = object.T_world_box.inverse() * world.object_pose(0);

  ThorGicpTracker tracker;
  std::mt19937_64 rng(1);
  const int steps_per_frame = 8;  // 240 Hz physics, 30 Hz camera
  int frames = 0, occluded_frames = 0, lost = 0;
  double worst_position_m = 0.0;
  for (int step = 0; world.time_s() < scene.duration_s - 1e-9; ++step) {
    if (step % steps_per_frame == 0) {
      const physics::RenderOutput out = view.render(camera, world, rng);
      if (frames == 0) {
        tracker.initialize(out.frame, object);
      } else {
        const TrackResult r = tracker.track(out.frame, std::nullopt);
        lost += r.lost ? 1 : 0;
        // No occluder pixel (segment 4000 + event) in the mask.
        const cv::Mat occluder = out.segmentation >= physics::segment::kOccluder;
        const int occluder_pixels = cv::countNonZero(occluder);
        if (occluder_pixels > 0) {
          ++occluded_frames;
          EXPECT_EQ(cv::countNonZero(occluder & r.mask), 0) << "frame " << frames;
        }
        const Pose T_estimate = r.T_world_object * T_detected_true;
        worst_position_m = std::max(worst_position_m, (T_estimate.translation() - world.object_pose(0).translation()).norm());
      }
      ++frames;
    }
    world.step();
  }
  EXPECT_GT(occluded_frames, 30);  // the occluder really was in view
  EXPECT_EQ(lost, 0);
  EXPECT_LT(worst_position_m, 0.01);
}


// Runs the tracker over a whole scene; the worst errors after the first frame, the lost frames and
// how far the object turned.
struct SceneRun {
  int frames = 0, lost = 0;
  double worst_position_m = 0.0, worst_rotation_rad = 0.0, max_turn_rad = 0.0;
};
SceneRun run_scene(const app::Scene& scene) {
  physics::World world(scene);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world);
  const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(scene, world, view);
  const Pose T_detected_true = object.T_world_box.inverse() * world.object_pose(0);
  const Eigen::Matrix3d R_start = world.object_pose(0).linear();
  ThorGicpTracker tracker(scene.tracker.thor_gicp);
  std::mt19937_64 rng(1);
  SceneRun run;
  for (int step = 0; world.time_s() < scene.duration_s - 1e-9; ++step) {
    if (step % 8 == 0) {  // 240 Hz physics, 30 Hz camera
      const physics::RenderOutput out = view.render(camera, world, rng);
      const Pose T_true = world.object_pose(0);
      if (run.frames == 0) {
        tracker.initialize(out.frame, object);
      } else {
        const TrackResult r = tracker.track(out.frame, std::nullopt);
        run.lost += r.lost ? 1 : 0;
        const Pose T_estimate = r.T_world_object * T_detected_true;
        run.worst_position_m = std::max(run.worst_position_m, (T_estimate.translation() - T_true.translation()).norm());
        run.worst_rotation_rad = std::max(run.worst_rotation_rad, rotation_angle_rad(T_estimate.linear(), T_true.linear()));
      }
      run.max_turn_rad = std::max(run.max_turn_rad, rotation_angle_rad(R_start, T_true.linear()));
      ++run.frames;
    }
    world.step();
  }
  return run;
}

TEST(ThorGicpTracker, FollowsACuboidThatIsPushedOverAndTumbles) {
  // The cuboid falls about 90 degrees towards the camera in about 0.3 s, half hidden by the hand.
  const SceneRun run = run_scene(app::load_scene(kScenes / "push_tumble.json"));
  EXPECT_GT(run.max_turn_rad, 60.0 * M_PI / 180.0);  // it really tumbled
  EXPECT_EQ(run.lost, 0);
  EXPECT_LT(run.worst_position_m, 0.008);
  EXPECT_LT(run.worst_rotation_rad, 6.0 * M_PI / 180.0);
}

// Tracking into a frame whose depth arrives after its colour (the episode's depth half on another
// thread) is tracking the finished frame: the same pose, box and verdict in every frame of a push
// and tumble, with the depth asked for once a frame and never read before it came (it is absent
// until then: a read would find no points)
TEST(ThorGicpTracker, TrackingAsTheDepthArrivesIsTrackingTheFinishedFrame) {
  const app::Scene scene = app::load_scene(kScenes / "push_tumble.json");
  physics::World world(scene);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world);
  const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(scene, world, view);
  ThorGicpTracker whole(scene.tracker.thor_gicp), arriving(scene.tracker.thor_gicp);
  std::mt19937_64 rng(1);
  int frames = 0;
  for (int step = 0; world.time_s() < 1.5; ++step) {
    if (step % 8 == 0) {
      const physics::RenderOutput out = view.render(camera, world, rng);
      if (frames++ == 0) {
        whole.initialize(out.frame, object);
        arriving.initialize(out.frame, object);
      } else {
        RgbdFrame partial = out.frame;
        partial.depth_m = cv::Mat();
        int asked = 0;
        const TrackResult a = whole.track(out.frame, std::nullopt);
        const TrackResult b = arriving.track_as_depth_arrives(partial, std::nullopt, [&] {
          ++asked;
          partial.depth_m = out.frame.depth_m;
        });
        EXPECT_EQ(asked, 1) << "frame " << frames;
        EXPECT_TRUE(a.T_world_object.matrix() == b.T_world_object.matrix()) << "frame " << frames;
        EXPECT_EQ(a.lost, b.lost) << "frame " << frames;
        EXPECT_EQ(a.box, b.box) << "frame " << frames;
        EXPECT_EQ(a.observed_points, b.observed_points) << "frame " << frames;
      }
    }
    world.step();
  }
  EXPECT_GT(frames, 40);
}

TEST(ThorGicpTracker, ReacquiresAnObjectThatWasPutDownElsewhereOnItsSide) {
  // The tracker starts on the standing box; then the frames show it lying on its side, turned by
  // 20 degrees about the vertical and moved: no local start reaches that, the hypotheses must.
  app::Scene standing = app::load_scene(kScenes / "occlusion.json");
  standing.perturbations.clear();
  app::Scene lying = standing;
  const double half_width_m = 0.5 * standing.objects[0].shape.size_m.x();
  lying.objects[0].T_world_object.linear() =
      (Eigen::AngleAxisd(20.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  lying.objects[0].T_world_object.translation() = Eigen::Vector3d(0.52, -0.06, half_width_m);

  physics::World world_standing(standing), world_lying(lying);
  physics::Renderer renderer;
  physics::WorldView view_standing(renderer, world_standing), view_lying(renderer, world_lying);
  const physics::CameraSpec& camera = *standing.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(standing, world_standing, view_standing);
  const Pose T_detected_true = object.T_world_box.inverse() * world_standing.object_pose(0);
  for (int i = 0; i < 240; ++i) world_lying.step();  // settle on the table
  const Pose T_true = world_lying.object_pose(0);

  // One run per noise seed: re-acquired within 8 frames and held for the rest of 20 frames.
  const auto reacquires_and_holds = [&](std::uint64_t seed) {
    ThorGicpTracker tracker;
    std::mt19937_64 rng(seed);
    tracker.initialize(view_standing.render(camera, world_standing, rng).frame, object);
    int first_good = -1;
    for (int frame = 1; frame <= 20; ++frame) {
      const TrackResult r = tracker.track(view_lying.render(camera, world_lying, rng).frame, std::nullopt);
      const Pose T_estimate = r.T_world_object * T_detected_true;
      const double position_m = (T_estimate.translation() - T_true.translation()).norm();
      // The box's long axis (its z) and position must be right; the half turn about it looks the same.
      const double axis_rad = std::acos(std::min(1.0, std::abs(T_estimate.linear().col(2).dot(T_true.linear().col(2)))));
      const bool good = !r.lost && position_m < 0.005 && axis_rad < 3.0 * M_PI / 180.0;
      if (first_good < 0 && good) first_good = frame;
      if (first_good > 0 && !good) return false;
    }
    return first_good > 0 && first_good <= 8;
  };
  // Measured: about half of the noise seeds re-acquire and hold (seeds 1-8: 3 runs; 4 with a
  // counter-based noise generator that was tried); in the others the fit slides along the lying
  // box's long axis after re-acquiring. One seed alone would pass or fail by luck.
  int held = 0;
  for (std::uint64_t seed = 1; seed <= 8; ++seed) held += reacquires_and_holds(seed) ? 1 : 0;
  EXPECT_GE(held, 3) << held << " of 8 noise seeds re-acquired within 8 frames and held to frame 20";
}

TEST(ThorGicpTracker, ReacquiresFromANewDetectionOfTheBoxLyingElsewhere) {
  // The tracker loses the box (it leaves the view for five frames); it comes back lying on its
  // side, 12 cm away and turned 50 degrees about the vertical. A detection from the top-down camera,
  // matched by size alone, starts the re-acquisition; the pose must then be right and stay right.
  app::Scene standing = app::load_scene(kScenes / "occlusion.json");
  standing.perturbations.clear();
  app::Scene gone = standing, lying = standing;
  gone.objects[0].T_world_object.translation() = Eigen::Vector3d(2.0, 2.0, 0.2);  // off the table, out of view
  const double half_width_m = 0.5 * standing.objects[0].shape.size_m.x();
  lying.objects[0].T_world_object.linear() =
      (Eigen::AngleAxisd(50.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  lying.objects[0].T_world_object.translation() =
      standing.objects[0].T_world_object.translation() + Eigen::Vector3d(0.04, -0.11, 0.0);
  lying.objects[0].T_world_object.translation().z() = half_width_m;

  physics::World world_standing(standing), world_gone(gone), world_lying(lying);
  physics::Renderer renderer;
  physics::WorldView view_standing(renderer, world_standing), view_gone(renderer, world_gone),
      view_lying(renderer, world_lying);
  const physics::CameraSpec& camera = *standing.camera_with_role(physics::CameraSpec::Role::Tracking);
  const physics::CameraSpec& top = *standing.camera_with_role(physics::CameraSpec::Role::Detection);
  const DetectedObject object = detect(standing, world_standing, view_standing);
  const Pose T_detected_true = object.T_world_box.inverse() * world_standing.object_pose(0);
  for (int i = 0; i < 240; ++i) world_lying.step();  // settle on the table
  const Pose T_true = world_lying.object_pose(0);

  int held = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    ThorGicpTracker tracker;
    std::mt19937_64 rng(seed);
    tracker.initialize(view_standing.render(camera, world_standing, rng).frame, object);
    EXPECT_FALSE(tracker.reacquire(view_standing.render(camera, world_standing, rng).frame, object))
        << "only a lost tracker re-acquires";
    bool lost = false;
    for (int frame = 0; frame < 8; ++frame) lost = tracker.track(view_gone.render(camera, world_gone, rng).frame, std::nullopt).lost;
    ASSERT_TRUE(lost) << "seed " << seed;

    const std::vector<DetectedObject> detected = detect_objects(view_lying.render(top, world_lying, rng).frame, {});
    const std::vector<std::size_t> match =
        match_detections(detected, object.size_m, object.T_world_box.translation(), 0.25, 0.01);
    ASSERT_EQ(match.size(), 1u) << "the lying box, its edges in another order, is the target";
    const std::optional<Pose> pose = tracker.reacquire(view_lying.render(camera, world_lying, rng).frame, detected[match[0]]);
    if (!pose) continue;
    bool good = true;
    for (int frame = 0; frame < 10; ++frame) {
      const TrackResult r = tracker.track(view_lying.render(camera, world_lying, rng).frame, std::nullopt);
      const Pose T_estimate = r.T_world_object * T_detected_true;
      const double axis_rad = std::acos(std::min(1.0, std::abs(T_estimate.linear().col(2).dot(T_true.linear().col(2)))));
      good = good && !r.lost && (T_estimate.translation() - T_true.translation()).norm() < 0.005 && axis_rad < 3.0 * M_PI / 180.0;
    }
    held += good ? 1 : 0;
  }
  EXPECT_GE(held, 3) << held << " of 4 noise seeds re-acquired from the detection and held for 10 frames";
}

// The box is lost (out of view for eight frames), and comes back 4 cm from where it was lost and
// turned 35 degrees: too far for a fit from the last pose. A yellow plate of the box's front face
// now stands 18 cm away: the 2D whole-image search may take it for the box (it shows the box's first
// view better than the turned box does), but no fit of the box holds on it. The recovery searches
// where the box was lost as well as where the 2D search points, and finds the box there.
TEST(ThorGicpTracker, ALostObjectIsSearchedForWhereItWasLostAsWellAsWhereTheImageSearchPoints) {
  app::Scene standing = app::load_scene(kScenes / "occlusion.json");
  standing.perturbations.clear();
  physics::ObjectSpec plate = standing.objects[0];
  plate.name = "plate";
  plate.shape.size_m.y() = 0.004;
  plate.T_world_object.translation() += Eigen::Vector3d(-0.18, 0.02, 0.0);
  app::Scene gone = standing, back = standing;
  gone.objects[0].T_world_object.translation() = Eigen::Vector3d(2.0, 2.0, 0.2);  // off the table, out of view
  back.objects[0].T_world_object.linear() =
      Eigen::AngleAxisd(35.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  back.objects[0].T_world_object.translation() += Eigen::Vector3d(0.04, 0.0, 0.0);
  back.objects.push_back(plate);

  physics::World world_standing(standing), world_gone(gone), world_back(back);
  physics::Renderer renderer;
  physics::WorldView view_standing(renderer, world_standing), view_gone(renderer, world_gone), view_back(renderer, world_back);
  const physics::CameraSpec& camera = *standing.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(standing, world_standing, view_standing);
  const Pose T_detected_true = object.T_world_box.inverse() * world_standing.object_pose(0);
  const Pose T_true = world_back.object_pose(0);

  int found = 0;
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    ThorGicpTracker tracker;
    std::mt19937_64 rng(seed);
    tracker.initialize(view_standing.render(camera, world_standing, rng).frame, object);
    for (int frame = 0; frame < 5; ++frame) tracker.track(view_standing.render(camera, world_standing, rng).frame, std::nullopt);
    bool lost = false;
    for (int frame = 0; frame < 8; ++frame) lost = tracker.track(view_gone.render(camera, world_gone, rng).frame, std::nullopt).lost;
    ASSERT_TRUE(lost) << "seed " << seed;
    bool good = false;
    for (int frame = 0; frame < 10; ++frame) {
      const TrackResult r = tracker.track(view_back.render(camera, world_back, rng).frame, std::nullopt);
      const Pose T_estimate = r.T_world_object * T_detected_true;
      const double angle_rad = Eigen::AngleAxisd(T_estimate.linear().transpose() * T_true.linear()).angle();
      // The box's 90-degree turns about its vertical axis look alike from the front: any of them
      const double yaw_rad = std::abs(std::remainder(angle_rad, M_PI / 2));
      good = !r.lost && (T_estimate.translation() - T_true.translation()).norm() < 0.005 && yaw_rad < 3.0 * M_PI / 180.0;
      if (frame == 9) {
        std::printf("seed %d, the tenth frame: %s, %.1f mm, %.1f deg\n", static_cast<int>(seed), r.lost ? "lost" : "tracked",
                    1e3 * (T_estimate.translation() - T_true.translation()).norm(), yaw_rad * 180.0 / M_PI);
      }
    }
    found += good ? 1 : 0;
  }
  EXPECT_GE(found, 3) << found << " of 4 noise seeds found the box again within 10 frames";
}

// The Pringles can standing still; one frame's fit is handed a pose turned 20 degrees about the
// can's axis (as one wrong fit would leave it). The surface does not show that turn, so nothing in
// the next frames turns it back, and a constant-velocity prediction that carried it on would spin
// the estimate by 20 degrees a frame for good. The hold of free rotations is off here, as it is for
// a can whose noisy template puts that turn's information above free_rotation_eigenvalue
// (0.006-0.0075 in stress_pringles seed 211, randomized, where the estimate spun 30 degrees a frame).
// With the turn not extrapolated the estimate stays put; with unchecked_turn_eigenvalue 0 it spins.
TEST(ThorGicpTracker, ATurnThatTheSurfaceDoesNotShowIsNotCarriedOnByThePrediction) {
  const app::Scene scene = app::load_scene(kScenes / "pringles_push.json");
  const auto spin_per_frame = [&](double unchecked_turn_eigenvalue) {
    physics::World world(scene);
    physics::Renderer renderer;
    physics::WorldView view(renderer, world);
    const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
    const DetectedObject object = detect(scene, world, view);
    ThorGicpConfig config = scene.tracker.thor_gicp;
    config.free_rotation_eigenvalue = 0.0;
    config.unchecked_turn_eigenvalue = unchecked_turn_eigenvalue;
    ThorGicpTracker tracker(config);
    std::mt19937_64 rng(1);
    Pose last = object.T_world_box;
    double turned_rad = 0.0;
    int frames = 0;
    for (int frame = 0; frame < 12; ++frame) {
      for (int step = 0; step < 8; ++step) world.step();  // 240 Hz physics, 30 Hz camera; the push starts at 2 s
      const physics::RenderOutput out = view.render(camera, world, rng);
      if (frame == 0) {
        tracker.initialize(out.frame, object);
        continue;
      }
      std::optional<Pose> guess;
      if (frame == 1) {
        const Eigen::Vector3d axis = object.T_world_box.linear().col(2);
        guess = Pose(Eigen::Translation3d(last.translation()) * Eigen::AngleAxisd(20.0 * M_PI / 180.0, axis) *
                     Eigen::Translation3d(-last.translation()) * last);
      }
      const TrackResult r = tracker.track(out.frame, guess);
      EXPECT_FALSE(r.lost) << "frame " << frame;
      if (frame >= 3) {
        turned_rad += rotation_angle_rad(last.linear(), r.T_world_object.linear());
        ++frames;
      }
      last = r.T_world_object;
    }
    return turned_rad / frames;
  };
  EXPECT_LT(spin_per_frame(ThorGicpConfig{}.unchecked_turn_eigenvalue), 1.0 * M_PI / 180.0);
  EXPECT_GT(spin_per_frame(0.0), 10.0 * M_PI / 180.0);
}

// The Pringles can seen from the side at its own height (the lid out of view), so that its side
// surface leaves the move along its axis free and the hold of free directions keeps it: the
// visible template's centroid is put on the observation's. Every frame the depth of the can's
// upper half is taken out, as the self-filter takes out the pixels of a hand in front of it
// (depth 0: no measurement, not a nearer surface). Those template points are not seen; counted
// as visible they would put the template's centroid above the observation's, and the hold would
// sink the estimate up to max_free_shift_m (1 cm) a frame until the box reached into the table.
TEST(ThorGicpTracker, PixelsWithoutDepthAreNeitherSeenNorHiddenForTheHoldOfFreeDirections) {
  const std::filesystem::path file = kScenes / "pringles_push.json";
  std::ifstream in(file);
  nlohmann::json j = nlohmann::json::parse(in);
  for (nlohmann::json& camera : j.at("cameras")) {
    if (camera.at("role") != "tracking") continue;
    camera["look_at"]["eye"] = {0.5, -0.75, 0.115};
    camera["look_at"]["target"] = {0.5, 0.0, 0.115};
  }
  const app::Scene scene = app::parse_scene(j.dump(), file);
  physics::World world(scene);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world);
  const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(scene, world, view);
  ThorGicpTracker tracker(scene.tracker.thor_gicp);
  std::mt19937_64 rng(1);
  const double centre_z = world.object_pose(0).translation().z();
  double worst_m = 0.0;
  for (int frame = 0; frame < 10; ++frame) {
    for (int step = 0; step < 8; ++step) world.step();  // the push starts at 2 s
    physics::RenderOutput out = view.render(camera, world, rng);
    if (frame == 0) {
      tracker.initialize(out.frame, object);
      continue;
    }
    // Out with every return above the can's centre (the can's upper half, and the far background)
    cv::Mat& depth = out.frame.depth_m;
    for (int v = 0; v < depth.rows; ++v) {
      for (int u = 0; u < depth.cols; ++u) {
        float& z = depth.at<float>(v, u);
        if (z > 0.0f && out.frame.camera.back_project_world(u, v, z).z() > centre_z) z = 0.0f;
      }
    }
    const TrackResult r = tracker.track(out.frame, std::nullopt);
    EXPECT_FALSE(r.lost) << "frame " << frame;
    worst_m = std::max(worst_m, std::abs(r.T_world_object.translation().z() - object.T_world_box.translation().z()));
  }
  EXPECT_LT(worst_m, 0.004);
}

TEST(ThorGicpTracker, APredictionOutsideTheImageIsAnUntrustedFrameNotAnError) {
  // stress_pringles seed 175 stopped with OpenCV's "empty matrix": the 2D box and the prediction
  // both left the image, and the mask's region was empty. Such a frame is simply not trusted.
  // The object leaves the view (no 2D match) and the guess lies far above it (no prediction).
  app::Scene scene = app::load_scene(kScenes / "occlusion.json");
  scene.perturbations.clear();
  app::Scene gone = scene;
  gone.objects[0].T_world_object.translation() = Eigen::Vector3d(2.0, 2.0, 0.2);
  physics::World world(scene), world_gone(gone);
  physics::Renderer renderer;
  physics::WorldView view(renderer, world), view_gone(renderer, world_gone);
  const physics::CameraSpec& camera = *scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  const DetectedObject object = detect(scene, world, view);
  ThorGicpTracker tracker;
  std::mt19937_64 rng(3);
  tracker.initialize(view.render(camera, world, rng).frame, object);
  Pose far_away = object.T_world_box;
  far_away.translation() += Eigen::Vector3d(0.0, 0.0, 5.0);
  for (int frame = 0; frame < 6; ++frame) {
    TrackResult r;
    ASSERT_NO_THROW(r = tracker.track(view_gone.render(camera, world_gone, rng).frame, far_away));
    EXPECT_EQ(r.observed_points, 0) << "frame " << frame;
    EXPECT_EQ(r.lost, frame + 1 >= 5) << "untrusted frames until the fifth, then lost (bad_frames_to_lost)";
  }
}

}  // namespace
}  // namespace thorgrasp::perception
