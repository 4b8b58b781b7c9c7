#include "perception/obstacle_map.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cstdint>
#include <limits>
#include <numbers>
#include <opencv2/core.hpp>
#include <set>
#include <vector>

#include "perception/detection.hpp"
#include "rendered_table.hpp"

namespace thorgrasp::perception {
namespace {

using test_support::kTableZ;
using test_support::kRed;
using test_support::top_down_camera;
using test_support::TrueObject;

constexpr double kDeg = std::numbers::pi / 180.0;

// Render colours of distinct hues
const Eigen::Vector3f kYellow{0.8f, 0.7f, 0.2f};
const Eigen::Vector3f kGreen{0.2f, 0.7f, 0.3f};
const Eigen::Vector3f kBlue{0.2f, 0.3f, 0.8f};


// Edge lengths in ascending order
Eigen::Vector3d sorted(Eigen::Vector3d v) {
  std::sort(v.data(), v.data() + 3);
  return v;
}

// The obstacle whose centre is nearest `xy_m` horizontally, if one lies within `radius_m`
const Obstacle* obstacle_near(const ObstacleMap& map, const Eigen::Vector2d& xy_m, double radius_m) {
  const Obstacle* nearest = nullptr;
  double best_m = radius_m;
  for (const Obstacle& obstacle : map.obstacles()) {
    const double distance_m = (obstacle.box.T_world_box.translation().head<2>() - xy_m).norm();
    if (distance_m <= best_m) {
      best_m = distance_m;
      nearest = &obstacle;
    }
  }
  return nearest;
}

// The obstacle with the given id, if the map holds it
const Obstacle* obstacle_with_id(const ObstacleMap& map, int id) {
  for (const Obstacle& obstacle : map.obstacles()) {
    if (obstacle.id == id) return &obstacle;
  }
  return nullptr;
}

// Checks an obstacle's box against the true box: centre and sorted edges within tol_m
void expect_box_near(const OrientedBox& box, const TrueObject& truth, double tol_m) {
  const Eigen::Vector3d c_true = truth.T_world_box().translation();
  EXPECT_LT((box.T_world_box.translation() - c_true).norm(), tol_m)
      << "obstacle centre " << box.T_world_box.translation().transpose() << " true " << c_true.transpose();
  EXPECT_LT((sorted(box.size_m) - sorted(truth.size_m)).cwiseAbs().maxCoeff(), tol_m)
      << "obstacle size " << box.size_m.transpose() << " true " << truth.size_m.transpose();
}

// The rendered table, the detection with the known table height, and the objects of one test
class ObstacleMapTest : public ::testing::Test {
 protected:
  ObstacleMapTest() { detection_.table_z_m = kTableZ; }

  TrueObject add_box(const Eigen::Vector3d& size_m, double yaw_rad, const Eigen::Vector2d& xy_m, std::int32_t id,
                     const Eigen::Vector3f& colour_rgb) {
    return {table_.add_mesh(physics::make_box(size_m)), size_m, yaw_rad, xy_m, id, colour_rgb};
  }
  TrueObject add_cylinder(double radius_m, double height_m, const Eigen::Vector2d& xy_m, std::int32_t id,
                          const Eigen::Vector3f& colour_rgb) {
    return {table_.add_mesh(physics::make_cylinder(radius_m, height_m)),
            {2.0 * radius_m, 2.0 * radius_m, height_m}, 0.0, xy_m, id, colour_rgb};
  }

  // The top-down frame of the objects, each in its own colour
  RgbdFrame render(const std::vector<TrueObject>& objects) {
    std::vector<physics::DrawItem> items;
    for (const TrueObject& object : objects) {
      items.push_back(test_support::object_item(object.mesh, object.T_world_object(), object.colour_rgb, object.id));
    }
    return table_.render(top_down_camera(), items).frame;
  }
  std::vector<DetectedObject> detect(const RgbdFrame& frame) const { return detect_objects(frame, detection_); }

  // Renders the objects, detects them and updates the map with them
  void update(const std::vector<TrueObject>& objects, const std::optional<OrientedBox>& target, double t_s) {
    const RgbdFrame frame = render(objects);
    map_.update(frame, detect(frame), target, t_s);
  }

  // The usual scene: the paper's box as the target in the middle, three others around it
  void add_scene() {
    target_ = add_box({0.05, 0.05, 0.15}, 0.0, {0.0, 0.0}, 2, kRed);
    a_ = add_box({0.06, 0.04, 0.08}, 20.0 * kDeg, {0.14, 0.10}, 3, kGreen);
    b_ = add_cylinder(0.035, 0.12, {-0.12, 0.12}, 4, kBlue);
    c_ = add_box({0.08, 0.05, 0.05}, -35.0 * kDeg, {0.05, -0.15}, 5, kYellow);
  }

  // The rules other than the confirmation are tested on a map that takes a new object at once.
  static ObstacleConfig confirm_at_once() {
    ObstacleConfig config;
    config.confirm_frames = 1;
    return config;
  }

  test_support::RenderedTable table_;
  DetectionConfig detection_;
  ObstacleMap map_{confirm_at_once()};
  TrueObject target_, a_, b_, c_;
};

// Three objects beside the target: the map holds exactly those three, each within 5 mm, ids distinct
TEST_F(ObstacleMapTest, OneFrameGivesTheThreeObjectsOtherThanTheTarget) {
  add_scene();
  update({target_, a_, b_, c_}, target_.box(), 0.0);

  ASSERT_EQ(map_.obstacles().size(), 3u);
  std::set<int> ids;
  for (const TrueObject& truth : {a_, b_, c_}) {
    const Obstacle* obstacle = obstacle_near(map_, truth.xy_m, 0.02);
    ASSERT_NE(obstacle, nullptr) << "no obstacle at " << truth.xy_m.transpose();
    expect_box_near(obstacle->box, truth, 0.005);
    EXPECT_DOUBLE_EQ(obstacle->first_seen_s, 0.0);
    EXPECT_DOUBLE_EQ(obstacle->last_seen_s, 0.0);
    ids.insert(obstacle->id);
  }
  EXPECT_EQ(ids.size(), 3u);
  EXPECT_EQ(obstacle_near(map_, target_.xy_m, 0.05), nullptr);
}

// Without a target box every detection is an obstacle, the target's included
TEST_F(ObstacleMapTest, WithoutATargetBoxEveryDetectionIsAnObstacle) {
  add_scene();
  update({target_, a_, b_, c_}, std::nullopt, 0.0);
  ASSERT_EQ(map_.obstacles().size(), 4u);
  const Obstacle* target = obstacle_near(map_, target_.xy_m, 0.02);
  ASSERT_NE(target, nullptr);
  expect_box_near(target->box, target_, 0.005);
}

// Moved by 3 cm (within match_distance_m): same id, the box follows; moved by 15 cm: a new id, the
// old one dropped because its place is seen free, so the count stays the same
TEST_F(ObstacleMapTest, NearMoveKeepsTheIdAndFarMoveGivesANewOne) {
  add_scene();
  update({target_, a_, b_}, target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 2u);
  const int a_id = obstacle_near(map_, a_.xy_m, 0.01)->id;
  const int b_id = obstacle_near(map_, b_.xy_m, 0.01)->id;

  const TrueObject a_near = a_.moved({0.03 * std::cos(30.0 * kDeg), 0.03 * std::sin(30.0 * kDeg)});
  const TrueObject b_far = b_.moved({0.0, -0.15});
  ASSERT_GT((b_far.xy_m - b_.xy_m).norm(), map_.config().match_distance_m);
  update({target_, a_near, b_far}, target_.box(), 0.5);

  EXPECT_EQ(map_.obstacles().size(), 2u);
  const Obstacle* a = obstacle_with_id(map_, a_id);
  ASSERT_NE(a, nullptr);
  expect_box_near(a->box, a_near, 0.005);
  EXPECT_DOUBLE_EQ(a->first_seen_s, 0.0);
  EXPECT_DOUBLE_EQ(a->last_seen_s, 0.5);

  EXPECT_EQ(obstacle_with_id(map_, b_id), nullptr);
  const Obstacle* b = obstacle_near(map_, b_far.xy_m, 0.02);
  ASSERT_NE(b, nullptr);
  EXPECT_NE(b->id, a_id);
  EXPECT_NE(b->id, b_id);
  expect_box_near(b->box, b_far, 0.005);
  EXPECT_DOUBLE_EQ(b->first_seen_s, 0.5);
  EXPECT_EQ(obstacle_near(map_, b_.xy_m, 0.05), nullptr);
}

// An object taken away leaves its place seen free: dropped on the next frame, the others kept
TEST_F(ObstacleMapTest, ObjectTakenAwayIsDropped) {
  add_scene();
  update({target_, a_, b_, c_}, target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 3u);
  const int a_id = obstacle_near(map_, a_.xy_m, 0.01)->id;

  update({target_, b_, c_}, target_.box(), 0.5);
  EXPECT_EQ(map_.obstacles().size(), 2u);
  EXPECT_EQ(obstacle_with_id(map_, a_id), nullptr);
  EXPECT_EQ(obstacle_near(map_, a_.xy_m, 0.05), nullptr);
  EXPECT_NE(obstacle_near(map_, b_.xy_m, 0.01), nullptr);
  EXPECT_NE(obstacle_near(map_, c_.xy_m, 0.01), nullptr);
}

// An object whose pixels show no return, or a surface nearer than its top, is hidden: without a
// detection it is kept where it was (no evidence of free space), last seen in the first frame.
// The same frame without the edit shows its place free and drops it.
TEST_F(ObstacleMapTest, HiddenObjectIsKept) {
  add_scene();
  const RgbdFrame before = render({target_, a_, b_});
  const RgbdFrame absent = render({target_, b_});
  const std::vector<DetectedObject> absent_detected = detect(absent);
  ASSERT_EQ(absent_detected.size(), 2u);

  // A's pixels, with a margin of 4 px
  DetectedObject a_truth;
  a_truth.T_world_box = a_.T_world_box();
  a_truth.size_m = a_.size_m;
  const cv::Rect2d r = project_box(a_truth, absent.camera);
  const cv::Rect region = cv::Rect(cv::Point(static_cast<int>(r.x) - 4, static_cast<int>(r.y) - 4),
                                   cv::Size(static_cast<int>(r.width) + 8, static_cast<int>(r.height) + 8)) &
                          cv::Rect(0, 0, absent.depth_m.cols, absent.depth_m.rows);
  ASSERT_GT(region.area(), 100);

  // A's top, as far from the camera as the depth image measures
  const double top_depth_m = (absent.camera.T_world_cam.inverse() *
                              (a_.T_world_box() * Eigen::Vector3d(0.0, 0.0, 0.5 * a_.size_m.z())))
                                 .z();
  ASSERT_NEAR(top_depth_m, 1.0 - a_.size_m.z(), 1e-9);

  struct Hiding {
    const char* what;
    float depth_m;  // written into A's pixels (0 or NaN: no return), unless negative
    bool kept;
  };
  for (const Hiding& hiding : {Hiding{"no return", 0.0f, true},
                               Hiding{"not a number", std::numeric_limits<float>::quiet_NaN(), true},
                               Hiding{"nearer surface", static_cast<float>(top_depth_m - 0.3), true},
                               Hiding{"unedited", -1.0f, false}}) {
    SCOPED_TRACE(hiding.what);
    map_.reset();
    map_.update(before, detect(before), target_.box(), 0.0);
    ASSERT_EQ(map_.obstacles().size(), 2u);
    const Obstacle a_before = *obstacle_near(map_, a_.xy_m, 0.01);

    RgbdFrame frame = absent;
    frame.depth_m = absent.depth_m.clone();
    if (!(hiding.depth_m < 0.0f)) frame.depth_m(region).setTo(hiding.depth_m);
    map_.update(frame, absent_detected, target_.box(), 0.5);

    const Obstacle* a = obstacle_with_id(map_, a_before.id);
    EXPECT_EQ(map_.obstacles().size(), hiding.kept ? 2u : 1u);
    EXPECT_NE(obstacle_near(map_, b_.xy_m, 0.01), nullptr);
    if (!hiding.kept) {
      EXPECT_EQ(a, nullptr);
      continue;
    }
    ASSERT_NE(a, nullptr);
    EXPECT_TRUE(a->box.T_world_box.isApprox(a_before.box.T_world_box, 1e-12));
    EXPECT_TRUE(a->box.size_m.isApprox(a_before.box.size_m, 1e-12));
    EXPECT_DOUBLE_EQ(a->last_seen_s, 0.0);
  }
}

// The paper's box falls over about an edge of its foot: lying, its centre is 10 cm away. The
// standing obstacle is dropped (its place seen free) and the lying one is new, 5 cm high, 15 cm long
TEST_F(ObstacleMapTest, BoxThatFallsOverIsANewLyingObstacle) {
  const TrueObject target = add_box({0.05, 0.05, 0.15}, 0.0, {-0.10, -0.10}, 2, kRed);
  const TrueObject standing = add_box({0.05, 0.05, 0.15}, 0.0, {0.10, 0.0}, 3, kGreen);
  TrueObject lying = standing;
  lying.size_m = {0.05, 0.15, 0.05};
  lying.xy_m = standing.xy_m + Eigen::Vector2d(0.0, 0.10);
  lying.R_box_mesh = Eigen::AngleAxisd(0.5 * std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();

  update({target, standing}, target.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 1u);
  const int standing_id = map_.obstacles()[0].id;
  EXPECT_NEAR(map_.obstacles()[0].box.size_m.z(), 0.15, 0.005);

  update({target, lying}, target.box(), 0.5);
  ASSERT_EQ(map_.obstacles().size(), 1u);
  const Obstacle& fallen = map_.obstacles()[0];
  EXPECT_NE(fallen.id, standing_id);
  expect_box_near(fallen.box, lying, 0.005);
  EXPECT_NEAR(fallen.box.size_m.z(), 0.05, 0.005);
  EXPECT_NEAR(fallen.box.size_m.head<2>().maxCoeff(), 0.15, 0.005);
  EXPECT_DOUBLE_EQ(fallen.first_seen_s, 0.5);
}

// A neighbour touching the target, of another height and colour (split) or of the same (merged):
// whatever the detection returns, no obstacle holds the target's centre, and the others are kept
TEST_F(ObstacleMapTest, TargetIsNeverAnObstacleAlsoWhenANeighbourTouchesIt) {
  add_scene();
  const TrueObject unlike = add_box({0.05, 0.05, 0.10}, 0.0, {0.0, 0.05}, 6, kBlue);
  const TrueObject like = add_box({0.05, 0.05, 0.15}, 0.0, {0.0, 0.05}, 6, kRed);
  for (const TrueObject& neighbour : {unlike, like}) {
    SCOPED_TRACE(neighbour.size_m.z());
    map_.reset();
    update({target_, neighbour, a_, c_}, target_.box(), 0.0);
    for (const Obstacle& obstacle : map_.obstacles()) {
      EXPECT_FALSE(obstacle.box.contains(target_.T_world_box().translation()))
          << "obstacle " << obstacle.id << " at " << obstacle.box.T_world_box.translation().transpose() << " size "
          << obstacle.box.size_m.transpose();
      EXPECT_FALSE(target_.box().contains(obstacle.box.T_world_box.translation()));
    }
    EXPECT_NE(obstacle_near(map_, a_.xy_m, 0.01), nullptr);
    EXPECT_NE(obstacle_near(map_, c_.xy_m, 0.01), nullptr);
  }
}

// The target moves onto the place of a known obstacle (taken away meanwhile): the target's top
// hides that place, so only the target's box tells that the obstacle is gone; it is dropped
TEST_F(ObstacleMapTest, ObstacleInTheTargetsBoxIsDropped) {
  add_scene();
  update({target_, a_, b_}, target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 2u);
  const int a_id = obstacle_near(map_, a_.xy_m, 0.01)->id;
  const int b_id = obstacle_near(map_, b_.xy_m, 0.01)->id;

  const TrueObject target_on_a = target_.moved(a_.xy_m - target_.xy_m);
  update({target_on_a, b_}, target_on_a.box(), 0.5);
  EXPECT_EQ(map_.obstacles().size(), 1u);
  EXPECT_EQ(obstacle_with_id(map_, a_id), nullptr);
  EXPECT_NE(obstacle_with_id(map_, b_id), nullptr);
  for (const Obstacle& obstacle : map_.obstacles()) {
    EXPECT_FALSE(obstacle.box.contains(target_on_a.T_world_box().translation()));
  }
}

// The same with the known obstacle still in the frame: the target's box alone drops it
TEST_F(ObstacleMapTest, TargetBoxMovedOntoAKnownObstacleDropsIt) {
  add_scene();
  const RgbdFrame frame = render({target_, a_, b_});
  const std::vector<DetectedObject> detected = detect(frame);
  map_.update(frame, detected, target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 2u);
  const int a_id = obstacle_near(map_, a_.xy_m, 0.01)->id;

  OrientedBox target_at_a = target_.box();
  target_at_a.T_world_box.translation().head<2>() = a_.xy_m;
  map_.update(frame, detected, target_at_a, 0.5);
  EXPECT_EQ(obstacle_with_id(map_, a_id), nullptr);
  for (const Obstacle& obstacle : map_.obstacles()) {
    EXPECT_FALSE(obstacle.box.contains(target_at_a.T_world_box.translation()));
  }
  EXPECT_NE(obstacle_near(map_, b_.xy_m, 0.01), nullptr);
}

// A part of a known obstacle seen alone (the rest hidden, its full detection missing) while the
// obstacle still shows in the depth: no new obstacle, the known one kept as it was
TEST_F(ObstacleMapTest, PartOfAKnownObstacleIsNotANewObstacle) {
  add_scene();
  const RgbdFrame frame = render({target_, a_, b_});
  std::vector<DetectedObject> detected = detect(frame);
  map_.update(frame, detected, target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 2u);
  const Obstacle a_before = *obstacle_near(map_, a_.xy_m, 0.01);

  // A's detection replaced by a 2 x 2 x 4 cm part of it, 1 cm off its centre
  const auto a_detection = std::find_if(detected.begin(), detected.end(), [&](const DetectedObject& d) {
    return (d.T_world_box.translation().head<2>() - a_.xy_m).norm() < 0.01;
  });
  ASSERT_NE(a_detection, detected.end());
  detected.erase(a_detection);
  DetectedObject part;
  part.T_world_box = a_.T_world_box();
  part.T_world_box.translation() = a_.T_world_box() * Eigen::Vector3d(0.01, 0.0, 0.0);
  part.T_world_box.translation().z() = kTableZ + 0.02;
  part.size_m = {0.02, 0.02, 0.04};
  ASSERT_TRUE(a_before.box.contains(part.T_world_box.translation()));
  detected.push_back(part);

  map_.update(frame, detected, target_.box(), 0.5);
  EXPECT_EQ(map_.obstacles().size(), 2u);
  const Obstacle* a = obstacle_with_id(map_, a_before.id);
  ASSERT_NE(a, nullptr);
  EXPECT_TRUE(a->box.T_world_box.isApprox(a_before.box.T_world_box, 1e-12));
  EXPECT_TRUE(a->box.size_m.isApprox(a_before.box.size_m, 1e-12));
  for (const Obstacle& obstacle : map_.obstacles()) EXPECT_LE(obstacle.id, 1);
}

// reset() forgets every obstacle, and the ids of the next frame start at 0 again
TEST_F(ObstacleMapTest, ResetEmptiesTheMapAndRestartsTheIds) {
  add_scene();
  update({target_, a_, b_, c_}, target_.box(), 0.0);
  update({target_, c_.moved({0.15, 0.0})}, target_.box(), 0.5);
  ASSERT_FALSE(map_.obstacles().empty());

  map_.reset();
  EXPECT_TRUE(map_.obstacles().empty());
  update({target_, a_, b_, c_}, target_.box(), 1.0);
  std::set<int> ids;
  for (const Obstacle& obstacle : map_.obstacles()) ids.insert(obstacle.id);
  EXPECT_EQ(ids, (std::set<int>{0, 1, 2}));
}

// A neighbour touching the target, split from it and known, then merged with it by the detection
// (split_touching off): the merged box is the target's, and the neighbour, unmatched but not seen
// free (its top still shows), is kept where it was
TEST_F(ObstacleMapTest, KnownNeighbourMergedWithTheTargetIsKept) {
  add_scene();
  const TrueObject neighbour = add_box({0.05, 0.05, 0.10}, 0.0, {0.0, 0.05}, 6, kBlue);
  const RgbdFrame frame = render({target_, neighbour, a_});
  map_.update(frame, detect(frame), target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 2u);
  const Obstacle* split = obstacle_near(map_, neighbour.xy_m, 0.01);
  ASSERT_NE(split, nullptr);
  expect_box_near(split->box, neighbour, 0.005);
  const Obstacle neighbour_before = *split;

  DetectionConfig merging = detection_;
  merging.split_touching = false;
  const std::vector<DetectedObject> merged = detect_objects(frame, merging);
  ASSERT_EQ(merged.size(), 2u);
  map_.update(frame, merged, target_.box(), 0.5);
  EXPECT_EQ(map_.obstacles().size(), 2u);
  const Obstacle* kept = obstacle_with_id(map_, neighbour_before.id);
  ASSERT_NE(kept, nullptr);
  EXPECT_TRUE(kept->box.T_world_box.isApprox(neighbour_before.box.T_world_box, 1e-12));
  EXPECT_DOUBLE_EQ(kept->last_seen_s, 0.0);
  for (const Obstacle& obstacle : map_.obstacles()) {
    EXPECT_FALSE(obstacle.box.contains(target_.T_world_box().translation()));
  }
}

// A 30 x 30 x 1 cm plate held 25 cm above an object hides it: the object is kept as it was, and the
// plate is detected as a new box reaching down to the table (30 cm wide, 26 cm high) that holds it
TEST_F(ObstacleMapTest, ObjectUnderAFloatingPlateIsKeptAndThePlateIsAdded) {
  const TrueObject target = add_box({0.05, 0.05, 0.15}, 0.0, {-0.12, -0.12}, 2, kRed);
  const TrueObject a = add_box({0.06, 0.04, 0.08}, 20.0 * kDeg, {0.08, 0.05}, 3, kGreen);
  TrueObject plate = add_box({0.30, 0.30, 0.01}, 0.0, a.xy_m, 4, kBlue);
  update({target, a}, target.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 1u);
  const Obstacle a_before = map_.obstacles()[0];

  // The plate 25 cm above the table, above A's top
  Pose T_world_plate = plate.T_world_object();
  T_world_plate.translation().z() += 0.25;
  std::vector<physics::DrawItem> items;
  for (const TrueObject& object : {target, a}) {
    items.push_back(test_support::object_item(object.mesh, object.T_world_object(), object.colour_rgb, object.id));
  }
  items.push_back(test_support::object_item(plate.mesh, T_world_plate, plate.colour_rgb, plate.id));
  const RgbdFrame frame = table_.render(top_down_camera(), items).frame;
  map_.update(frame, detect(frame), target.box(), 0.5);

  ASSERT_EQ(map_.obstacles().size(), 2u);
  const Obstacle* hidden = obstacle_with_id(map_, a_before.id);
  ASSERT_NE(hidden, nullptr);
  EXPECT_TRUE(hidden->box.T_world_box.isApprox(a_before.box.T_world_box, 1e-12));
  EXPECT_DOUBLE_EQ(hidden->last_seen_s, 0.0);
  const Obstacle& plate_box = map_.obstacles()[0].id == a_before.id ? map_.obstacles()[1] : map_.obstacles()[0];
  EXPECT_NEAR(plate_box.box.size_m.x(), 0.30, 0.005);
  EXPECT_NEAR(plate_box.box.size_m.y(), 0.30, 0.005);
  EXPECT_NEAR(plate_box.box.size_m.z(), 0.26, 0.005);
  EXPECT_TRUE(plate_box.box.contains(a.T_world_box().translation()));
  EXPECT_DOUBLE_EQ(plate_box.first_seen_s, 0.5);
}

// A flat object (a plate, a book: 8 to 20 mm high, which the detection finds) taken away: its
// place is seen 12 to 19 mm farther than its top, so it is seen through and dropped
TEST_F(ObstacleMapTest, FlatObjectTakenAwayIsDropped) {
  const TrueObject target = add_box({0.05, 0.05, 0.15}, 0.0, {-0.10, -0.10}, 2, kRed);
  for (const double height_m : {0.012, 0.015, 0.019}) {
    SCOPED_TRACE(height_m);
    const TrueObject flat = add_box({0.10, 0.08, height_m}, 0.0, {0.10, 0.05}, 3, kGreen);
    map_.reset();
    update({target, flat}, target.box(), 0.0);
    ASSERT_EQ(map_.obstacles().size(), 1u);
    expect_box_near(map_.obstacles()[0].box, flat, 0.005);

    update({target}, target.box(), 0.5);
    EXPECT_TRUE(map_.obstacles().empty()) << "kept, last seen at " << map_.obstacles()[0].last_seen_s << " s";
  }
}

// A 16 x 16 x 5 cm box pushed by 7 cm (farther than match_distance_m) is still wholly seen: the map
// follows it, with one obstacle at its new place
TEST_F(ObstacleMapTest, LargeBoxMovedFartherThanTheMatchDistanceIsFollowed) {
  const TrueObject target = add_box({0.05, 0.05, 0.15}, 0.0, {-0.15, -0.15}, 2, kRed);
  const TrueObject large = add_box({0.16, 0.16, 0.05}, 0.0, {0.05, 0.05}, 3, kGreen);
  update({target, large}, target.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 1u);

  const TrueObject pushed = large.moved({0.07, 0.0});
  ASSERT_GT(0.07, map_.config().match_distance_m);
  for (const double t_s : {0.5, 1.0}) {
    update({target, pushed}, target.box(), t_s);
    ASSERT_EQ(map_.obstacles().size(), 1u);
    expect_box_near(map_.obstacles()[0].box, pushed, 0.005);
  }
}

// With the default confirmation (2 frames), a new object is an obstacle from the second frame it
// is seen at rest in, with the first frame's id sequence; one that moves 2 cm between frames (a
// hand passing by, 0.1 m/s at 5 Hz) never is, until it stops.
TEST_F(ObstacleMapTest, ANewObjectIsAnObstacleOnceSeenAtRestInTwoFrames) {
  add_scene();
  ObstacleMap map;  // the defaults
  ASSERT_EQ(map.config().confirm_frames, 2);
  const auto update_map = [&](const std::vector<TrueObject>& objects, double t_s) {
    const RgbdFrame frame = render(objects);
    map.update(frame, detect(frame), target_.box(), t_s);
  };
  update_map({target_, a_, b_}, 0.0);
  EXPECT_TRUE(map.obstacles().empty());
  update_map({target_, a_, b_}, 0.2);
  ASSERT_EQ(map.obstacles().size(), 2u);
  EXPECT_NE(obstacle_near(map, a_.xy_m, 0.01), nullptr);
  EXPECT_NE(obstacle_near(map, b_.xy_m, 0.01), nullptr);

  // c passes by, 2 cm a frame: not an obstacle while it moves; at rest for two frames it is.
  double t_s = 0.4;
  for (int k = 0; k < 4; ++k, t_s += 0.2) {
    update_map({target_, a_, b_, c_.moved({0.02 * k, 0.0})}, t_s);
    EXPECT_EQ(map.obstacles().size(), 2u) << "frame " << k;
  }
  const TrueObject c_stopped = c_.moved({0.06, 0.0});
  update_map({target_, a_, b_, c_stopped}, t_s);
  ASSERT_EQ(map.obstacles().size(), 3u);
  EXPECT_NE(obstacle_near(map, c_stopped.xy_m, 0.01), nullptr);
}

// A bar held above the table, tilted, whose middle the hand hides (the robots' points are taken
// out): the detection sees it as boxes from the table up to each end, centred far below the bar.
// None is an obstacle (their axes pass through the bar's box), and a neighbour on the table still is
TEST_F(ObstacleMapTest, ATargetHeldAboveTheTableSeenInPartsIsNoObstacle) {
  const Eigen::Vector3d bar_size_m(0.04, 0.04, 0.20);
  const int bar_mesh = table_.add_mesh(physics::make_box(bar_size_m));
  const TrueObject a = add_box({0.06, 0.04, 0.08}, 20.0 * kDeg, {0.14, 0.10}, 3, kGreen);
  for (const double tilt_deg : {30.0, 60.0, 80.0}) {
    SCOPED_TRACE(tilt_deg);
    OrientedBox bar;
    bar.size_m = bar_size_m;
    bar.T_world_box.linear() = (Eigen::AngleAxisd(40.0 * kDeg, Eigen::Vector3d::UnitZ()) *
                                Eigen::AngleAxisd(tilt_deg * kDeg, Eigen::Vector3d::UnitY()))
                                   .toRotationMatrix();
    bar.T_world_box.translation() = Eigen::Vector3d(-0.02, -0.03, kTableZ + 0.30);
    const Eigen::Vector3d axis = bar.T_world_box.linear().col(2), centre = bar.T_world_box.translation();
    // The hand: every point within 3 cm of the bar's middle along its axis and 8 cm of the axis
    const auto hand = [&](const Eigen::Vector3d& p) {
      const double along = (p - centre).dot(axis);
      return std::abs(along) < 0.03 && ((p - centre) - along * axis).norm() < 0.08;
    };
    const RgbdFrame frame = table_.render(top_down_camera(), {test_support::object_item(bar_mesh, bar.T_world_box, kRed, 2),
                                                              test_support::object_item(a.mesh, a.T_world_object(), a.colour_rgb, a.id)})
                                .frame;
    const std::vector<DetectedObject> detected = detect_objects(frame, detection_, hand);
    // The case at hand: a part that neither holds the bar's centre nor is centred in its box
    const bool apart = std::any_of(detected.begin(), detected.end(), [&](const DetectedObject& d) {
      const OrientedBox box{d.T_world_box, d.size_m};
      return !box.contains(centre) && !bar.contains(box.T_world_box.translation(), map_.config().target_margin_m) &&
             (box.T_world_box.translation() - a.T_world_box().translation()).head<2>().norm() > 0.05;
    });
    ASSERT_TRUE(apart) << detected.size() << " detections";

    map_.reset();
    map_.update(frame, detected, bar, 0.0);
    ASSERT_EQ(map_.obstacles().size(), 1u);
    expect_box_near(map_.obstacles()[0].box, a, 0.005);
  }
}

// While the tracker has lost the target its box is a stale one: the target, moved on, and an object
// put down meanwhile are no new obstacles; known ones are kept. Tracked again, the new object is one
TEST_F(ObstacleMapTest, WhileTheTargetIsLostNoNewObstacleIsConfirmed) {
  add_scene();
  update({target_, a_}, target_.box(), 0.0);
  ASSERT_EQ(map_.obstacles().size(), 1u);
  const int a_id = map_.obstacles()[0].id;

  const TrueObject moved = target_.moved({-0.15, -0.05});
  const RgbdFrame lost_frame = render({moved, a_, b_});
  map_.update(lost_frame, detect(lost_frame), target_.box(), 0.5, /*target_lost=*/true);
  ASSERT_EQ(map_.obstacles().size(), 1u);
  EXPECT_EQ(map_.obstacles()[0].id, a_id);
  expect_box_near(map_.obstacles()[0].box, a_, 0.005);

  const RgbdFrame found_frame = render({moved, a_, b_});
  map_.update(found_frame, detect(found_frame), moved.box(), 1.0, /*target_lost=*/false);
  EXPECT_EQ(map_.obstacles().size(), 2u);
  EXPECT_NE(obstacle_with_id(map_, a_id), nullptr);
  EXPECT_NE(obstacle_near(map_, b_.xy_m, 0.01), nullptr);
  EXPECT_EQ(obstacle_near(map_, moved.xy_m, 0.05), nullptr);
}

}  // namespace
}  // namespace thorgrasp::perception
