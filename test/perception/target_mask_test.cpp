// The mask's building blocks on hand-made frames: the see-through test of a pose against the depth
// image, and the colour model that keeps colours never seen on the target out.
#include "perception/target_mask.hpp"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>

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

// The splat as a plain pixel loop: a pixel takes a point's depth (in double) when it has none yet
// or a farther one.
cv::Mat splat_by_pixel(const PointCloud& points, const Pose& T_world_object, const CameraModel& camera,
                       const cv::Rect& roi, int r) {
  cv::Mat depth(roi.size(), CV_32FC1, cv::Scalar(0));
  const Pose T_cam_object = camera.T_world_cam.inverse() * T_world_object;
  for (const Eigen::Vector3d& p_object : points) {
    const Eigen::Vector3d p = T_cam_object * p_object;
    if (p.z() <= 1e-3) continue;
    const Eigen::Vector2d uv = camera.project(p);
    const int u = static_cast<int>(std::lround(uv.x())) - roi.x, v = static_cast<int>(std::lround(uv.y())) - roi.y;
    for (int y = std::max(0, v - r); y <= std::min(roi.height - 1, v + r); ++y) {
      for (int x = std::max(0, u - r); x <= std::min(roi.width - 1, u + r); ++x) {
        float& d = depth.at<float>(y, x);
        if (d == 0.0f || d > p.z()) d = static_cast<float>(p.z());
      }
    }
  }
  return depth;
}

TEST(PredictDepth, EachPixelHoldsTheNearestSplatOverItBitForBit) {
  // Random points in front of, across and behind the camera's plane; pairs whose depths differ by
  // less than a float's step (the comparison in float must decide as the one in double); regions
  // inside, across the border and beyond the image.
  const RgbdFrame frame = wall_frame();
  cv::RNG rng(7);
  PointCloud points;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d p(rng.uniform(-0.2, 0.2), rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.3));
    points.push_back(p);
    if (i % 5 == 0) points.emplace_back(p.x() + 1e-4, p.y(), p.z() + 1e-9 * rng.uniform(-1.0, 1.0));
  }
  int differing = 0, compared = 0, empty = 0;
  for (const cv::Rect roi : {cv::Rect(0, 0, 160, 120), cv::Rect(40, 30, 70, 50), cv::Rect(-20, 100, 60, 40),
                             cv::Rect(150, -5, 30, 30)}) {
    for (const int radius : {0, 1, 3}) {
      MaskConfig config;
      config.splat_radius_px = radius;
      config.hole_fill_px = 0;
      const cv::Mat predicted = predict_depth(points, at_depth(0.5), frame.camera, roi, config);
      const cv::Mat expected = splat_by_pixel(points, at_depth(0.5), frame.camera, roi, radius);
      ASSERT_EQ(predicted.size(), roi.size());
      for (int y = 0; y < roi.height; ++y) {
        for (int x = 0; x < roi.width; ++x) {
          ++compared;
          empty += expected.at<float>(y, x) == 0.0f;
          differing += std::memcmp(&predicted.at<float>(y, x), &expected.at<float>(y, x), sizeof(float)) != 0;
        }
      }
      // The gaps closed by the hole fill leave every splatted pixel as it was.
      config.hole_fill_px = 7;
      const cv::Mat filled = predict_depth(points, at_depth(0.5), frame.camera, roi, config);
      for (int y = 0; y < roi.height; ++y) {
        for (int x = 0; x < roi.width; ++x) {
          if (expected.at<float>(y, x) > 0.0f) differing += filled.at<float>(y, x) != expected.at<float>(y, x);
        }
      }
    }
  }
  EXPECT_EQ(differing, 0);
  EXPECT_GT(empty, 0);            // some pixels see no point ...
  EXPECT_GT(compared - empty, 0);  // ... and most see some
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
