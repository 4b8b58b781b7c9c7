#include "perception/particle_tracker.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <vector>

#include "perception/detection.hpp"
#include "rendered_table.hpp"

namespace thorgrasp::perception {
namespace {

using test_support::kTableZ;
using test_support::top_down_camera;

constexpr double kDeg = std::numbers::pi / 180.0;
const Eigen::Vector3d kBoxSize{0.05, 0.05, 0.15};

// True pose of the box after `frame` steps of 1 cm along world x
Pose box_pose(int frame) {
  Pose T = Pose::Identity();
  T.linear() = Eigen::AngleAxisd(20.0 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(-0.10 + 0.01 * frame, 0.0, kTableZ + 0.5 * kBoxSize.z());
  return T;
}

// The tracking camera: beside the table, oblique to the motion, 0.7 m from the box
CameraModel side_camera() {
  CameraModel camera;
  camera.T_world_cam = look_at({0.35, 0.55, kTableZ + 0.40}, {0.0, 0.0, kTableZ + 0.07});
  return camera;
}

// The rendered table (test/perception/rendered_table.hpp) and the paper's 5 x 5 x 15 cm box
class ParticleTrackerTest : public ::testing::Test {
 protected:
  RgbdFrame render(const CameraModel& camera, const std::optional<Pose>& T_world_box, double stamp_s = 0.0) {
    std::vector<physics::DrawItem> items;
    if (T_world_box) items.push_back(test_support::object_item(box_mesh_, *T_world_box, {0.2f, 0.4f, 0.8f}, 2));
    return table_.render(camera, items, stamp_s).frame;
  }

  // The detection as a perfect detector would report it
  static DetectedObject true_detection(const Pose& T_world_box) {
    DetectedObject object;
    object.T_world_box = T_world_box;
    object.size_m = kBoxSize;
    object.support_plane = Eigen::Vector4d(0.0, 0.0, 1.0, -kTableZ);
    return object;
  }

  test_support::RenderedTable table_;
  int box_mesh_ = table_.add_mesh(physics::make_box(kBoxSize));
};

// The box slides 1 cm per frame for 20 frames: the baseline follows within 1 cm and is not lost
TEST_F(ParticleTrackerTest, FollowsABoxSlidingOneCentimetrePerFrame) {
  const CameraModel camera = side_camera();
  auto tracker = make_particle_tracker();
  EXPECT_EQ(tracker->name(), "particle");
  tracker->initialize(render(camera, box_pose(0)), true_detection(box_pose(0)));
  for (int k = 1; k <= 20; ++k) {
    SCOPED_TRACE(k);
    const TrackResult r = tracker->track(render(camera, box_pose(k), k / 30.0), std::nullopt);
    EXPECT_FALSE(r.lost);
    EXPECT_LT((r.T_world_object.translation() - box_pose(k).translation()).norm(), 0.01)
        << "estimate " << r.T_world_object.translation().transpose() << " true "
        << box_pose(k).translation().transpose();
    EXPECT_GT(r.observed_points, 0);
    EXPECT_GT(r.inlier_ratio, 0.3);
    EXPECT_FALSE(r.box.empty());
    // Loose: the baseline's rotation wanders by up to ~18 degrees; this catches frame mix-ups
    EXPECT_LT(rotation_angle_rad(r.T_world_object.linear(), box_pose(k).linear()), 30.0 * kDeg);
  }
}

// The redraw after a collapsed resampling, forced on every frame, also follows the box
TEST_F(ParticleTrackerTest, RedrawingEveryFrameStillFollowsTheBox) {
  ParticleFilterConfig config;
  config.min_particles = config.max_particles + 1;
  const CameraModel camera = side_camera();
  ParticleFilterTracker tracker(config);
  tracker.initialize(render(camera, box_pose(0)), true_detection(box_pose(0)));
  for (int k = 1; k <= 20; ++k) {
    SCOPED_TRACE(k);
    const TrackResult r = tracker.track(render(camera, box_pose(k)), std::nullopt);
    EXPECT_FALSE(r.lost);
    EXPECT_LT((r.T_world_object.translation() - box_pose(k).translation()).norm(), 0.01);
  }
}

// Initialized from the top-down detector instead of the true box, it still follows the box
TEST_F(ParticleTrackerTest, FollowsTheBoxFromTheDetection) {
  const auto objects = detect_objects(render(top_down_camera(), box_pose(0)), DetectionConfig{});
  ASSERT_EQ(objects.size(), 1u);
  const CameraModel camera = side_camera();
  ParticleFilterTracker tracker;
  tracker.initialize(render(camera, box_pose(0)), objects[0]);
  // The box frame's offset from the true centre stays what the detection made it
  const Eigen::Vector3d offset = objects[0].T_world_box.translation() - box_pose(0).translation();
  for (int k = 1; k <= 20; ++k) {
    SCOPED_TRACE(k);
    const TrackResult r = tracker.track(render(camera, box_pose(k)), std::nullopt);
    EXPECT_FALSE(r.lost);
    EXPECT_LT((r.T_world_object.translation() - box_pose(k).translation() - offset).norm(), 0.01);
  }
}

// The reference cloud lies in the object frame: inside the inflated box, above the table band
TEST_F(ParticleTrackerTest, ReferenceIsTheObjectInItsBoxFrame) {
  const ParticleFilterConfig config;
  ParticleFilterTracker tracker(config);
  EXPECT_TRUE(tracker.reference_object().empty());
  tracker.initialize(render(side_camera(), box_pose(0)), true_detection(box_pose(0)));
  const PointCloud reference = tracker.reference_object();
  ASSERT_GT(reference.size(), 100u);
  const Eigen::Vector3d half = 0.5 * kBoxSize;
  for (const auto& p : reference) {
    // The voxel grid averages surface points, so centroids stay on or inside the true box
    EXPECT_LE((p.cwiseAbs() - half).maxCoeff(), 1e-3) << p.transpose();
    EXPECT_GT(p.z(), -half.z() + config.table_margin_m - 1e-3);
  }
}

// The box taken away: nothing near the estimate, the tracker reports lost and keeps its estimate
TEST_F(ParticleTrackerTest, ReportsLostWhenTheObjectDisappears) {
  const CameraModel camera = side_camera();
  ParticleFilterTracker tracker;
  tracker.initialize(render(camera, box_pose(0)), true_detection(box_pose(0)));
  const TrackResult seen = tracker.track(render(camera, box_pose(0)), std::nullopt);
  EXPECT_FALSE(seen.lost);
  const TrackResult gone = tracker.track(render(camera, std::nullopt), std::nullopt);
  EXPECT_TRUE(gone.lost);
  EXPECT_EQ(gone.observed_points, 0);
  EXPECT_LT((gone.T_world_object.translation() - seen.T_world_object.translation()).norm(), 1e-9);
}

// Lost far from the object, a guess at the object's true pose restarts the filter there
TEST_F(ParticleTrackerTest, GuessRestartsALostTracker) {
  const CameraModel camera = side_camera();
  ParticleFilterTracker tracker;
  tracker.initialize(render(camera, box_pose(0)), true_detection(box_pose(0)));
  EXPECT_TRUE(tracker.track(render(camera, std::nullopt), std::nullopt).lost);
  // The box reappears 0.4 m away: out of the crop region, so still lost without a guess
  const Pose far = box_pose(40);
  EXPECT_TRUE(tracker.track(render(camera, far), std::nullopt).lost);
  const TrackResult r = tracker.track(render(camera, far), far);
  EXPECT_FALSE(r.lost);
  EXPECT_LT((r.T_world_object.translation() - far.translation()).norm(), 0.01);
}

}  // namespace
}  // namespace thorgrasp::perception
