// The collision meshes' hulls: exact for a polytope, cut to a budget with a measured error that
// still covers every input point, refused for flat input; mesh files split into their parts.
#include "grasp/convex_hull.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>

#include "grasp/collision_model.hpp"

namespace thorgrasp::grasp {
namespace {

using Eigen::Vector3d;

// Signed distance of a point to a (grown) hull by the collision model, independently of the hull's
// own construction: a sphere of radius 0 against a Hull shape.
double point_distance(const ConvexHull& hull, double radius_m, const Vector3d& p) {
  Shape h;
  h.kind = Shape::Kind::Hull;
  h.hull = std::make_shared<const ConvexHull>(hull);
  h.radius_m = radius_m;
  Shape point;
  point.kind = Shape::Kind::Sphere;
  return shape_distance(point, Eigen::Isometry3d(Eigen::Translation3d(p)), h, Eigen::Isometry3d::Identity()).distance_m;
}

TEST(ConvexHull, APolytopesHullHasItsCornersFacesAndNoError) {
  // A box's corners plus points inside it: the eight corners, six faces, three edge directions
  // (and the diagonals of the triangulated faces), every point on or inside every face plane.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Vector3d> points;
  const Vector3d h(0.02, 0.05, 0.03);
  for (int i = 0; i < 8; ++i) points.push_back(Vector3d(i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1).cwiseProduct(h));
  for (int i = 0; i < 100; ++i) points.push_back(Vector3d(u(rng), u(rng), u(rng)).cwiseProduct(h));
  const ConvexHull hull = convex_hull(points);
  EXPECT_EQ(hull.vertices.size(), 8u);
  ASSERT_EQ(hull.face_normals.size(), 6u);
  EXPECT_DOUBLE_EQ(hull.outside_m, 0.0);
  for (std::size_t f = 0; f < hull.face_normals.size(); ++f) {
    EXPECT_NEAR(hull.face_normals[f].cwiseAbs().maxCoeff(), 1.0, 1e-12) << "a box face is axis-aligned";
    for (const Vector3d& p : points) EXPECT_LE(hull.face_normals[f].dot(p), hull.face_offsets[f] + 1e-12);
  }
  EXPECT_GE(hull.edge_directions.size(), 3u);
  // Every vertex's farthest neighbour-climb ends at the brute-force support.
  for (int trial = 0; trial < 200; ++trial) {
    const Vector3d dir(u(rng), u(rng), u(rng));
    const int climbed = hull.support_index(dir, trial % 8);
    EXPECT_NEAR(hull.vertices[static_cast<std::size_t>(climbed)].dot(dir), hull.support(dir).dot(dir), 1e-15);
  }
}

TEST(ConvexHull, CutToABudgetItStillHoldsEveryPointGrownByItsError) {
  // 2000 points on a 5 cm sphere, cut to 32 vertices: at most 32, the error is the distance of the
  // farthest point left outside (some point is that far out), and grown by it the hull holds all.
  std::mt19937_64 rng(2);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<Vector3d> points;
  for (int i = 0; i < 2000; ++i) points.push_back(0.05 * Vector3d(n(rng), n(rng), n(rng)).normalized());
  const ConvexHull hull = convex_hull(points, 32);
  EXPECT_LE(hull.vertices.size(), 32u);
  EXPECT_GT(hull.outside_m, 0.0);
  EXPECT_LT(hull.outside_m, 0.2 * 0.05) << "32 vertices cover a sphere within a fifth of its radius";
  double farthest = 0.0;
  for (const Vector3d& p : points) {
    const double outside = point_distance(hull, 0.0, p);
    farthest = std::max(farthest, outside);
    EXPECT_LE(point_distance(hull, hull.outside_m, p), 1e-9);
  }
  EXPECT_NEAR(farthest, hull.outside_m, 1e-9);
  // A larger budget fits closer.
  EXPECT_LT(convex_hull(points, 96).outside_m, hull.outside_m);
}

TEST(ConvexHull, FlatOrTooFewPointsHaveNoHull) {
  EXPECT_THROW(convex_hull({Vector3d(0, 0, 0), Vector3d(1, 0, 0), Vector3d(0, 1, 0)}), ConvexHullError);
  std::vector<Vector3d> flat;
  for (int i = 0; i < 20; ++i) flat.push_back(Vector3d(std::cos(i), std::sin(i), 0.0));
  EXPECT_THROW(convex_hull(flat), ConvexHullError);
  EXPECT_THROW(convex_hull({Vector3d(0, 0, 0), Vector3d(1, 0, 0), Vector3d(0, 1, 0), Vector3d(0, 0, NAN)}), ConvexHullError);
}

TEST(ConvexHull, AMeshFilesObjectsAreItsParts) {
  const auto dir = std::filesystem::temp_directory_path() / "thorgrasp_convex_hull_test";
  std::filesystem::create_directories(dir);
  // Two tetrahedra as two OBJ objects, the second 1 m along x.
  std::ofstream(dir / "two.obj") << "o first\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n"
                                    "o second\nv 1 0 0\nv 2 0 0\nv 1 1 0\nv 1 0 1\nf 5 7 6\nf 5 6 8\nf 5 8 7\nf 6 7 8\n";
  const auto parts = mesh_part_vertices(dir / "two.obj", Vector3d(2.0, 1.0, 1.0));
  ASSERT_EQ(parts.size(), 2u);
  double min_x = 1e9;
  for (const Vector3d& v : parts[1]) min_x = std::min(min_x, v.x());
  EXPECT_NEAR(min_x, 2.0, 1e-6) << "scaled 2x along x";
  const auto hulls = mesh_hulls(dir / "two.obj", Vector3d::Ones(), 0);
  ASSERT_EQ(hulls.size(), 2u);
  EXPECT_EQ(hulls[0]->vertices.size(), 4u);
  EXPECT_EQ(mesh_hulls(dir / "two.obj", Vector3d::Ones(), 0)[0].get(), hulls[0].get()) << "the second load is the cached one";
  std::ofstream(dir / "broken.obj") << "this is not a mesh\n";
  EXPECT_THROW(mesh_part_vertices(dir / "broken.obj"), std::runtime_error);
}

TEST(ConvexHull, AColladaFileKeepsItsZUpCoordinates) {
  // test/data/z_up_tetrahedron.dae: corners (0, 0, 0), (0.1, 0, 0), (0, 0.2, 0), (0, 0, 0.3) in a
  // Z_UP file; a URDF mesh is in its link's frame, so they are read as written (not turned Y-up).
  const auto parts = mesh_part_vertices(std::filesystem::path(THORGRASP_SOURCE_DIR) / "test/data/z_up_tetrahedron.dae");
  ASSERT_EQ(parts.size(), 1u);
  Vector3d hi = Vector3d::Constant(-1.0);
  for (const Vector3d& v : parts[0]) hi = hi.cwiseMax(v);
  EXPECT_LT((hi - Vector3d(0.1, 0.2, 0.3)).norm(), 1e-6);
}

}  // namespace
}  // namespace thorgrasp::grasp
