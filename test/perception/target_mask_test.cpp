// The mask's building blocks on hand-made frames: the see-through test of a pose against the depth
// image, and the colour model that keeps colours never seen on the target out.
#include "perception/target_mask.hpp"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

namespace thorgrasp::perception {
namespace {

// A camera at the origin looking along world z, and a frame whose depth is a wall at 1 m.
RgbdFrame wall_frame(float wall_depth_m = 1.0f) {
  RgbdFrame frame;
  frame.camera.K = {500.0, 500.0, 79.5, 59.5, 160, 120};
  frame.camera.T_world_cam = Pose::Identity();
  frame.depth_m = cv::Mat(120, 160, CV_32FC1, cv::Scalar(wall_depth_m));
  frame.rgb = cv::Mat(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
  return frame;
}

// A 5 x 5 cm square of points facing the camera, in the object frame (z towards the wall).
PointCloud square(double side_m = 0.05, int n = 11) {
  PointCloud points;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) points.emplace_back(side_m * (i / (n - 1.0) - 0.5), side_m * (j / (n - 1.0) - 0.5), 0.0);
  }
  return points;
}

Pose at_depth(double z_m) {
  Pose T = Pose::Identity();
  T.translation() = Eigen::Vector3d(0.0, 0.0, z_m);
  return T;
}

TEST(SeeThroughFraction, CountsPointsWithFreeSpaceInFrontOfTheMeasuredSurface) {
  const RgbdFrame frame = wall_frame(1.0f);
  // On the wall, or behind it (hidden by it): nothing seen through.
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), at_depth(1.0), frame, 0.02), 0.0);
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), at_depth(1.3), frame, 0.02), 0.0);
  // Within the band in front of it: still consistent (noise, thickness).
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), at_depth(0.99), frame, 0.02), 0.0);
  // 10 cm in front of the wall: the camera would see the object, it sees the wall: all seen through.
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), at_depth(0.9), frame, 0.02), 1.0);
}

TEST(SeeThroughFraction, AnOccluderInFrontNeverCountsAgainstAPose) {
  RgbdFrame frame = wall_frame(1.0f);
  frame.depth_m(cv::Rect(0, 0, 80, 120)).setTo(0.5f);  // the left half hidden by something at 0.5 m
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), at_depth(1.0), frame, 0.02), 0.0);
}

TEST(SeeThroughFraction, HalfTheSquareOverTheBackgroundCountsHalf) {
  // A near surface at 0.9 m on the left half (u < 80), the background at 1.5 m on the right.
  RgbdFrame frame = wall_frame(1.5f);
  frame.depth_m(cv::Rect(0, 0, 80, 120)).setTo(0.9f);
  // The square at 0.9 m centred on the edge: columns right of the edge see the background. The
  // centre column (u = 79.5 rounds to 80) lies on the background side.
  const double without_window = see_through_fraction(square(), at_depth(0.9), frame, 0.02, 0);
  EXPECT_NEAR(without_window, 6.0 / 11.0, 1e-12);
  // With a window of 3 pixels the columns within 3 px of the edge count as on the surface.
  const double with_window = see_through_fraction(square(), at_depth(0.9), frame, 0.02, 3);
  EXPECT_LT(with_window, without_window);
  EXPECT_GT(with_window, 0.0);
}

TEST(SeeThroughFraction, PixelsWithoutDepthAndPointsOutsideTheImageAreNotCounted) {
  RgbdFrame frame = wall_frame(1.0f);
  frame.depth_m.setTo(0.0f);
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), at_depth(0.9), frame, 0.02), 0.0);
  const RgbdFrame wall = wall_frame(1.0f);
  Pose aside = at_depth(0.9);
  aside.translation().x() = 5.0;  // far outside the field of view
  EXPECT_DOUBLE_EQ(see_through_fraction(square(), aside, wall, 0.02), 0.0);
}

TEST(ColourModel, ColoursNeverSeenOnTheTargetAreNotTheTarget) {
  // Left half yellow target, right half brown table; then a skin-coloured hand appears.
  cv::Mat bgr(40, 40, CV_8UC3, cv::Scalar(60, 100, 140));
  bgr(cv::Rect(0, 0, 20, 40)).setTo(cv::Scalar(30, 200, 240));
  cv::Mat mask(40, 40, CV_8UC1, cv::Scalar(0));
  mask(cv::Rect(0, 0, 20, 40)).setTo(255);
  ColourModel model;
  model.learn(bgr, mask, cv::Rect(0, 0, 40, 40), 12, 0.25);

  cv::Mat probe(1, 4, CV_8UC3);
  probe.at<cv::Vec3b>(0, 0) = {30, 200, 240};  // the target's colour
  probe.at<cv::Vec3b>(0, 1) = {30, 215, 250};  // a slightly brighter shade of it (neighbouring bin)
  probe.at<cv::Vec3b>(0, 2) = {60, 100, 140};  // the table
  probe.at<cv::Vec3b>(0, 3) = {140, 175, 220};  // skin: never seen in the region
  const cv::Mat ratio = model.ratio(probe, cv::Rect(0, 0, 4, 1));
  EXPECT_GT(ratio.at<float>(0, 0), 100.0f);
  EXPECT_GT(ratio.at<float>(0, 1), 1.0f);
  EXPECT_LT(ratio.at<float>(0, 2), 0.01f);
  EXPECT_LT(ratio.at<float>(0, 3), 0.01f);
}

}  // namespace
}  // namespace thorgrasp::perception
