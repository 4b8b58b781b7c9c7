#include "physics/renderer.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <stdexcept>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <span>
#include <vector>

namespace thorgrasp::physics {
namespace {

using perception::CameraModel;

constexpr double kDeg = std::numbers::pi / 180.0;

// A camera with distinct fx, fy and an off-centre principal point, so that axis mix-ups show
CameraModel test_camera(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  CameraModel camera;
  camera.K = {600.0, 580.0, 330.25, 228.75, 640, 480};
  camera.T_world_cam = perception::look_at(eye, target);
  camera.min_range_m = 0.1;
  camera.max_range_m = 10.0;
  return camera;
}

// Camera-frame ray through pixel (u, v), scaled to z = 1
Eigen::Vector3d pixel_ray_cam(const CameraModel& camera, double u, double v) {
  return camera.back_project(u, v, 1.0);
}

// Depth (camera z) where the ray through pixel (u, v) meets the world plane n . p = d
double ray_plane_depth(const CameraModel& camera, double u, double v, const Eigen::Vector3d& n_world, double d) {
  const Eigen::Vector3d origin = camera.T_world_cam.translation();
  const Eigen::Vector3d dir = camera.T_world_cam.linear() * pixel_ray_cam(camera, u, v);
  return (d - n_world.dot(origin)) / n_world.dot(dir);
}

// The ground plane z = 0 as the top face of a thin 20 m box
class RendererTest : public ::testing::Test {
 protected:
  void SetUp() override { plane_mesh_ = renderer_.add_mesh(make_box({20.0, 20.0, 0.02})); }

  DrawItem plane_item(std::int32_t id = 1) const {
    DrawItem item;
    item.mesh = plane_mesh_;
    item.T_world_item.translation() = Eigen::Vector3d(0.0, 0.0, -0.01);
    item.material.color_rgb = {0.6f, 0.6f, 0.6f};
    item.segment_id = id;
    return item;
  }

  Renderer renderer_;
  int plane_mesh_ = -1;
  Light light_;
};

// Straight down from 1 m: every pixel is the plane at depth 1 m
TEST_F(RendererTest, PlaneFromAboveHasExactDepthEverywhere) {
  const CameraModel camera = test_camera({0.0, 0.0, 1.0}, {0.0, 0.0, 0.0});
  const DrawItem items[] = {plane_item(5)};
  const RenderOutput out = renderer_.render(camera, items, light_, 12.5);

  ASSERT_EQ(out.frame.depth_m.type(), CV_32FC1);
  ASSERT_EQ(out.frame.rgb.type(), CV_8UC3);
  ASSERT_EQ(out.segmentation.type(), CV_32SC1);
  ASSERT_EQ(out.frame.depth_m.size(), cv::Size(640, 480));
  EXPECT_DOUBLE_EQ(out.frame.stamp_s, 12.5);
  EXPECT_EQ(out.frame.camera.K.fx, camera.K.fx);
  double min_m = 0.0;
  double max_m = 0.0;
  cv::minMaxLoc(out.frame.depth_m, &min_m, &max_m);
  EXPECT_NEAR(min_m, 1.0, 1e-3);
  EXPECT_NEAR(max_m, 1.0, 1e-3);
  EXPECT_EQ(cv::countNonZero(out.segmentation != 5), 0);
}

// Tilted cameras: every pixel's depth is the analytic ray-plane intersection. At 60 degrees the depth
// changes by ~4 mm per pixel at the top of the image, so this also pins the pixel-centre convention
// to a fraction of a pixel
TEST_F(RendererTest, TiltedCameraDepthMatchesRayPlaneIntersection) {
  for (const double tilt_deg : {30.0, 60.0}) {
    const Eigen::Vector3d eye(0.1, -0.2, 0.9);
    const Eigen::Vector3d forward(std::sin(tilt_deg * kDeg) * std::cos(0.3), std::sin(tilt_deg * kDeg) * std::sin(0.3),
                                  -std::cos(tilt_deg * kDeg));
    const CameraModel camera = test_camera(eye, eye + forward);
    const DrawItem items[] = {plane_item()};
    const RenderOutput out = renderer_.render(camera, items, light_);

    double worst_m = 0.0;
    for (int v = 0; v < camera.K.height; ++v) {
      for (int u = 0; u < camera.K.width; ++u) {
        const double expected_m = ray_plane_depth(camera, u, v, Eigen::Vector3d::UnitZ(), 0.0);
        worst_m = std::max(worst_m, std::abs(out.frame.depth_m.at<float>(v, u) - expected_m));
      }
    }
    EXPECT_LT(worst_m, 1e-3) << "tilt " << tilt_deg << " deg";
  }
}

// A box of known size and pose: the top face centre pixel has the analytic depth, every box pixel
// back-projects onto one of its faces, and plane pixels back-project onto the plane
TEST_F(RendererTest, BoxPixelsBackProjectOntoItsFaces) {
  const Eigen::Vector3d size_m(0.2, 0.12, 0.08);
  const Eigen::Vector3d half_m = 0.5 * size_m;
  Eigen::Isometry3d T_world_box = Eigen::Isometry3d::Identity();
  T_world_box.linear() = Eigen::AngleAxisd(25.0 * kDeg, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_world_box.translation() = Eigen::Vector3d(0.05, -0.03, half_m.z());
  DrawItem box;
  box.mesh = renderer_.add_mesh(make_box(size_m));
  box.T_world_item = T_world_box;
  box.segment_id = 4;
  const CameraModel camera = test_camera({0.5, -0.4, 0.7}, T_world_box.translation());
  const DrawItem items[] = {plane_item(1), box};
  const RenderOutput out = renderer_.render(camera, items, light_);

  // Pixel nearest to the projected top-face centre: depth of its ray on the top-face plane
  const Eigen::Vector3d top_centre = T_world_box * Eigen::Vector3d(0.0, 0.0, half_m.z());
  const Eigen::Vector2d uv = camera.project_world(top_centre);
  const int u = static_cast<int>(std::lround(uv.x()));
  const int v = static_cast<int>(std::lround(uv.y()));
  EXPECT_EQ(out.segmentation.at<std::int32_t>(v, u), 4);
  EXPECT_NEAR(out.frame.depth_m.at<float>(v, u), ray_plane_depth(camera, u, v, Eigen::Vector3d::UnitZ(), size_m.z()),
              1e-3);

  // Every box pixel lies on a face plane (< 1 mm) and inside that face's rectangle (< 1.5 mm)
  int box_pixels = 0;
  int plane_pixels = 0;
  for (int r = 0; r < camera.K.height; ++r) {
    for (int c = 0; c < camera.K.width; ++c) {
      const float depth_m = out.frame.depth_m.at<float>(r, c);
      const std::int32_t id = out.segmentation.at<std::int32_t>(r, c);
      ASSERT_GT(depth_m, 0.0f);
      const Eigen::Vector3d p_world = camera.back_project_world(c, r, depth_m);
      if (id == 1) {
        ++plane_pixels;
        ASSERT_NEAR(p_world.z(), 0.0, 1e-3);
        continue;
      }
      ASSERT_EQ(id, 4);
      ++box_pixels;
      const Eigen::Vector3d q = T_world_box.inverse() * p_world;
      int face_axis = 0;
      double face_distance_m = 1e9;
      for (int a = 0; a < 3; ++a) {
        const double d = std::abs(std::abs(q[a]) - half_m[a]);
        if (d < face_distance_m) {
          face_distance_m = d;
          face_axis = a;
        }
      }
      ASSERT_LT(face_distance_m, 1e-3) << "pixel " << c << "," << r;
      for (int a = 0; a < 3; ++a) {
        if (a != face_axis) {
          ASSERT_LT(std::abs(q[a]), half_m[a] + 1.5e-3) << "pixel " << c << "," << r;
        }
      }
    }
  }
  EXPECT_GT(box_pixels, 5000);
  EXPECT_GT(plane_pixels, 5000);
}

// Two boxes with ids 3 and 7, no background: ids at their projected centres, 0 and no depth elsewhere;
// the red matte box is red and the blue one blue in BGR order
TEST_F(RendererTest, SegmentationIdsAndColoursMatchTheObjects) {
  const int box_mesh = renderer_.add_mesh(make_box({0.1, 0.1, 0.1}));
  DrawItem red;
  red.mesh = box_mesh;
  red.T_world_item.translation() = Eigen::Vector3d(-0.12, 0.05, 0.05);
  red.material.color_rgb = {0.9f, 0.1f, 0.1f};
  red.segment_id = 3;
  DrawItem blue = red;
  blue.T_world_item.translation() = Eigen::Vector3d(0.15, -0.04, 0.05);
  blue.T_world_item.linear() = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  blue.material.color_rgb = {0.1f, 0.2f, 0.9f};
  blue.segment_id = 7;
  const CameraModel camera = test_camera({0.05, -0.35, 0.8}, {0.0, 0.0, 0.0});
  const DrawItem items[] = {red, blue};
  const RenderOutput out = renderer_.render(camera, items, light_);

  // Ids at the projected centres
  for (const DrawItem& item : items) {
    const Eigen::Vector2d uv = camera.project_world(item.T_world_item.translation());
    EXPECT_EQ(out.segmentation.at<std::int32_t>(std::lround(uv.y()), std::lround(uv.x())), item.segment_id);
  }

  // Background: id 0, depth 0, black; only ids 0, 3, 7 occur
  EXPECT_EQ(out.segmentation.at<std::int32_t>(0, 0), 0);
  EXPECT_EQ(out.frame.depth_m.at<float>(0, 0), 0.0f);
  EXPECT_EQ(out.frame.rgb.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 0));
  const cv::Mat others = (out.segmentation != 0) & (out.segmentation != 3) & (out.segmentation != 7);
  EXPECT_EQ(cv::countNonZero(others), 0);
  EXPECT_EQ(cv::countNonZero((out.segmentation == 0) != (out.frame.depth_m == 0.0f)), 0);

  // Colours per object (BGR): red box R > G, B; blue box B > R, G
  int red_pixels = 0;
  int blue_pixels = 0;
  for (int r = 0; r < camera.K.height; ++r) {
    for (int c = 0; c < camera.K.width; ++c) {
      const cv::Vec3b bgr = out.frame.rgb.at<cv::Vec3b>(r, c);
      const std::int32_t id = out.segmentation.at<std::int32_t>(r, c);
      if (id == 3) {
        ++red_pixels;
        ASSERT_GT(bgr[2], bgr[1] + 20);
        ASSERT_GT(bgr[2], bgr[0] + 20);
      } else if (id == 7) {
        ++blue_pixels;
        ASSERT_GT(bgr[0], bgr[1]);
        ASSERT_GT(bgr[0], bgr[2]);
      }
    }
  }
  EXPECT_GT(red_pixels, 1000);
  EXPECT_GT(blue_pixels, 1000);
}

// Surfaces nearer than min_range or farther than max_range return depth 0 but still show in colour
// and in the segmentation
TEST_F(RendererTest, PixelsOutsideTheRangeReturnNoDepth) {
  DrawItem box;
  box.mesh = renderer_.add_mesh(make_box({0.2, 0.2, 0.5}));
  box.T_world_item.translation() = Eigen::Vector3d(0.0, 0.0, 0.25);
  box.segment_id = 2;
  const DrawItem items[] = {plane_item(1), box};
  CameraModel camera = test_camera({0.0, 0.0, 1.0}, {0.0, 0.0, 0.0});
  const cv::Point centre(320, 228);
  const cv::Point corner(5, 5);

  // Box top at 0.5 m is nearer than min_range 0.6 m; the plane at 1 m is in range
  camera.min_range_m = 0.6;
  RenderOutput out = renderer_.render(camera, items, light_);
  EXPECT_EQ(out.segmentation.at<std::int32_t>(centre), 2);
  EXPECT_EQ(out.frame.depth_m.at<float>(centre), 0.0f);
  EXPECT_GT(cv::sum(out.frame.rgb.at<cv::Vec3b>(centre))[0], 0.0);
  EXPECT_NEAR(out.frame.depth_m.at<float>(corner), 1.0, 1e-3);
  const cv::Mat near_box = out.segmentation == 2;
  EXPECT_EQ(cv::countNonZero(out.frame.depth_m == 0.0f), cv::countNonZero(near_box));

  // The plane at 1 m is farther than max_range 0.8 m; the box is in range
  camera.min_range_m = 0.1;
  camera.max_range_m = 0.8;
  out = renderer_.render(camera, items, light_);
  EXPECT_NEAR(out.frame.depth_m.at<float>(centre), 0.5, 1e-3);
  EXPECT_EQ(out.frame.depth_m.at<float>(corner), 0.0f);
  EXPECT_EQ(out.segmentation.at<std::int32_t>(corner), 1);
  EXPECT_EQ(cv::countNonZero(out.frame.depth_m == 0.0f), cv::countNonZero(out.segmentation == 1));
}

// Brightness (sum of channels) of a pixel
int brightness(const cv::Mat& bgr, int r, int c) {
  const cv::Vec3b p = bgr.at<cv::Vec3b>(r, c);
  return p[0] + p[1] + p[2];
}

// A reflective sphere shows a highlight far brighter than anything on an identical matte one, centred
// where the sphere's normal bisects the directions to the light and to the camera
TEST_F(RendererTest, ReflectiveSphereHasAHighlightWhereTheMirrorAngleIs) {
  const double radius_m = 0.06;
  const int sphere_mesh = renderer_.add_mesh(make_sphere(radius_m, 64));
  DrawItem matte;
  matte.mesh = sphere_mesh;
  matte.T_world_item.translation() = Eigen::Vector3d(-0.1, 0.0, radius_m);
  matte.material.color_rgb = {0.4f, 0.4f, 0.45f};
  matte.segment_id = 1;
  DrawItem shiny = matte;
  shiny.T_world_item.translation() = Eigen::Vector3d(0.1, 0.0, radius_m);
  shiny.material.surface = Surface::Reflective;
  shiny.segment_id = 2;
  const Eigen::Vector3d eye(0.0, -0.5, 0.45);
  const CameraModel camera = test_camera(eye, {0.0, 0.0, radius_m});
  const DrawItem items[] = {matte, shiny};
  const RenderOutput out = renderer_.render(camera, items, light_);

  // Brightest pixel of each sphere, and the centroid of the shiny sphere's near-brightest pixels
  int matte_max = 0;
  int shiny_max = 0;
  for (int r = 0; r < camera.K.height; ++r) {
    for (int c = 0; c < camera.K.width; ++c) {
      const std::int32_t id = out.segmentation.at<std::int32_t>(r, c);
      if (id == 1) matte_max = std::max(matte_max, brightness(out.frame.rgb, r, c));
      if (id == 2) shiny_max = std::max(shiny_max, brightness(out.frame.rgb, r, c));
    }
  }
  EXPECT_GT(shiny_max, matte_max + 150);
  Eigen::Vector2d centroid = Eigen::Vector2d::Zero();
  int count = 0;
  for (int r = 0; r < camera.K.height; ++r) {
    for (int c = 0; c < camera.K.width; ++c) {
      if (out.segmentation.at<std::int32_t>(r, c) == 2 && brightness(out.frame.rgb, r, c) >= shiny_max - 6) {
        centroid += Eigen::Vector2d(c, r);
        ++count;
      }
    }
  }
  ASSERT_GT(count, 0);
  centroid /= count;

  // Analytic mirror point: the normal n that bisects the light and the view from c + r n
  const Eigen::Vector3d centre = shiny.T_world_item.translation();
  const Eigen::Vector3d to_light = -light_.direction_world.normalized();
  Eigen::Vector3d n = (to_light + (eye - centre).normalized()).normalized();
  for (int i = 0; i < 20; ++i) n = (to_light + (eye - (centre + radius_m * n)).normalized()).normalized();
  const Eigen::Vector2d expected = camera.project_world(centre + radius_m * n);
  EXPECT_LT((centroid - expected).norm(), 4.0) << "centroid " << centroid.transpose() << " expected "
                                               << expected.transpose();
}

// Per-axis scale equals a mesh built at that size, normals included: a unit sphere scaled to an
// ellipsoid renders like an ellipsoid mesh with correctly transformed normals
TEST_F(RendererTest, ItemScaleMatchesAPreScaledMesh) {
  const Eigen::Vector3d scale(0.12, 0.06, 0.04);
  const TriangleMesh unit = make_sphere(1.0, 48);
  TriangleMesh ellipsoid = unit;
  for (std::size_t i = 0; i < unit.positions.size(); ++i) {
    ellipsoid.positions[i] = unit.positions[i].cwiseProduct(scale.cast<float>());
    ellipsoid.normals[i] = unit.normals[i].cwiseQuotient(scale.cast<float>()).normalized();
  }
  DrawItem scaled;
  scaled.mesh = renderer_.add_mesh(unit);
  scaled.scale = scale;
  scaled.T_world_item.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, 2.0, 3.0).normalized()).toRotationMatrix();
  scaled.T_world_item.translation() = Eigen::Vector3d(0.02, 0.01, 0.05);
  scaled.segment_id = 9;
  DrawItem prescaled = scaled;
  prescaled.mesh = renderer_.add_mesh(ellipsoid);
  prescaled.scale = Eigen::Vector3d::Ones();
  const CameraModel camera = test_camera({0.3, -0.3, 0.4}, {0.0, 0.0, 0.05});

  const DrawItem first[] = {scaled};
  const DrawItem second[] = {prescaled};
  const RenderOutput a = renderer_.render(camera, first, light_);
  const RenderOutput b = renderer_.render(camera, second, light_);
  EXPECT_GT(cv::countNonZero(a.segmentation == 9), 5000);
  EXPECT_LE(cv::countNonZero(a.segmentation != b.segmentation), 20);
  const cv::Mat both = (a.segmentation == 9) & (b.segmentation == 9);
  double worst_depth_m = 0.0;
  cv::minMaxLoc(cv::abs(a.frame.depth_m - b.frame.depth_m), nullptr, &worst_depth_m, nullptr, nullptr, both);
  EXPECT_LT(worst_depth_m, 1e-5);
  cv::Mat colour_diff;
  cv::absdiff(a.frame.rgb, b.frame.rgb, colour_diff);
  // Shading agrees to 2 levels except on a handful of grazing silhouette pixels
  cv::Mat colour_diff_masked;
  colour_diff.copyTo(colour_diff_masked, both);
  const int differing = cv::countNonZero(colour_diff_masked.reshape(1) > 2);
  EXPECT_LE(differing, cv::countNonZero(both) / 1000);
}

// A texture is multiplied with the colour; uv (0, 0) is the image's bottom-left corner: on the box's
// +z face u runs along +x and v along +y
TEST_F(RendererTest, TextureQuadrantsLandWhereTheUvsSay) {
  cv::Mat texture(64, 64, CV_8UC3);
  texture(cv::Rect(0, 0, 32, 32)).setTo(cv::Scalar(0, 0, 255));     // top-left red
  texture(cv::Rect(32, 0, 32, 32)).setTo(cv::Scalar(0, 255, 0));    // top-right green
  texture(cv::Rect(0, 32, 32, 32)).setTo(cv::Scalar(255, 0, 0));    // bottom-left blue
  texture(cv::Rect(32, 32, 32, 32)).setTo(cv::Scalar(0, 255, 255)); // bottom-right yellow
  DrawItem box;
  box.mesh = renderer_.add_mesh(make_box({0.2, 0.2, 0.05}));
  box.T_world_item.translation() = Eigen::Vector3d(0.0, 0.0, 0.025);
  box.material.color_rgb = {1.0f, 1.0f, 1.0f};
  box.material.texture = renderer_.add_texture(texture);
  box.segment_id = 1;
  const CameraModel camera = test_camera({0.0, 0.0, 0.6}, {0.0, 0.0, 0.0});
  const DrawItem items[] = {box};
  const RenderOutput out = renderer_.render(camera, items, light_);

  // Dominant channel at each quadrant's centre on the top face (BGR indices)
  const auto dominant = [&](double x, double y) {
    const Eigen::Vector2d uv = camera.project_world({x, y, 0.05});
    const cv::Vec3b p = out.frame.rgb.at<cv::Vec3b>(std::lround(uv.y()), std::lround(uv.x()));
    return p;
  };
  const cv::Vec3b top_left = dominant(-0.05, 0.05);
  EXPECT_GT(top_left[2], top_left[1] + 50);
  EXPECT_GT(top_left[2], top_left[0] + 50);
  const cv::Vec3b top_right = dominant(0.05, 0.05);
  EXPECT_GT(top_right[1], top_right[0] + 50);
  EXPECT_GT(top_right[1], top_right[2] + 50);
  const cv::Vec3b bottom_left = dominant(-0.05, -0.05);
  EXPECT_GT(bottom_left[0], bottom_left[1] + 50);
  EXPECT_GT(bottom_left[0], bottom_left[2] + 50);
  const cv::Vec3b bottom_right = dominant(0.05, -0.05);
  EXPECT_GT(bottom_right[1], bottom_right[0] + 50);
  EXPECT_GT(bottom_right[2], bottom_right[0] + 50);
}

// Several resolutions (framebuffers cached per size) and a second renderer that comes and goes
TEST_F(RendererTest, ResolutionsAndRenderersCoexist) {
  const DrawItem items[] = {plane_item()};
  CameraModel small = test_camera({0.0, 0.0, 0.7}, {0.0, 0.0, 0.0});
  small.K = {300.0, 300.0, 159.5, 119.5, 320, 240};
  const CameraModel large = test_camera({0.0, 0.0, 1.0}, {0.0, 0.0, 0.0});
  {
    Renderer other;
    const DrawItem other_items[] = {DrawItem{other.add_mesh(make_box({5.0, 5.0, 0.01})), Eigen::Isometry3d::Identity(),
                                             Eigen::Vector3d::Ones(), Material{}, 1}};
    const RenderOutput o = other.render(large, other_items, light_);
    EXPECT_NEAR(o.frame.depth_m.at<float>(100, 100), 1.0 - 0.005, 1e-3);
  }
  for (int pass = 0; pass < 2; ++pass) {
    const RenderOutput s = renderer_.render(small, items, light_);
    ASSERT_EQ(s.frame.depth_m.size(), cv::Size(320, 240));
    EXPECT_NEAR(s.frame.depth_m.at<float>(10, 300), 0.7, 1e-3);
    const RenderOutput l = renderer_.render(large, items, light_);
    ASSERT_EQ(l.frame.depth_m.size(), cv::Size(640, 480));
    EXPECT_NEAR(l.frame.depth_m.at<float>(470, 5), 1.0, 1e-3);
  }
}

// Bad inputs throw std::runtime_error; the description names the platform and the GL renderer
TEST_F(RendererTest, ErrorsAndDescription) {
  const CameraModel camera = test_camera({0.0, 0.0, 1.0}, {0.0, 0.0, 0.0});
  DrawItem unknown_mesh;
  unknown_mesh.mesh = 42;
  EXPECT_THROW(renderer_.render(camera, std::vector<DrawItem>{unknown_mesh}, light_), std::runtime_error);
  DrawItem unknown_texture = plane_item();
  unknown_texture.material.texture = 3;
  EXPECT_THROW(renderer_.render(camera, std::vector<DrawItem>{unknown_texture}, light_), std::runtime_error);
  CameraModel bad = camera;
  bad.K.fx = -1.0;
  EXPECT_THROW(renderer_.render(bad, std::vector<DrawItem>{plane_item()}, light_), std::runtime_error);
  EXPECT_THROW(renderer_.add_texture(cv::Mat(4, 4, CV_32FC1)), std::runtime_error);
  EXPECT_THROW(renderer_.add_mesh(TriangleMesh{}), std::runtime_error);

  const std::string description = renderer_.description();
  EXPECT_EQ(description.rfind("EGL ", 0), 0u) << description;
  EXPECT_GT(description.size(), std::string("EGL device / ").size()) << description;
}

// Number of pixels where two renders differ in any image (colour, depth or segment id)
int differing_pixels(const RenderOutput& a, const RenderOutput& b) {
  cv::Mat colour_diff;
  cv::absdiff(a.frame.rgb, b.frame.rgb, colour_diff);
  cv::Mat differs = (a.frame.depth_m != b.frame.depth_m) | (a.segmentation != b.segmentation);
  cv::Mat colour_any;
  cv::transform(colour_diff, colour_any, cv::Matx13f(1, 1, 1));
  differs |= colour_any > 0;
  return cv::countNonZero(differs);
}

// The floor and a table are fixed, a box over the table and a sphere in the air move: the renders
// that draw the fixed items from their kept buffers give the images of a renderer that draws
// everything, as the moving items move, and as the camera or a fixed item moves
TEST_F(RendererTest, KeptFixedItemsGiveTheImagesOfDrawingEverything) {
  const std::vector<TriangleMesh> meshes = {make_box({0.8, 0.6, 0.05}), make_box({0.1, 0.06, 0.12}), make_sphere(0.05)};
  const int table_mesh = renderer_.add_mesh(meshes[0]);
  const int box_mesh = renderer_.add_mesh(meshes[1]);
  const int sphere_mesh = renderer_.add_mesh(meshes[2]);

  // Moving items first, front to back, as a world's view orders them
  const auto scene = [&](double t, const Eigen::Vector3d& table_xy) {
    std::vector<DrawItem> items(4);
    items[0].mesh = box_mesh;
    // 2 mm above the table: a face lying on the table ties with it exactly along the contact
    // line (OnAnExactDepthTieTheKeptFixedItemShows)
    items[0].T_world_item = Eigen::Translation3d(0.05 * std::sin(t), 0.03 * t, 0.05 + 0.002 + 0.06) *
                            Eigen::AngleAxisd(0.7 * t, Eigen::Vector3d::UnitZ());
    items[0].material.color_rgb = {0.9f, 0.2f, 0.1f};
    items[0].segment_id = 7;
    items[1].mesh = sphere_mesh;
    items[1].T_world_item = Eigen::Translation3d(-0.1 + 0.04 * t, 0.1, 0.35 - 0.03 * t) * Eigen::Isometry3d::Identity();
    items[1].material.surface = Surface::Reflective;
    items[1].segment_id = 8;
    items[2].mesh = table_mesh;
    items[2].T_world_item = Eigen::Translation3d(table_xy.x(), table_xy.y(), 0.025) * Eigen::Isometry3d::Identity();
    items[2].material.color_rgb = {0.5f, 0.35f, 0.2f};
    items[2].segment_id = 1001;
    items[2].fixed = true;
    items[3] = plane_item(1000);
    items[3].fixed = true;
    return items;
  };
  const CameraModel camera = test_camera({0.6, -0.5, 0.8}, {0.0, 0.0, 0.05});
  const CameraModel moved_camera = test_camera({0.62, -0.5, 0.8}, {0.0, 0.0, 0.05});
  struct Step {
    const CameraModel* camera;
    double t;
    Eigen::Vector3d table_xy;
  };
  const Step steps[] = {{&camera, 0.0, {0.0, 0.0, 0.0}},       {&camera, 0.5, {0.0, 0.0, 0.0}},
                        {&camera, 1.0, {0.0, 0.0, 0.0}},       {&camera, 1.5, {0.0, 0.0, 0.0}},
                        {&moved_camera, 2.0, {0.0, 0.0, 0.0}}, {&moved_camera, 2.5, {0.0, 0.0, 0.0}},
                        {&moved_camera, 3.0, {0.0, 0.0, 0.0}}, {&camera, 3.5, {0.0, 0.0, 0.0}},
                        {&camera, 4.0, {0.1, 0.0, 0.0}},       {&camera, 4.5, {0.1, 0.0, 0.0}},
                        {&camera, 5.0, {0.1, 0.0, 0.0}}};
  for (const Step& step : steps) {
    const std::vector<DrawItem> items = scene(step.t, step.table_xy);
    const RenderOutput kept = renderer_.render(*step.camera, items, light_);
    // A renderer that has never seen this camera draws everything
    Renderer once;
    ASSERT_EQ(once.add_mesh(make_box({20.0, 20.0, 0.02})), plane_mesh_);
    for (const TriangleMesh& mesh : meshes) once.add_mesh(mesh);
    const RenderOutput drawn = once.render(*step.camera, items, light_);
    EXPECT_EQ(differing_pixels(kept, drawn), 0) << "t " << step.t;
    EXPECT_GT(cv::countNonZero(drawn.segmentation == 7), 500) << "the box is in view";
    EXPECT_GT(cv::countNonZero(drawn.segmentation == 1001), 50000) << "the table is in view";
  }
}

// Where a moving and a fixed surface have exactly the same depth (the same mesh at the same
// pose), drawing everything in order shows the one drawn first, the moving one; once the fixed
// item is kept (from the second render of the camera on), the fixed one shows
TEST_F(RendererTest, OnAnExactDepthTieTheKeptFixedItemShows) {
  DrawItem moving = plane_item(5);
  DrawItem fixed = plane_item(6);
  fixed.fixed = true;
  const DrawItem items[] = {moving, fixed};
  const CameraModel camera = test_camera({0.0, 0.0, 1.0}, {0.0, 0.0, 0.0});
  const int pixels = camera.K.width * camera.K.height;
  EXPECT_EQ(cv::countNonZero(renderer_.render(camera, items, light_).segmentation == 5), pixels);
  EXPECT_EQ(cv::countNonZero(renderer_.render(camera, items, light_).segmentation == 6), pixels);
  EXPECT_EQ(cv::countNonZero(renderer_.render(camera, items, light_).segmentation == 6), pixels);
}

// Items beyond the view are not drawn (Renderer::render culls them by a sphere around their mesh).
// A box swept across every edge of the view and through the near and far planes gives the images
// of the same box with one more vertex, a kilometre away and in no triangle, whose sphere holds the
// whole view so that it is always drawn.
TEST_F(RendererTest, ItemsCulledBeyondTheViewChangeNoImage) {
  TriangleMesh box = make_box({0.1, 0.06, 0.04});
  for (Eigen::Vector3f& p : box.positions) p += Eigen::Vector3f(0.08f, -0.03f, 0.0f);  // off its frame's origin
  TriangleMesh never_culled = box;
  never_culled.positions.emplace_back(1000.0f, 0.0f, 0.0f);
  never_culled.normals.emplace_back(0.0f, 0.0f, 1.0f);
  if (!never_culled.uvs.empty()) never_culled.uvs.emplace_back(0.0f, 0.0f);
  const int culled_mesh = renderer_.add_mesh(box);
  const int drawn_mesh = renderer_.add_mesh(never_culled);

  CameraModel camera = test_camera({0.0, 0.0, 1.0}, {0.0, 0.0, 0.0});
  camera.min_range_m = 0.4;  // near plane at 0.2 m, far plane at 20 m
  camera.max_range_m = 10.0;
  int empty = 0, partial = 0;
  cv::RNG rng(11);
  for (int i = 0; i < 180; ++i) {
    // Along one of the image's edges or the optical axis, from well inside to well beyond
    const int edge = i % 6;
    const double along = rng.uniform(-0.2, 1.2);
    const double depth = edge < 4 ? rng.uniform(0.3, 2.0) : (edge == 4 ? rng.uniform(0.1, 0.35) : rng.uniform(19.0, 21.5));
    const double half_x = depth * 330.0 / 600.0, half_y = depth * 240.0 / 580.0;
    Eigen::Vector3d p_cam(rng.uniform(-0.5, 0.5) * half_x, rng.uniform(-0.5, 0.5) * half_y, depth);
    if (edge == 0) p_cam.x() = half_x * (1.0 + 0.3 * (along - 0.5));
    if (edge == 1) p_cam.x() = -half_x * (1.0 + 0.3 * (along - 0.5));
    if (edge == 2) p_cam.y() = half_y * (1.0 + 0.3 * (along - 0.5));
    if (edge == 3) p_cam.y() = -half_y * (1.0 + 0.3 * (along - 0.5));
    DrawItem item;
    item.T_world_item = camera.T_world_cam * Eigen::Translation3d(p_cam) *
                        Eigen::AngleAxisd(rng.uniform(0.0, 6.28), Eigen::Vector3d(rng.uniform(-1.0, 1.0), 1.0, 0.3).normalized());
    item.scale = Eigen::Vector3d(rng.uniform(0.5, 2.0), 1.0, rng.uniform(0.5, 2.0));
    item.segment_id = 3;
    item.mesh = culled_mesh;
    const RenderOutput culled = renderer_.render(camera, std::span<const DrawItem>(&item, 1), light_);
    item.mesh = drawn_mesh;
    const RenderOutput drawn = renderer_.render(camera, std::span<const DrawItem>(&item, 1), light_);
    ASSERT_EQ(differing_pixels(culled, drawn), 0) << "box " << i << " at " << p_cam.transpose();
    const int seen = cv::countNonZero(drawn.segmentation == 3);
    empty += seen == 0;
    partial += seen > 0 && seen < 2000;
  }
  EXPECT_GT(empty, 15);    // many wholly beyond the view ...
  EXPECT_GT(partial, 30);  // ... and many across its edges
  std::printf("%d of 180 boxes beyond the view, %d across its edges\n", empty, partial);
}

// A device is named in the summary with its kind; a named device that does not exist is refused
// with the list of those that do, and a malformed index with what was given
TEST(RendererDevice, TheChosenDeviceIsUsedAndAMissingOneIsRefused) {
  const std::string description = Renderer().description();
  const bool on_device = description.rfind("EGL device ", 0) == 0;
  if (on_device) {
    EXPECT_TRUE(description.find("(hardware)") != std::string::npos || description.find("(software)") != std::string::npos)
        << description;
    setenv("THORGRASP_EGL_DEVICE", "0", 1);
    EXPECT_EQ(Renderer().description().rfind("EGL device 0 (", 0), 0u);
  }
  setenv("THORGRASP_EGL_DEVICE", "99", 1);
  try {
    Renderer missing;
    ADD_FAILURE() << "device 99 was accepted: " << missing.description();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("EGL device 99"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("0 ("), std::string::npos) << "lists the devices there are: " << e.what();
  } catch (const std::runtime_error& e) {
    EXPECT_FALSE(on_device) << "a machine with EGL devices refuses with the list: " << e.what();
  }
  setenv("THORGRASP_EGL_DEVICE", "first", 1);
  EXPECT_THROW(Renderer(), std::invalid_argument);
  unsetenv("THORGRASP_EGL_DEVICE");
}

}  // namespace
}  // namespace thorgrasp::physics
