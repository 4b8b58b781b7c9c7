#include "perception/detection.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "physics/camera_noise.hpp"
#include "rendered_table.hpp"

namespace thorgrasp::perception {
namespace {

using test_support::kTableZ;
using test_support::kRed;
using test_support::top_down_camera;
using test_support::TrueObject;

constexpr double kDeg = std::numbers::pi / 180.0;

// Yaw of a box's x axis about world z (rad)
double yaw_of(const Pose& T) { return std::atan2(T.linear()(1, 0), T.linear()(0, 0)); }

// Angle between two yaws modulo the footprint's symmetry period (rad)
double yaw_error(double a_rad, double b_rad, double period_rad) {
  const double d = std::fmod(std::abs(a_rad - b_rad), period_rad);
  return std::min(d, period_rad - d);
}

// A camera beside the table looking at the objects from 35 degrees above the table
CameraModel side_camera() {
  CameraModel camera;
  camera.T_world_cam = look_at({0.55, 0.35, kTableZ + 0.45}, {0.0, 0.0, kTableZ + 0.05});
  return camera;
}

// Render colours of distinct hues (about 40 degrees and more apart)
const Eigen::Vector3f kYellow{0.8f, 0.7f, 0.2f};
const Eigen::Vector3f kGreen{0.2f, 0.7f, 0.3f};
const Eigen::Vector3f kBlue{0.2f, 0.3f, 0.8f};
const Eigen::Vector3f kMagenta{0.8f, 0.2f, 0.7f};


// The rendered table (test/perception/rendered_table.hpp) and the objects of one test
class DetectionTest : public ::testing::Test {
 protected:
  TrueObject add_box(const Eigen::Vector3d& size_m, double yaw_rad, const Eigen::Vector2d& xy_m, std::int32_t id = 2) {
    return {table_.add_mesh(physics::make_box(size_m)), size_m, yaw_rad, xy_m, id};
  }
  TrueObject add_cylinder(double radius_m, double height_m, const Eigen::Vector2d& xy_m, std::int32_t id = 2) {
    TrueObject object{table_.add_mesh(physics::make_cylinder(radius_m, height_m)),
                      {2.0 * radius_m, 2.0 * radius_m, height_m}, 0.0, xy_m, id};
    object.standing_cylinder = true;
    return object;
  }
  // A cylinder lying on its side, its axis along the box's y (horizontal, yawed by yaw_rad)
  TrueObject add_lying_cylinder(double radius_m, double length_m, double yaw_rad, const Eigen::Vector2d& xy_m,
                                std::int32_t id = 2) {
    TrueObject object{table_.add_mesh(physics::make_cylinder(radius_m, length_m)),
                      {2.0 * radius_m, length_m, 2.0 * radius_m}, yaw_rad, xy_m, id};
    object.R_box_mesh = Eigen::AngleAxisd(0.5 * std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix();
    return object;
  }

  // Renders the objects, each in its own colour
  physics::RenderOutput render(const CameraModel& camera, const std::vector<TrueObject>& objects) {
    std::vector<physics::DrawItem> items;
    for (const auto& object : objects) {
      items.push_back(test_support::object_item(object.mesh, object.T_world_object(), object.colour_rgb, object.id));
    }
    return table_.render(camera, items);
  }

  test_support::RenderedTable table_;
};

// Checks a detection against the true box with the given tolerances (yaw modulo `period_rad`)
void expect_matches(const DetectedObject& detected, const TrueObject& truth, double centre_tol_m, double size_tol_m,
                    double yaw_tol_rad, double period_rad) {
  const Pose T_true = truth.T_world_object();
  EXPECT_LT((detected.T_world_box.translation() - T_true.translation()).norm(), centre_tol_m)
      << "detected centre " << detected.T_world_box.translation().transpose() << " true "
      << T_true.translation().transpose();
  // Horizontal sizes compared sorted (x is the longer edge by convention)
  const double true_long = std::max(truth.size_m.x(), truth.size_m.y());
  const double true_short = std::min(truth.size_m.x(), truth.size_m.y());
  EXPECT_NEAR(detected.size_m.x(), true_long, size_tol_m);
  EXPECT_NEAR(detected.size_m.y(), true_short, size_tol_m);
  EXPECT_NEAR(detected.size_m.z(), truth.size_m.z(), size_tol_m);
  EXPECT_LT(yaw_error(yaw_of(detected.T_world_box), truth.yaw_rad, period_rad), yaw_tol_rad)
      << "detected yaw " << yaw_of(detected.T_world_box) / kDeg << " deg";
  // Axes: orthonormal, right-handed, z up
  const Eigen::Matrix3d R = detected.T_world_box.linear();
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-9);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-9);
  EXPECT_GT(R.col(2).z(), std::cos(1.0 * kDeg));
}

// The paper's box (5 x 5 x 15 cm) turned 30 degrees: centre < 3 mm, size < 4 mm, yaw < 2 degrees
TEST_F(DetectionTest, RotatedBoxIsDetectedAccurately) {
  const TrueObject box = add_box({0.05, 0.05, 0.15}, 30.0 * kDeg, {0.06, -0.04});
  const auto out = render(top_down_camera(), {box});
  const auto objects = detect_objects(out.frame, DetectionConfig{});
  ASSERT_EQ(objects.size(), 1u);
  expect_matches(objects[0], box, 0.003, 0.004, 2.0 * kDeg, 90.0 * kDeg);
  EXPECT_GT(objects[0].points_world.size(), 1000u);
  // The support plane is the table: normal up, n.p + d = 0 at the table height.
  EXPECT_GT(objects[0].support_plane.head<3>().z(), std::cos(1.0 * kDeg));
  EXPECT_NEAR(objects[0].support_plane[3], -kTableZ, 1e-3);
}

// A 8 x 5 cm footprint: x runs along the 8 cm edge, the yaw is in (-90, 90] degrees
TEST_F(DetectionTest, BoxXAxisRunsAlongTheLongerEdge) {
  for (const double yaw_deg : {0.0, 55.0, 120.0, -160.0}) {
    SCOPED_TRACE(yaw_deg);
    const TrueObject box = add_box({0.08, 0.05, 0.10}, yaw_deg * kDeg, {-0.05, 0.03});
    const auto objects = detect_objects(render(top_down_camera(), {box}).frame, DetectionConfig{});
    ASSERT_EQ(objects.size(), 1u);
    expect_matches(objects[0], box, 0.003, 0.004, 2.0 * kDeg, 180.0 * kDeg);
    const double yaw = yaw_of(objects[0].T_world_box);
    EXPECT_GT(yaw, -90.0 * kDeg - 1e-9);
    EXPECT_LE(yaw, 90.0 * kDeg + 1e-9);
  }
}

// Two objects apart on the table give two clusters, each at its object
TEST_F(DetectionTest, TwoObjectsGiveTwoClusters) {
  const TrueObject a = add_box({0.05, 0.05, 0.15}, 10.0 * kDeg, {0.10, 0.08}, 2);
  const TrueObject b = add_box({0.06, 0.04, 0.08}, -40.0 * kDeg, {-0.08, -0.10}, 3);
  const auto objects = detect_objects(render(top_down_camera(), {a, b}).frame, DetectionConfig{});
  ASSERT_EQ(objects.size(), 2u);
  for (const TrueObject& truth : {a, b}) {
    const auto nearest = std::min_element(objects.begin(), objects.end(), [&](const auto& p, const auto& q) {
      const Eigen::Vector3d c = truth.T_world_object().translation();
      return (p.T_world_box.translation() - c).norm() < (q.T_world_box.translation() - c).norm();
    });
    const double period_rad = truth.size_m.x() == truth.size_m.y() ? 90.0 * kDeg : 180.0 * kDeg;
    expect_matches(*nearest, truth, 0.003, 0.004, 2.0 * kDeg, period_rad);
  }
}

// Far from the optical axis the camera sees side faces at grazing angles as sparse bands of
// points; they stay in the object's cluster, which still meets the tolerances
TEST_F(DetectionTest, OffCentreBoxesGiveOneClusterEach) {
  for (const Eigen::Vector2d& xy : {Eigen::Vector2d(-0.12, 0.14), Eigen::Vector2d(0.15, 0.13),
                                   Eigen::Vector2d(-0.14, -0.15), Eigen::Vector2d(0.12, -0.14)}) {
    SCOPED_TRACE(xy.transpose());
    const TrueObject box = add_box({0.05, 0.05, 0.15}, 65.0 * kDeg, xy);
    const auto objects = detect_objects(render(top_down_camera(), {box}).frame, DetectionConfig{});
    ASSERT_EQ(objects.size(), 1u);
    expect_matches(objects[0], box, 0.003, 0.004, 2.0 * kDeg, 90.0 * kDeg);
  }
}

// A standing cylinder gives a square-ish box as wide as its diameter
TEST_F(DetectionTest, CylinderGivesSquareBoxOfItsDiameter) {
  const TrueObject can = add_cylinder(0.037, 0.12, {0.03, 0.05});
  const auto objects = detect_objects(render(top_down_camera(), {can}).frame, DetectionConfig{});
  ASSERT_EQ(objects.size(), 1u);
  const DetectedObject& d = objects[0];
  EXPECT_LT((d.T_world_box.translation() - can.T_world_object().translation()).norm(), 0.003);
  EXPECT_NEAR(d.size_m.x(), 0.074, 0.004);
  EXPECT_NEAR(d.size_m.y(), 0.074, 0.004);
  EXPECT_NEAR(d.size_m.z(), 0.12, 0.004);
}

// Depth noise (sigma = 0.0015 z^2, edge dropout) keeps the box within twice the tolerances
TEST_F(DetectionTest, NoisyDepthStaysWithinTwiceTheTolerances) {
  const TrueObject box = add_box({0.05, 0.05, 0.15}, 30.0 * kDeg, {0.06, -0.04});
  physics::NoiseModel noise;
  noise.enabled = true;
  noise.depth_sigma_k_per_m = 0.0015;
  for (const std::uint64_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE(seed);
    std::mt19937_64 rng(seed);
    auto out = render(top_down_camera(), {box});
    physics::apply_noise(noise, out.frame, rng);
    const auto objects = detect_objects(out.frame, DetectionConfig{});
    ASSERT_EQ(objects.size(), 1u);
    expect_matches(objects[0], box, 0.006, 0.008, 4.0 * kDeg, 90.0 * kDeg);
  }
}

// RANSAC finds the table; a known height gives the same boxes; a wrong known height fails the check
TEST_F(DetectionTest, TablePlaneFromRansacOrKnownHeight) {
  const TrueObject box = add_box({0.05, 0.05, 0.15}, 30.0 * kDeg, {0.06, -0.04});
  const auto frame = render(top_down_camera(), {box}).frame;

  // RANSAC alone recovers the table top
  const auto fitted = estimate_table_plane(frame, DetectionConfig{});
  ASSERT_TRUE(fitted.has_value());
  EXPECT_TRUE(fitted->from_ransac);
  EXPECT_GT(fitted->normal_world.z(), std::cos(0.1 * kDeg));
  EXPECT_NEAR(fitted->offset_m / fitted->normal_world.z(), kTableZ, 5e-4);
  EXPECT_GT(fitted->inlier_ratio, 0.9);

  // RANSAC checked against the right height keeps the fit
  DetectionConfig checked;
  checked.table_z_m = kTableZ;
  EXPECT_TRUE(estimate_table_plane(frame, checked)->from_ransac);

  // A known height wrong by 10 cm fails the check: the known plane is used as given
  DetectionConfig wrong;
  wrong.table_z_m = kTableZ + 0.10;
  const auto fallback = estimate_table_plane(frame, wrong);
  ASSERT_TRUE(fallback.has_value());
  EXPECT_FALSE(fallback->from_ransac);
  EXPECT_DOUBLE_EQ(fallback->offset_m, kTableZ + 0.10);

  // The known height without RANSAC gives the same box
  DetectionConfig known;
  known.plane_source = TablePlaneSource::KnownHeight;
  known.table_z_m = kTableZ;
  const auto objects = detect_objects(frame, known);
  ASSERT_EQ(objects.size(), 1u);
  expect_matches(objects[0], box, 0.003, 0.004, 2.0 * kDeg, 90.0 * kDeg);

  // KnownHeight without a height has no plane and finds nothing
  DetectionConfig missing;
  missing.plane_source = TablePlaneSource::KnownHeight;
  EXPECT_FALSE(estimate_table_plane(frame, missing).has_value());
  EXPECT_TRUE(detect_objects(frame, missing).empty());
}

// A pixel stride of 2 still meets the tolerances (the sample spacing is compensated)
TEST_F(DetectionTest, PixelStrideTwoMeetsTheTolerances) {
  const TrueObject box = add_box({0.05, 0.05, 0.15}, 30.0 * kDeg, {0.06, -0.04});
  DetectionConfig config;
  config.pixel_stride = 2;
  const auto objects = detect_objects(render(top_down_camera(), {box}).frame, config);
  ASSERT_EQ(objects.size(), 1u);
  expect_matches(objects[0], box, 0.003, 0.004, 2.0 * kDeg, 90.0 * kDeg);
}

// An empty table has no objects
TEST_F(DetectionTest, EmptyTableHasNoObjects) {
  EXPECT_TRUE(detect_objects(render(top_down_camera(), {}).frame, DetectionConfig{}).empty());
}

// The detected box projected into a side camera contains every visible pixel of the true object
// (up to 2 px for the detection error) and is not much larger than the silhouette
TEST_F(DetectionTest, ProjectedBoxContainsTheObjectInASideCamera) {
  const TrueObject box = add_box({0.05, 0.05, 0.15}, 30.0 * kDeg, {0.06, -0.04});
  const auto objects = detect_objects(render(top_down_camera(), {box}).frame, DetectionConfig{});
  ASSERT_EQ(objects.size(), 1u);
  const CameraModel side = side_camera();
  const cv::Rect2d rect = project_box(objects[0], side);
  ASSERT_FALSE(rect.empty());

  // Bounds of the true object's visible pixels (pixel edges)
  const auto out = render(side, {box});
  double x0 = 1e9, y0 = 1e9, x1 = -1e9, y1 = -1e9;
  int pixels = 0;
  for (int r = 0; r < out.segmentation.rows; ++r) {
    for (int c = 0; c < out.segmentation.cols; ++c) {
      if (out.segmentation.at<std::int32_t>(r, c) != box.id) continue;
      ++pixels;
      x0 = std::min(x0, c + 0.0);
      y0 = std::min(y0, r + 0.0);
      x1 = std::max(x1, c + 1.0);
      y1 = std::max(y1, r + 1.0);
    }
  }
  ASSERT_GT(pixels, 500);
  constexpr double kTolPx = 2.0;
  EXPECT_LE(rect.x, x0 + kTolPx);
  EXPECT_LE(rect.y, y0 + kTolPx);
  EXPECT_GE(rect.x + rect.width, x1 - kTolPx);
  EXPECT_GE(rect.y + rect.height, y1 - kTolPx);
  constexpr double kTightPx = 6.0;
  EXPECT_GE(rect.x, x0 - kTightPx);
  EXPECT_GE(rect.y, y0 - kTightPx);
  EXPECT_LE(rect.x + rect.width, x1 + kTightPx);
  EXPECT_LE(rect.y + rect.height, y1 + kTightPx);
}

// Describes the detections for failure messages
std::string describe(const std::vector<DetectedObject>& detected) {
  std::ostringstream out;
  for (const auto& d : detected) {
    out << "\n  centre " << d.T_world_box.translation().transpose() << " size " << d.size_m.transpose() << " ("
        << d.points_world.size() << " points)";
  }
  return out.str();
}

// One detection per true object: as many detections as objects (none split), each object's
// nearest detection its own (none merged), centres and sorted edges within the tolerances
void expect_one_box_each(const std::vector<DetectedObject>& detected, const std::vector<TrueObject>& truths,
                         double centre_tol_m, double size_tol_m) {
  ASSERT_EQ(detected.size(), truths.size()) << describe(detected);
  std::vector<int> claimed(detected.size(), 0);
  for (std::size_t t = 0; t < truths.size(); ++t) {
    SCOPED_TRACE("object " + std::to_string(t) + describe(detected));
    const TrueObject& truth = truths[t];
    const Eigen::Vector3d c = truth.T_world_box().translation();
    std::size_t nearest = 0;
    for (std::size_t i = 1; i < detected.size(); ++i) {
      if ((detected[i].T_world_box.translation() - c).norm() < (detected[nearest].T_world_box.translation() - c).norm())
        nearest = i;
    }
    ++claimed[nearest];
    const DetectedObject& d = detected[nearest];
    EXPECT_LT((d.T_world_box.translation() - c).norm(), centre_tol_m) << "true centre " << c.transpose();
    EXPECT_NEAR(d.size_m.x(), std::max(truth.size_m.x(), truth.size_m.y()), size_tol_m);
    EXPECT_NEAR(d.size_m.y(), std::min(truth.size_m.x(), truth.size_m.y()), size_tol_m);
    EXPECT_NEAR(d.size_m.z(), truth.size_m.z(), size_tol_m);
  }
  for (std::size_t i = 0; i < detected.size(); ++i) EXPECT_EQ(claimed[i], 1) << "detection " << i << describe(detected);
}

// A point at `along_m` along a yawed footprint's x axis from `xy_m`
Eigen::Vector2d along_yaw(const Eigen::Vector2d& xy_m, double yaw_rad, double along_x_m, double along_y_m) {
  return xy_m + Eigen::Rotation2Dd(yaw_rad) * Eigen::Vector2d(along_x_m, along_y_m);
}

// The layouts of touching or near objects, with their true boxes (colours differ unless named)
class TouchingObjectsTest : public DetectionTest {
 protected:
  // A Pringles-like can (r 3.7 cm, h 23 cm) standing `gap_m` in front of a cereal box (19 x 7 x 27 cm)
  std::vector<TrueObject> can_before_cereal_box(double gap_m) {
    TrueObject box = add_box({0.19, 0.07, 0.27}, 0.0, {0.02, 0.06}, 2);
    box.colour_rgb = kBlue;
    TrueObject can = add_cylinder(0.037, 0.23, {0.05, 0.06 - 0.035 - gap_m - 0.037}, 3);
    can.colour_rgb = kRed;
    return {box, can};
  }
  // Two 8 x 6 cm boxes end to end, 12 and 7 cm tall, of one colour
  std::vector<TrueObject> boxes_of_two_heights() {
    const double yaw = 20.0 * kDeg;
    const Eigen::Vector2d xy(-0.03, 0.02);
    TrueObject tall = add_box({0.08, 0.06, 0.12}, yaw, xy, 2);
    TrueObject low = add_box({0.08, 0.06, 0.07}, yaw, along_yaw(xy, yaw, 0.08, 0.0), 3);
    tall.colour_rgb = low.colour_rgb = kGreen;
    return {tall, low};
  }
  // Two 8 x 6 x 10 cm boxes side by side, red and green
  std::vector<TrueObject> boxes_of_two_colours() {
    const double yaw = -15.0 * kDeg;
    const Eigen::Vector2d xy(0.02, -0.03);
    TrueObject red = add_box({0.08, 0.06, 0.10}, yaw, xy, 2);
    TrueObject green = add_box({0.08, 0.06, 0.10}, yaw, along_yaw(xy, yaw, 0.0, 0.06), 3);
    red.colour_rgb = kRed;
    green.colour_rgb = kGreen;
    return {red, green};
  }
  // A cylinder (r 3.7 cm, 15 cm long) lying on its side, a 6 x 6 x 10 cm box touching its flank
  std::vector<TrueObject> lying_cylinder_beside_box() {
    const double yaw = 30.0 * kDeg;
    const Eigen::Vector2d xy(-0.02, -0.01);
    TrueObject roll = add_lying_cylinder(0.037, 0.15, yaw, xy, 2);
    roll.colour_rgb = kYellow;
    TrueObject box = add_box({0.06, 0.06, 0.10}, yaw, along_yaw(xy, yaw, 0.037 + 0.03, 0.0), 3);
    box.colour_rgb = kBlue;
    return {roll, box};
  }
};

// A can 2 cm, 3 mm and 0 mm in front of a cereal box: two boxes, each to 5 mm
TEST_F(TouchingObjectsTest, CanInFrontOfACerealBoxIsAnObjectOfItsOwn) {
  for (const double gap_m : {0.02, 0.003, 0.0}) {
    SCOPED_TRACE(gap_m);
    const auto layout = can_before_cereal_box(gap_m);
    expect_one_box_each(detect_objects(render(top_down_camera(), layout).frame), layout, 0.005, 0.005);
  }
}

// Touching boxes of one colour part at the 5 cm step between their tops
TEST_F(TouchingObjectsTest, TouchingBoxesOfDifferentHeightsPart) {
  const auto layout = boxes_of_two_heights();
  expect_one_box_each(detect_objects(render(top_down_camera(), layout).frame), layout, 0.005, 0.005);
}

// Touching boxes of one height part at the change of colour
TEST_F(TouchingObjectsTest, TouchingBoxesOfDifferentColoursPart) {
  const auto layout = boxes_of_two_colours();
  expect_one_box_each(detect_objects(render(top_down_camera(), layout).frame), layout, 0.005, 0.005);
}

// A lying cylinder (tops 0 to 7.4 cm across its width) stays one object beside the box it touches
TEST_F(TouchingObjectsTest, LyingCylinderStaysWholeBesideATouchingBox) {
  const auto layout = lying_cylinder_beside_box();
  expect_one_box_each(detect_objects(render(top_down_camera(), layout).frame), layout, 0.005, 0.005);
}

// With the split turned off, touching objects are one footprint cluster: one box (the old behaviour)
TEST_F(TouchingObjectsTest, WithoutTheSplitTouchingObjectsMerge) {
  DetectionConfig config;
  config.split_touching = false;
  EXPECT_EQ(detect_objects(render(top_down_camera(), can_before_cereal_box(0.0)).frame, config).size(), 1u);
}

// Depth noise (sigma = 0.0015 z^2, edge dropout at depth steps) splits or merges nothing, and the
// boxes keep the noise-free tolerances (the 98th-percentile top rises by 2 to 3 mm with the noise)
TEST_F(TouchingObjectsTest, NoisyDepthSplitsAndMergesNothing) {
  physics::NoiseModel noise;
  noise.enabled = true;
  noise.depth_sigma_k_per_m = 0.0015;
  const std::vector<std::vector<TrueObject>> layouts = {can_before_cereal_box(0.02), can_before_cereal_box(0.003),
                                                        can_before_cereal_box(0.0), boxes_of_two_heights(),
                                                        boxes_of_two_colours(), lying_cylinder_beside_box()};
  for (std::size_t l = 0; l < layouts.size(); ++l) {
    for (const std::uint64_t seed : {1u, 2u, 3u}) {
      SCOPED_TRACE("layout " + std::to_string(l) + " seed " + std::to_string(seed));
      std::mt19937_64 rng(seed);
      auto out = render(top_down_camera(), layouts[l]);
      physics::apply_noise(noise, out.frame, rng);
      expect_one_box_each(detect_objects(out.frame), layouts[l], 0.005, 0.005);
    }
  }
}

// Footprint of an object as a convex polygon (a cylinder standing: its mesh's 48-gon)
std::vector<Eigen::Vector2d> footprint_polygon(const TrueObject& object) {
  std::vector<Eigen::Vector2d> corners;
  const Eigen::Rotation2Dd R(object.yaw_rad);
  if (object.standing_cylinder) {
    for (int k = 0; k < 48; ++k) {
      const double a = 2.0 * std::numbers::pi * k / 48.0;
      corners.push_back(object.xy_m + 0.5 * object.size_m.x() * Eigen::Vector2d(std::cos(a), std::sin(a)));
    }
    return corners;
  }
  for (const auto& [sx, sy] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}}) {
    corners.push_back(object.xy_m + R * Eigen::Vector2d(0.5 * sx * object.size_m.x(), 0.5 * sy * object.size_m.y()));
  }
  return corners;
}

// Whether two convex polygons overlap (no separating axis among their edge normals)
bool overlap(const std::vector<Eigen::Vector2d>& a, const std::vector<Eigen::Vector2d>& b) {
  for (const auto* poly : {&a, &b}) {
    for (std::size_t i = 0; i < poly->size(); ++i) {
      const Eigen::Vector2d edge = (*poly)[(i + 1) % poly->size()] - (*poly)[i];
      const Eigen::Vector2d n(-edge.y(), edge.x());
      double a0 = 1e9, a1 = -1e9, b0 = 1e9, b1 = -1e9;
      for (const auto& p : a) a0 = std::min(a0, n.dot(p)), a1 = std::max(a1, n.dot(p));
      for (const auto& p : b) b0 = std::min(b0, n.dot(p)), b1 = std::max(b1, n.dot(p));
      if (a1 <= b0 || b1 <= a0) return false;
    }
  }
  return true;
}

// Five objects of different shapes and colours at random yaws (fixed seed), each placed against
// an earlier one: touching, but for one 4 mm apart. One box each, to 5 mm.
TEST_F(TouchingObjectsTest, ClusterOfFiveObjectsAtRandomPoses) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> turn(-std::numbers::pi, std::numbers::pi);
  std::vector<TrueObject> objects = {add_box({0.19, 0.07, 0.27}, 0.0, {0.0, 0.0}, 2),
                                     add_cylinder(0.037, 0.23, {0.0, 0.0}, 3),
                                     add_box({0.05, 0.05, 0.05}, 0.0, {0.0, 0.0}, 4),
                                     add_lying_cylinder(0.03, 0.12, 0.0, {0.0, 0.0}, 5),
                                     add_box({0.12, 0.09, 0.04}, 0.0, {0.0, 0.0}, 6)};
  const std::vector<Eigen::Vector3f> colours = {kRed, kYellow, kGreen, kBlue, kMagenta};
  const std::vector<double> gaps_m = {0.0, 0.0, 0.0, 0.004, 0.0};
  for (std::size_t k = 0; k < objects.size(); ++k) {
    TrueObject& o = objects[k];
    o.colour_rgb = colours[k];
    o.yaw_rad = turn(rng);
    if (k == 0) continue;
    // Against a random earlier object, from a random direction: the contact distance by bisection
    for (int attempt = 0;; ++attempt) {
      ASSERT_LT(attempt, 1000) << "no placement found";
      const std::size_t j = std::uniform_int_distribution<std::size_t>(0, k - 1)(rng);
      const Eigen::Vector2d dir = Eigen::Rotation2Dd(turn(rng)) * Eigen::Vector2d::UnitX();
      double lo = 0.0, hi = 0.5;
      for (int it = 0; it < 40; ++it) {
        o.xy_m = objects[j].xy_m + 0.5 * (lo + hi) * dir;
        (overlap(footprint_polygon(o), footprint_polygon(objects[j])) ? lo : hi) = 0.5 * (lo + hi);
      }
      o.xy_m = objects[j].xy_m + (hi + gaps_m[k]) * dir;
      bool free = o.xy_m.norm() < 0.17;
      for (std::size_t i = 0; i < k && free; ++i) free = !overlap(footprint_polygon(o), footprint_polygon(objects[i]));
      if (free) break;
    }
  }
  const auto frame = render(top_down_camera(), objects).frame;
  expect_one_box_each(detect_objects(frame), objects, 0.005, 0.005);

  // They do touch: without the split the footprint clusters merge them
  DetectionConfig unsplit;
  unsplit.split_touching = false;
  EXPECT_LT(detect_objects(frame, unsplit).size(), 3u);
}

// Excluded points never join an object: excluding one of two objects leaves the other alone, and
// excluding nothing gives the two-argument result exactly
TEST_F(DetectionTest, ExcludedPointsJoinNoObject) {
  const TrueObject a = add_box({0.05, 0.05, 0.15}, 10.0 * kDeg, {0.10, 0.08}, 2);
  const TrueObject b = add_box({0.06, 0.04, 0.08}, -40.0 * kDeg, {-0.08, -0.10}, 3);
  const auto frame = render(top_down_camera(), {a, b}).frame;

  // Everything inside b's box grown by 1 cm is the robot's own
  const Pose T_box_world = b.T_world_box().inverse();
  const auto in_b = [&](const Eigen::Vector3d& p_world) {
    return ((T_box_world * p_world).cwiseAbs() - 0.5 * b.size_m).maxCoeff() < 0.01;
  };
  const auto objects = detect_objects(frame, DetectionConfig{}, in_b);
  ASSERT_EQ(objects.size(), 1u);
  expect_matches(objects[0], a, 0.003, 0.004, 2.0 * kDeg, 90.0 * kDeg);
  for (const auto& p : objects[0].points_world) EXPECT_FALSE(in_b(p));

  // An empty filter changes nothing
  const auto plain = detect_objects(frame, DetectionConfig{});
  const auto unfiltered = detect_objects(frame, DetectionConfig{}, {});
  ASSERT_EQ(plain.size(), unfiltered.size());
  for (std::size_t i = 0; i < plain.size(); ++i) {
    EXPECT_EQ(plain[i].size_m, unfiltered[i].size_m);
    EXPECT_TRUE(plain[i].T_world_box.isApprox(unfiltered[i].T_world_box, 0.0));
    EXPECT_EQ(plain[i].points_world.size(), unfiltered[i].points_world.size());
  }
}

// project_box: a box in front of the camera projects to its corners' bounds; one behind is empty;
// one straddling the camera plane is clipped to the image
TEST(ProjectBox, CornersClippingAndBehindTheCamera) {
  CameraModel camera;  // at the origin looking along +z
  DetectedObject box;
  box.size_m = {0.1, 0.2, 0.1};
  box.T_world_box.translation() = Eigen::Vector3d(0.0, 0.0, 1.0);
  const cv::Rect2d rect = project_box(box, camera);
  // Nearest face at z = 0.95 spans x +-0.05, y +-0.1 (pixel centres to edges: +0.5)
  EXPECT_NEAR(rect.x, camera.K.cx - camera.K.fx * 0.05 / 0.95 + 0.5, 1e-9);
  EXPECT_NEAR(rect.width, 2.0 * camera.K.fx * 0.05 / 0.95, 1e-9);
  EXPECT_NEAR(rect.y, camera.K.cy - camera.K.fy * 0.1 / 0.95 + 0.5, 1e-9);
  EXPECT_NEAR(rect.height, 2.0 * camera.K.fy * 0.1 / 0.95, 1e-9);

  box.T_world_box.translation() = Eigen::Vector3d(0.0, 0.0, -1.0);
  EXPECT_TRUE(project_box(box, camera).empty());

  box.T_world_box.translation() = Eigen::Vector3d(0.0, 0.0, 0.0);
  const cv::Rect2d clipped = project_box(box, camera);
  EXPECT_DOUBLE_EQ(clipped.x, 0.0);
  EXPECT_DOUBLE_EQ(clipped.y, 0.0);
  EXPECT_DOUBLE_EQ(clipped.width, camera.K.width);
  EXPECT_DOUBLE_EQ(clipped.height, camera.K.height);

  box.T_world_box.translation() = Eigen::Vector3d(5.0, 0.0, 1.0);
  EXPECT_TRUE(project_box(box, camera).empty());
}

TEST(MatchDetection, EveryDetectionOfTheTargetsSortedSizeNearestFirst) {
  const auto box = [](Eigen::Vector3d size_m, Eigen::Vector3d at) {
    DetectedObject d;
    d.size_m = size_m;
    d.T_world_box.translation() = at;
    return d;
  };
  using Matches = std::vector<std::size_t>;
  const Eigen::Vector3d target(0.15, 0.05, 0.05);  // a standing cuboid's box: long, short, height
  const std::vector<DetectedObject> detected = {
      box({0.30, 0.10, 0.10}, {0.50, 0.00, 0.05}),   // twice the size: another object
      box({0.052, 0.049, 0.148}, {0.70, 0.20, 0.07}),  // the cuboid standing up, far (or a hand of its size)
      box({0.148, 0.051, 0.048}, {0.45, 0.05, 0.02}),  // the cuboid lying, near
  };
  EXPECT_EQ(match_detections(detected, target, {0.45, 0.0, 0.05}, 0.25, 0.01), (Matches{2, 1}));
  EXPECT_EQ(match_detections(detected, target, {0.70, 0.25, 0.05}, 0.25, 0.01), (Matches{1, 2})) << "nearest first";
  // 0.05 m edges against 0.10: 100 % off, beyond 25 % (and beyond the 1 cm floor).
  EXPECT_TRUE(match_detections({detected[0]}, target, {0.5, 0.0, 0.05}, 0.25, 0.01).empty());
  EXPECT_TRUE(match_detections({}, target, {0.5, 0.0, 0.05}, 0.25, 0.01).empty());
  // A small edge off by 8 mm: outside 25 % of 2 cm (5 mm), inside a 1 cm floor.
  EXPECT_TRUE(match_detections({box({0.10, 0.028, 0.05}, {0, 0, 0})}, {0.10, 0.02, 0.05}, {0, 0, 0}, 0.25, 0.005).empty());
  EXPECT_EQ(match_detections({box({0.10, 0.028, 0.05}, {0, 0, 0})}, {0.10, 0.02, 0.05}, {0, 0, 0}, 0.25, 0.01), (Matches{0}));
}

}  // namespace
}  // namespace thorgrasp::perception
