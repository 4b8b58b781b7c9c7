#include "perception/registration.hpp"

#include <gtest/gtest.h>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "perception/point_cloud.hpp"

namespace thorgrasp::perception {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kLeafM = 0.005;             // voxel filter of both clouds
constexpr double kSpacingM = 0.0025;         // surface sampling before the filter
constexpr double kBoxSizeM[3] = {0.05, 0.05, 0.15};  // the paper's yellow cuboid
constexpr double kCylinderRadiusM = 0.037;   // a Pringles can
constexpr double kCylinderHeightM = 0.23;

enum class Shape { Box, Cylinder };

// Points on the surface of a shape centred at the origin (z up) that a viewer at `eye_object` sees:
// the shapes are convex, so a point is visible exactly when its outward normal faces the eye.
// The sampling grid is jittered so that two samplings never share points.
PointCloud sample_visible_surface(Shape shape, const Eigen::Vector3d& eye_object, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> jitter(0.0, kSpacingM);
  PointCloud points;
  const auto keep_if_seen = [&](const Eigen::Vector3d& p, const Eigen::Vector3d& normal) {
    if (normal.dot(eye_object - p) > 0.0) points.push_back(p);
  };
  if (shape == Shape::Box) {
    // Each face: a jittered grid over the two axes spanning it
    for (int axis = 0; axis < 3; ++axis) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (const double side : {-1.0, 1.0}) {
        const double u0 = jitter(rng), v0 = jitter(rng);
        for (double a = -0.5 * kBoxSizeM[u] + u0; a < 0.5 * kBoxSizeM[u]; a += kSpacingM) {
          for (double b = -0.5 * kBoxSizeM[v] + v0; b < 0.5 * kBoxSizeM[v]; b += kSpacingM) {
            Eigen::Vector3d p;
            p[axis] = side * 0.5 * kBoxSizeM[axis];
            p[u] = a;
            p[v] = b;
            keep_if_seen(p, side * Eigen::Vector3d::Unit(axis));
          }
        }
      }
    }
  } else {
    // Mantle: rings along the height; caps: a jittered square grid clipped to the disc
    const double dphi = kSpacingM / kCylinderRadiusM;
    const double phi0 = jitter(rng) / kCylinderRadiusM, z0 = jitter(rng);
    for (double z = -0.5 * kCylinderHeightM + z0; z < 0.5 * kCylinderHeightM; z += kSpacingM) {
      for (double phi = phi0; phi < 2.0 * std::numbers::pi; phi += dphi) {
        const Eigen::Vector3d normal(std::cos(phi), std::sin(phi), 0.0);
        keep_if_seen(kCylinderRadiusM * normal + z * Eigen::Vector3d::UnitZ(), normal);
      }
    }
    for (const double side : {-1.0, 1.0}) {
      const double x0 = jitter(rng), y0 = jitter(rng);
      for (double x = -kCylinderRadiusM + x0; x < kCylinderRadiusM; x += kSpacingM) {
        for (double y = -kCylinderRadiusM + y0; y < kCylinderRadiusM; y += kSpacingM) {
          if (x * x + y * y <= kCylinderRadiusM * kCylinderRadiusM) {
            keep_if_seen({x, y, side * 0.5 * kCylinderHeightM}, side * Eigen::Vector3d::UnitZ());
          }
        }
      }
    }
  }
  return points;
}

// One registration problem: the template (object frame) seen at the last known pose, the cloud
// observed after the object moved to T_world_true, and the last known pose as the guess.
struct RegistrationCase {
  PointCloud template_object;
  PointCloud observed_world;
  Pose T_world_true = Pose::Identity();
  Pose guess = Pose::Identity();
};

// A fixed camera looking at an object at its last known pose (the guess), which then turns by
// `angle_rad` about `axis` (through its centre) and shifts by `shift_m` in the world. Both views are
// sampled afresh, with isotropic Gaussian noise of `noise_m`, and voxel-filtered in the world like
// the tracker does.
RegistrationCase make_case(Shape shape, const Eigen::Vector3d& axis, double angle_rad, const Eigen::Vector3d& shift_m,
                           double noise_m, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  RegistrationCase c;
  c.guess = Eigen::Translation3d(0.45, -0.1, 0.78) * Eigen::AngleAxisd(30.0 * kDeg, Eigen::Vector3d::UnitZ());
  c.T_world_true = Eigen::Translation3d(shift_m) * c.guess * Eigen::AngleAxisd(angle_rad, axis.normalized());
  const Eigen::Vector3d eye_world = c.guess * Eigen::Vector3d(0.45, 0.3, 0.4);

  // Sample what the camera sees of the object at a pose, in the world, filtered
  const auto view = [&](const Pose& T_world_object) {
    PointCloud world;
    for (const Eigen::Vector3d& p : sample_visible_surface(shape, T_world_object.inverse() * eye_world, rng)) {
      const Eigen::Vector3d noise_offset_m = noise_m * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
      world.push_back(T_world_object * p + noise_offset_m);
    }
    return voxel_filter(world, kLeafM);
  };
  for (const Eigen::Vector3d& p : view(c.guess)) c.template_object.push_back(c.guess.inverse() * p);
  c.observed_world = view(c.T_world_true);
  return c;
}

// A random case: rotation of up to `max_angle_rad` about a random axis, shift up to `max_shift_m`
RegistrationCase random_case(Shape shape, double max_angle_rad, double max_shift_m, double noise_m, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const Eigen::Vector3d axis(gauss(rng), gauss(rng), gauss(rng));
  const Eigen::Vector3d shift_m = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized() * max_shift_m * unit(rng);
  return make_case(shape, axis, max_angle_rad * (0.5 + 0.5 * unit(rng)), shift_m, noise_m, seed + 1000);
}

// Rotation and translation between an estimate and the truth
struct PoseError {
  double angle_deg;
  double translation_mm;
};
PoseError pose_error(const Pose& estimate, const Pose& truth) {
  return {rotation_angle_rad(estimate.linear(), truth.linear()) / kDeg,
          1e3 * (estimate.translation() - truth.translation()).norm()};
}

// Sets the case's template and aligns its observation from its guess
RegistrationResult run(Registration& registration, const RegistrationCase& c) {
  registration.set_template(c.template_object);
  return registration.align(c.observed_world, c.guess);
}

// Both backends, the project's default first
std::vector<std::unique_ptr<Registration>> backends(const RegistrationSetting& setting = {}) {
  std::vector<std::unique_ptr<Registration>> all;
  all.push_back(make_fast_gicp(setting));
  all.push_back(make_pcl_gicp(setting));
  return all;
}

// ---- back-projection and voxel filter ----

// A depth image of a plane, rendered analytically, back-projects onto the plane
TEST(BackProject, DepthImageOfAPlaneGivesPointsOnThePlane) {
  CameraModel camera;
  camera.K = {600.0, 580.0, 330.25, 228.75, 640, 480};
  camera.T_world_cam = look_at({0.4, -0.3, 0.9}, {0.05, 0.1, 0.0});
  const Eigen::Vector3d normal = Eigen::Vector3d(0.1, -0.2, 1.0).normalized();
  const double offset_m = 0.03;  // plane: normal . x = offset_m

  // Depth of each pixel's ray hit; a mask that leaves out the left half and one hole of no depth
  cv::Mat depth_m(camera.K.height, camera.K.width, CV_32FC1);
  cv::Mat mask(camera.K.height, camera.K.width, CV_8UC1, cv::Scalar(0));
  const Eigen::Vector3d origin = camera.T_world_cam.translation();
  for (int v = 0; v < camera.K.height; ++v) {
    for (int u = 0; u < camera.K.width; ++u) {
      const Eigen::Vector3d ray_world = camera.T_world_cam.linear() * camera.back_project(u, v, 1.0);
      depth_m.at<float>(v, u) = static_cast<float>((offset_m - normal.dot(origin)) / normal.dot(ray_world));
      mask.at<std::uint8_t>(v, u) = u >= camera.K.width / 2 ? 255 : 0;
    }
  }
  depth_m(cv::Rect(400, 200, 10, 10)).setTo(0.0f);
  depth_m.at<float>(100, 500) = std::numeric_limits<float>::quiet_NaN();

  for (const int stride : {1, 3}) {
    const PointCloud points = back_project(depth_m, mask, camera, stride);
    // Expected count: masked pixels on the stride lattice minus the invalid ones
    int expected = 0;
    for (int v = 0; v < camera.K.height; v += stride) {
      for (int u = camera.K.width / 2; u < camera.K.width; ++u) {
        if (u % stride != 0) continue;
        const float d = depth_m.at<float>(v, u);
        expected += std::isfinite(d) && d > 0.0f ? 1 : 0;
      }
    }
    EXPECT_EQ(static_cast<int>(points.size()), expected);
    for (const Eigen::Vector3d& p : points) {
      // On the plane (float depth: ~1e-7 relative), and in front of the camera
      EXPECT_NEAR(normal.dot(p), offset_m, 1e-6);
      EXPECT_GT((camera.T_world_cam.inverse() * p).z(), 0.0);
    }
  }
}

// The points are those of every masked pixel with depth on the stride's lattice from pixel (0, 0),
// row by row, exactly, for masks whose box starts off the lattice, an empty mask and a full one
TEST(BackProject, EveryMaskedPixelOnTheLatticeInRowOrder) {
  CameraModel camera;
  camera.K = {600.0, 580.0, 330.25, 228.75, 640, 480};
  camera.T_world_cam = look_at({0.4, -0.3, 0.9}, {0.05, 0.1, 0.0});
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> depth(0.4f, 1.5f);
  cv::Mat depth_m(camera.K.height, camera.K.width, CV_32FC1);
  for (int v = 0; v < depth_m.rows; ++v)
    for (int u = 0; u < depth_m.cols; ++u) depth_m.at<float>(v, u) = (u * 7 + v * 13) % 29 == 0 ? 0.0f : depth(rng);
  cv::Mat blob(depth_m.size(), CV_8UC1, cv::Scalar(0));
  cv::ellipse(blob, cv::Point(203, 141), cv::Size(37, 51), 20.0, 0.0, 360.0, cv::Scalar(255), cv::FILLED);
  blob(cv::Rect(401, 317, 13, 5)).setTo(1);
  const cv::Mat masks[] = {blob, cv::Mat(depth_m.size(), CV_8UC1, cv::Scalar(0)), cv::Mat(depth_m.size(), CV_8UC1, cv::Scalar(9))};
  for (const cv::Mat& mask : masks) {
    for (const int stride : {1, 2, 3, 4}) {
      PointCloud expected;
      for (int v = 0; v < depth_m.rows; v += stride) {
        for (int u = 0; u < depth_m.cols; u += stride) {
          const float z = depth_m.at<float>(v, u);
          if (mask.at<std::uint8_t>(v, u) != 0 && z > 0.0f) expected.push_back(camera.back_project_world(u, v, z));
        }
      }
      EXPECT_EQ(back_project(depth_m, mask, camera, stride), expected) << "stride " << stride;
    }
  }
}

// A depth image and a mask of different sizes are refused
TEST(BackProject, RejectsMismatchedInputs) {
  const CameraModel camera;
  const cv::Mat depth_m(480, 640, CV_32FC1, cv::Scalar(1.0f));
  EXPECT_THROW(back_project(depth_m, cv::Mat(240, 320, CV_8UC1, cv::Scalar(1)), camera), std::invalid_argument);
  EXPECT_THROW(back_project(depth_m, cv::Mat(480, 640, CV_8UC1, cv::Scalar(1)), camera, 0), std::invalid_argument);
}

// A 2.5 mm lattice of 8 x 8 x 8 points, voxel 5 mm: 4 x 4 x 4 voxels of 2 x 2 x 2 points each,
// each at the mean of its 8 points; the order does not depend on the input's (the sums' rounding
// does); non-finite points are dropped
TEST(VoxelFilter, OnePointPerOccupiedVoxelAtTheCentroid) {
  PointCloud lattice;
  for (int i = 0; i < 8; ++i) {
    for (int j = 0; j < 8; ++j) {
      for (int k = 0; k < 8; ++k) lattice.emplace_back(0.00125 + 0.0025 * i, -0.01875 + 0.0025 * j, 1.00125 + 0.0025 * k);
    }
  }
  lattice.emplace_back(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0);
  const PointCloud filtered = voxel_filter(lattice, 0.005);
  ASSERT_EQ(filtered.size(), 64u);
  for (const Eigen::Vector3d& c : filtered) {
    // Centroid of {0.00125, 0.00375} + 0.005 n along each axis: 0.0025 + 0.005 n (float precision)
    const Eigen::Vector3d voxel = ((c - Eigen::Vector3d(0.0, -0.02, 1.0)) / 0.005).array().floor();
    const Eigen::Vector3d expected = Eigen::Vector3d(0.0025, -0.0175, 1.0025) + 0.005 * voxel;
    EXPECT_LT((c - expected).norm(), 1e-6);
    EXPECT_TRUE((voxel.array() >= 0.0).all() && (voxel.array() < 4.0).all());
  }
  std::mt19937_64 rng(3);
  std::shuffle(lattice.begin(), lattice.end(), rng);
  const PointCloud shuffled = voxel_filter(lattice, 0.005);
  ASSERT_EQ(shuffled.size(), filtered.size());
  for (std::size_t i = 0; i < filtered.size(); ++i) EXPECT_LT((shuffled[i] - filtered[i]).norm(), 1e-6);
}

// Hand-placed points: 3 in one voxel, 2 in a second, 1 alone in a third far away
TEST(VoxelFilter, CountsAndCentroidsMatchAHandComputation) {
  const PointCloud points = {{0.001, 0.001, 0.001}, {0.002, 0.004, 0.001}, {0.003, 0.001, 0.004},
                             {0.012, 0.001, 0.001}, {0.014, 0.003, 0.003}, {-0.5, 2.0, 3.0}};
  const PointCloud filtered = voxel_filter(points, 0.005);
  ASSERT_EQ(filtered.size(), 3u);
  const auto has = [&](const Eigen::Vector3d& expected) {
    return std::any_of(filtered.begin(), filtered.end(), [&](const Eigen::Vector3d& c) { return (c - expected).norm() < 1e-6; });
  };
  EXPECT_TRUE(has({0.002, 0.002, 0.002}));
  EXPECT_TRUE(has({0.013, 0.002, 0.002}));
  EXPECT_TRUE(has({-0.5, 2.0, 3.0}));
  EXPECT_THROW(voxel_filter(points, 0.0), std::invalid_argument);
}

// A tiny leaf over a large extent overflows PCL's 32-bit voxel indices; the filter still filters
TEST(VoxelFilter, HandlesExtentsBeyondPclsVoxelIndexRange) {
  PointCloud points;
  for (int i = 0; i < 50; ++i) {
    points.emplace_back(20.0 * i, 0.0, 0.0);
    points.emplace_back(20.0 * i + 1e-5, 0.0, 0.0);
  }
  points.emplace_back(0.0, 30.0, 30.0);
  EXPECT_EQ(voxel_filter(points, 1e-4).size(), 51u);
}

// The k nearest of every point as sorting all points by (squared distance, index) gives them
std::vector<std::vector<int>> nearest_by_sorting(const PointCloud& points, int k) {
  std::vector<std::vector<int>> nearest(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    std::vector<std::pair<double, int>> all;
    for (std::size_t j = 0; j < points.size(); ++j) all.emplace_back((points[j] - points[i]).squaredNorm(), static_cast<int>(j));
    std::sort(all.begin(), all.end());
    for (std::size_t n = 0; n < std::min(all.size(), static_cast<std::size_t>(k)); ++n) nearest[i].push_back(all[n].second);
  }
  return nearest;
}

TEST(NearestNeighbours, AreThoseOfSortingEveryPointNearestFirstTiesByIndex) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::vector<PointCloud> clouds;
  PointCloud random;  // a noisy surface patch
  for (int i = 0; i < 600; ++i) random.emplace_back(0.05 * unit(rng), 0.05 * unit(rng), 0.001 * unit(rng));
  clouds.push_back(random);
  PointCloud lattice;  // equal distances everywhere: the ties decide
  for (int x = 0; x < 9; ++x) {
    for (int y = 0; y < 9; ++y) {
      for (int z = 0; z < 3; ++z) lattice.emplace_back(0.005 * x, 0.005 * y, 0.005 * z);
    }
  }
  clouds.push_back(lattice);
  PointCloud spread = random;  // one point far off: a coarse grid, most cells empty
  spread.emplace_back(3.0, -2.0, 1.0);
  spread.push_back(random[7]);  // and a point twice
  clouds.push_back(spread);
  clouds.push_back(PointCloud(random.begin(), random.begin() + 4));  // fewer points than k
  clouds.push_back(PointCloud(5, Eigen::Vector3d(0.1, 0.2, 0.3)));   // all in one place
  for (const PointCloud& cloud : clouds) {
    for (const int k : {1, 3, 10, 27}) {
      EXPECT_EQ(nearest_neighbours(cloud, k), nearest_by_sorting(cloud, k)) << cloud.size() << " points, k " << k;
    }
  }
  EXPECT_TRUE(nearest_neighbours({}, 10).empty());
  PointCloud bad = random;
  bad[3].y() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(nearest_neighbours(bad, 10), std::invalid_argument);
}

// ---- registration ----

// The synthetic views look like the tracker's: ~1k points after the filter, and a guess that is off
TEST(Registration, SyntheticBoxViewsAreRealistic) {
  const RegistrationCase c = make_case(Shape::Box, Eigen::Vector3d::UnitX(), 5.0 * kDeg, {0.01, 0.0, 0.0}, 0.0, 1);
  EXPECT_GT(c.template_object.size(), 700u);
  EXPECT_LT(c.template_object.size(), 1600u);
  EXPECT_GT(c.observed_world.size(), 700u);
  const PoseError offset = pose_error(c.guess, c.T_world_true);
  EXPECT_NEAR(offset.angle_deg, 5.0, 1e-9);
  EXPECT_NEAR(offset.translation_mm, 10.0, 1e-6);
}

// Known motions of the box (10-15 degrees about random axes, up to 2 cm) are recovered by both
// backends, noise-free to 1 mm and with 1 mm noise to 2 mm, both within 2.5 degrees; the two
// backends agree within 1 mm and 1 degree
TEST(Registration, BothBackendsRecoverKnownBoxMotions) {
  for (const double noise_m : {0.0, 0.001}) {
    for (unsigned seed = 1; seed <= 6; ++seed) {
      const RegistrationCase c = random_case(Shape::Box, 15.0 * kDeg, 0.02, noise_m, seed);
      std::vector<Pose> estimates;
      for (const auto& backend : backends()) {
        const RegistrationResult r = run(*backend, c);
        const PoseError e = pose_error(r.T_world_template, c.T_world_true);
        SCOPED_TRACE(backend->name() + " noise " + std::to_string(noise_m) + " seed " + std::to_string(seed));
        EXPECT_TRUE(r.converged);
        EXPECT_LT(e.angle_deg, 2.5);
        EXPECT_LT(e.translation_mm, noise_m > 0.0 ? 2.0 : 1.0);
        EXPECT_GT(r.inlier_ratio, 0.95);
        EXPECT_LT(r.rmse_m, 0.004);
        estimates.push_back(r.T_world_template);
      }
      const PoseError between = pose_error(estimates[0], estimates[1]);
      EXPECT_LT(between.angle_deg, 1.0) << "seed " << seed;
      EXPECT_LT(between.translation_mm, 1.0) << "seed " << seed;
    }
  }
}

// An occluder hides the lower 40% of the observed box: the fit still converges to the true pose
TEST(Registration, PartialOverlapStillConverges) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    RegistrationCase c = random_case(Shape::Box, 10.0 * kDeg, 0.015, 0.0, 20 + seed);
    std::vector<double> heights_m;
    for (const Eigen::Vector3d& p : c.observed_world) heights_m.push_back((c.T_world_true.inverse() * p).z());
    std::nth_element(heights_m.begin(), heights_m.begin() + heights_m.size() * 4 / 10, heights_m.end());
    const double cut_m = heights_m[heights_m.size() * 4 / 10];
    const std::size_t before = c.observed_world.size();
    std::erase_if(c.observed_world, [&](const Eigen::Vector3d& p) { return (c.T_world_true.inverse() * p).z() < cut_m; });
    ASSERT_NEAR(static_cast<double>(c.observed_world.size()) / before, 0.6, 0.02);
    for (const auto& backend : backends()) {
      const RegistrationResult r = run(*backend, c);
      const PoseError e = pose_error(r.T_world_template, c.T_world_true);
      SCOPED_TRACE(backend->name() + " seed " + std::to_string(seed));
      EXPECT_TRUE(r.converged);
      EXPECT_LT(e.angle_deg, 2.5);
      EXPECT_LT(e.translation_mm, 1.5);
    }
  }
}

// Pairing both ways (each template point with its nearest observed point too) cancels most of the
// one-way pairing's sampling bias: over 40 box view pairs (5-10 degrees about a random axis, up to
// 1 cm, 1 mm noise) the median position error of the box centre falls by at least a third, the
// rotation's is no worse (10 %), and every pair is recovered (2 mm, 2.5 degrees)
TEST(Registration, PairingBothWaysCutsTheBoxViewsPositionError) {
  RegistrationSetting both_ways;
  both_ways.pair_both_ways = true;
  const std::unique_ptr<Registration> one = make_fast_gicp(), both = make_fast_gicp(both_ways);
  std::vector<double> one_mm, both_mm, one_deg, both_deg;
  for (unsigned seed = 1; seed <= 40; ++seed) {
    const RegistrationCase c = random_case(Shape::Box, 10.0 * kDeg, 0.01, 0.001, 300 + seed);
    const RegistrationResult r1 = run(*one, c), r2 = run(*both, c);
    const PoseError e1 = pose_error(r1.T_world_template, c.T_world_true), e2 = pose_error(r2.T_world_template, c.T_world_true);
    SCOPED_TRACE("seed " + std::to_string(seed));
    EXPECT_TRUE(r2.converged);
    EXPECT_LT(e2.translation_mm, 2.0);
    EXPECT_LT(e2.angle_deg, 2.5);
    one_mm.push_back(e1.translation_mm);
    both_mm.push_back(e2.translation_mm);
    one_deg.push_back(e1.angle_deg);
    both_deg.push_back(e2.angle_deg);
  }
  const auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  RecordProperty("one_way_mm", std::to_string(median(one_mm)));
  RecordProperty("both_ways_mm", std::to_string(median(both_mm)));
  RecordProperty("one_way_deg", std::to_string(median(one_deg)));
  RecordProperty("both_ways_deg", std::to_string(median(both_deg)));
  EXPECT_LT(median(both_mm), (2.0 / 3.0) * median(one_mm));
  EXPECT_LT(median(both_deg), 1.1 * median(one_deg));
}

// The cylinder's spin about its own axis is unobservable: its axis and centre are recovered
TEST(Registration, CylinderAxisAndCentreAreRecovered) {
  for (unsigned seed = 1; seed <= 3; ++seed) {
    const RegistrationCase c = random_case(Shape::Cylinder, 12.0 * kDeg, 0.02, 0.001, 40 + seed);
    for (const auto& backend : backends()) {
      const RegistrationResult r = run(*backend, c);
      SCOPED_TRACE(backend->name() + " seed " + std::to_string(seed));
      const Eigen::Vector3d axis = r.T_world_template.linear().col(2);
      const Eigen::Vector3d true_axis = c.T_world_true.linear().col(2);
      EXPECT_LT(std::acos(std::min(1.0, axis.dot(true_axis))) / kDeg, 2.5);
      EXPECT_LT(1e3 * (r.T_world_template.translation() - c.T_world_true.translation()).norm(), 2.0);
      EXPECT_GT(r.inlier_ratio, 0.95);
    }
  }
}

// Inliers and RMS distance by brute force: each observed point's nearest template point
struct InlierStats {
  int inliers = 0;
  double rmse_m = 0.0;
};
InlierStats brute_force_stats(const RegistrationCase& c, const Pose& T_world_template) {
  InlierStats stats;
  double sum2 = 0.0;
  const double max2 = std::pow(RegistrationSetting{}.max_correspondence_distance_m, 2);
  for (const Eigen::Vector3d& p : c.observed_world) {
    const Eigen::Vector3d q = T_world_template.inverse() * p;
    double best2 = std::numeric_limits<double>::infinity();
    for (const Eigen::Vector3d& t : c.template_object) best2 = std::min(best2, (t - q).squaredNorm());
    if (best2 <= max2) {
      ++stats.inliers;
      sum2 += best2;
    }
  }
  stats.rmse_m = std::sqrt(sum2 / stats.inliers);
  return stats;
}

// Reported inliers and RMS distance equal a brute-force count at the returned pose
TEST(Registration, InlierStatisticsMatchBruteForce) {
  const RegistrationCase c = random_case(Shape::Box, 15.0 * kDeg, 0.02, 0.001, 7);
  for (const auto& backend : backends()) {
    SCOPED_TRACE(backend->name());
    const RegistrationResult r = run(*backend, c);
    const InlierStats expected = brute_force_stats(c, r.T_world_template);
    EXPECT_NEAR(r.num_inliers, expected.inliers, 1);  // PCL's float kd-tree may flip a pair at the boundary
    EXPECT_NEAR(r.inlier_ratio, static_cast<double>(r.num_inliers) / c.observed_world.size(), 1e-12);
    EXPECT_NEAR(r.rmse_m, expected.rmse_m, 1e-6);
  }
}

// The fast backend's nearest-point lookup is exact also far from the optimum: with no iterations it
// reports the statistics of the guess, here up to 20 degrees and 3 cm off
TEST(Registration, FastLookupIsExactAwayFromTheOptimum) {
  const RegistrationCase c = random_case(Shape::Box, 10.0 * kDeg, 0.01, 0.001, 8);
  RegistrationSetting no_iterations;
  no_iterations.max_iterations = 0;
  const std::unique_ptr<Registration> fast = make_fast_gicp(no_iterations);
  fast->set_template(c.template_object);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (int trial = 0; trial < 8; ++trial) {
    const Eigen::Vector3d axis(unit(rng), unit(rng), unit(rng));
    const Pose guess = Eigen::Translation3d(0.03 / std::sqrt(3.0) * Eigen::Vector3d(unit(rng), unit(rng), unit(rng))) *
                       c.T_world_true * Eigen::AngleAxisd(20.0 * kDeg * unit(rng), axis.normalized());
    const RegistrationResult r = fast->align(c.observed_world, guess);
    const InlierStats expected = brute_force_stats(c, guess);
    EXPECT_FALSE(r.converged);
    EXPECT_TRUE(r.T_world_template.isApprox(guess, 1e-12));
    EXPECT_EQ(r.num_inliers, expected.inliers) << "trial " << trial;
    EXPECT_NEAR(r.rmse_m, expected.rmse_m, 1e-12) << "trial " << trial;
  }
}

// Too few points: no crash, the guess comes back unconverged
TEST(Registration, DegenerateInputsReturnTheGuess) {
  const RegistrationCase c = make_case(Shape::Box, Eigen::Vector3d::UnitX(), 5.0 * kDeg, {0.01, 0.0, 0.0}, 0.0, 2);
  for (const auto& backend : backends()) {
    SCOPED_TRACE(backend->name());
    backend->set_template(c.template_object);
    const RegistrationResult empty = backend->align({}, c.guess);
    EXPECT_FALSE(empty.converged);
    EXPECT_TRUE(empty.T_world_template.isApprox(c.guess));
    backend->set_template(PointCloud(c.template_object.begin(), c.template_object.begin() + 3));
    const RegistrationResult tiny = backend->align(c.observed_world, c.guess);
    EXPECT_FALSE(tiny.converged);
    EXPECT_TRUE(tiny.T_world_template.isApprox(c.guess));
  }
}

// Non-finite observed points are ignored (they count as observed points without a partner)
TEST(Registration, NonFiniteObservedPointsAreIgnored) {
  const RegistrationCase c = random_case(Shape::Box, 10.0 * kDeg, 0.01, 0.0, 3);
  PointCloud with_nan = c.observed_world;
  for (std::size_t i = 0; i < with_nan.size(); i += 50) with_nan.insert(with_nan.begin() + i, Eigen::Vector3d::Constant(std::nan("")));
  const PointCloud all_nan(20, Eigen::Vector3d::Constant(std::nan("")));
  for (const auto& backend : backends()) {
    SCOPED_TRACE(backend->name());
    backend->set_template(c.template_object);
    const RegistrationResult clean = backend->align(c.observed_world, c.guess);
    const RegistrationResult dirty = backend->align(with_nan, c.guess);
    EXPECT_TRUE(dirty.converged);
    EXPECT_TRUE(dirty.T_world_template.isApprox(clean.T_world_template, 1e-9));
    EXPECT_EQ(dirty.num_inliers, clean.num_inliers);
    EXPECT_NEAR(dirty.inlier_ratio, static_cast<double>(clean.num_inliers) / with_nan.size(), 1e-12);
    const RegistrationResult none = backend->align(all_nan, c.guess);
    EXPECT_FALSE(none.converged);
    EXPECT_TRUE(none.T_world_template.isApprox(c.guess));
  }
}

}  // namespace
}  // namespace thorgrasp::perception
