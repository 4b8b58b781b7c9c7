#include "physics/mesh.hpp"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>

namespace thorgrasp::physics {
namespace {

// Corner of triangle t, corner k, in double precision
Eigen::Vector3d corner(const TriangleMesh& mesh, std::size_t t, int k) {
  return mesh.positions[mesh.indices[3 * t + k]].cast<double>();
}

// Enclosed volume by the divergence theorem: sum over triangles of p0 . (p1 x p2) / 6
double signed_volume(const TriangleMesh& mesh) {
  double six_volume = 0.0;
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    six_volume += corner(mesh, t, 0).dot(corner(mesh, t, 1).cross(corner(mesh, t, 2)));
  }
  return six_volume / 6.0;
}

// Sum of area vectors; zero for a closed surface
Eigen::Vector3d area_vector_sum(const TriangleMesh& mesh) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    sum += 0.5 * (corner(mesh, t, 1) - corner(mesh, t, 0)).cross(corner(mesh, t, 2) - corner(mesh, t, 0));
  }
  return sum;
}

// Checks that a convex mesh around the origin is consistent: indices in range, unit normals, uvs in
// [0, 1], every triangle counter-clockwise seen from outside and agreeing with its vertex normals
void expect_outward_convex(const TriangleMesh& mesh, double min_normal_agreement) {
  ASSERT_EQ(mesh.normals.size(), mesh.positions.size());
  ASSERT_EQ(mesh.uvs.size(), mesh.positions.size());
  ASSERT_EQ(mesh.indices.size() % 3, 0u);
  for (const std::uint32_t i : mesh.indices) ASSERT_LT(i, mesh.positions.size());
  for (std::size_t i = 0; i < mesh.positions.size(); ++i) {
    EXPECT_NEAR(mesh.normals[i].norm(), 1.0f, 1e-5f);
    EXPECT_GE(mesh.uvs[i].minCoeff(), 0.0f);
    EXPECT_LE(mesh.uvs[i].maxCoeff(), 1.0f);
  }
  int inward = 0;
  int disagreeing = 0;
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    const Eigen::Vector3d p0 = corner(mesh, t, 0);
    const Eigen::Vector3d n = (corner(mesh, t, 1) - p0).cross(corner(mesh, t, 2) - p0);
    ASSERT_GT(n.norm(), 0.0) << "degenerate triangle " << t;
    const Eigen::Vector3d centroid = (p0 + corner(mesh, t, 1) + corner(mesh, t, 2)) / 3.0;
    if (n.dot(centroid) <= 0.0) ++inward;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d vertex_normal = mesh.normals[mesh.indices[3 * t + k]].cast<double>();
      if (vertex_normal.dot(n.normalized()) < min_normal_agreement) ++disagreeing;
    }
  }
  EXPECT_EQ(inward, 0);
  EXPECT_EQ(disagreeing, 0);
}

// Box: 12 triangles, exact volume, closed, outward, flat per-face normals, bounds = half sizes
TEST(Mesh, BoxHasTwelveOutwardTrianglesAndExactVolume) {
  const Eigen::Vector3d size_m(0.05, 0.08, 0.15);
  const TriangleMesh box = make_box(size_m);
  EXPECT_EQ(box.triangle_count(), 12u);
  EXPECT_EQ(box.positions.size(), 24u);
  // Vertices are stored in float: the exact volume is that of the float-rounded half sizes
  const double expected_m3 = (0.5 * size_m).cast<float>().cast<double>().prod() * 8.0;
  EXPECT_NEAR(signed_volume(box), expected_m3, 1e-9 * expected_m3);
  EXPECT_NEAR(signed_volume(box), size_m.prod(), 1e-6 * size_m.prod());
  EXPECT_LT(area_vector_sum(box).norm(), 1e-9);
  expect_outward_convex(box, 1.0 - 1e-6);

  // Each face's uv square is covered once: corners (0,0) and (1,1) appear six times each
  int low = 0;
  int high = 0;
  for (const Eigen::Vector2f& uv : box.uvs) {
    if (uv.isApprox(Eigen::Vector2f(0.0f, 0.0f))) ++low;
    if (uv.isApprox(Eigen::Vector2f(1.0f, 1.0f))) ++high;
  }
  EXPECT_EQ(low, 6);
  EXPECT_EQ(high, 6);

  const auto [lo, hi] = bounds(box);
  EXPECT_LT((lo + 0.5 * size_m).norm(), 1e-7);
  EXPECT_LT((hi - 0.5 * size_m).norm(), 1e-7);
}

// Cylinder: volume within 1% of pi r^2 h, closed, outward, flat caps, radial side normals
TEST(Mesh, CylinderVolumeNormalsAndCaps) {
  const double r_m = 0.037;
  const double h_m = 0.23;
  const TriangleMesh cyl = make_cylinder(r_m, h_m, 48);
  const double expected_m3 = std::numbers::pi * r_m * r_m * h_m;
  EXPECT_NEAR(signed_volume(cyl), expected_m3, 0.01 * expected_m3);
  EXPECT_LT(area_vector_sum(cyl).norm(), 1e-9);
  expect_outward_convex(cyl, 0.9);
  EXPECT_EQ(cyl.triangle_count(), 4u * 48u);

  // Cap vertices have axial normals, side vertices horizontal normals pointing away from the axis
  for (std::size_t i = 0; i < cyl.positions.size(); ++i) {
    const Eigen::Vector3f& n = cyl.normals[i];
    const Eigen::Vector3f& p = cyl.positions[i];
    if (std::abs(std::abs(n.z()) - 1.0f) < 1e-6f) {
      EXPECT_NEAR(p.z(), std::copysign(0.5 * h_m, n.z()), 1e-6);
    } else {
      EXPECT_NEAR(n.z(), 0.0f, 1e-6f);
      EXPECT_LT((n.head<2>() - p.head<2>().normalized()).norm(), 1e-5f);
    }
  }

  // u wraps once around the side: it spans exactly [0, 1]
  float u_min = 1.0f;
  float u_max = 0.0f;
  for (std::size_t i = 0; i < cyl.positions.size(); ++i) {
    if (std::abs(cyl.normals[i].z()) < 1e-6f) {
      u_min = std::min(u_min, cyl.uvs[i].x());
      u_max = std::max(u_max, cyl.uvs[i].x());
    }
  }
  EXPECT_FLOAT_EQ(u_min, 0.0f);
  EXPECT_FLOAT_EQ(u_max, 1.0f);

  const auto [lo, hi] = bounds(cyl);
  EXPECT_NEAR(lo.z(), -0.5 * h_m, 1e-7);
  EXPECT_NEAR(hi.z(), 0.5 * h_m, 1e-7);
  EXPECT_NEAR(hi.x(), r_m, 1e-7);
}

// Sphere: vertices on the sphere with normals = position / r, volume close to 4/3 pi r^3
TEST(Mesh, SphereIsClosedOutwardAndRound) {
  const double r_m = 0.04;
  const TriangleMesh sphere = make_sphere(r_m, 64);
  const double expected_m3 = 4.0 / 3.0 * std::numbers::pi * std::pow(r_m, 3);
  EXPECT_NEAR(signed_volume(sphere), expected_m3, 0.01 * expected_m3);
  EXPECT_LT(area_vector_sum(sphere).norm(), 1e-9);
  expect_outward_convex(sphere, 0.9);
  for (std::size_t i = 0; i < sphere.positions.size(); ++i) {
    EXPECT_NEAR(sphere.positions[i].norm(), r_m, 1e-6);
    EXPECT_LT((sphere.normals[i] - sphere.positions[i].normalized()).norm(), 1e-5f);
  }
}

// Capsule: volume of a cylinder plus a sphere, bounds reach length / 2 + r along z
TEST(Mesh, CapsuleVolumeAndBounds) {
  const double r_m = 0.03;
  const double length_m = 0.12;
  const TriangleMesh capsule = make_capsule(r_m, length_m, 48);
  const double expected_m3 =
      std::numbers::pi * r_m * r_m * length_m + 4.0 / 3.0 * std::numbers::pi * std::pow(r_m, 3);
  EXPECT_NEAR(signed_volume(capsule), expected_m3, 0.01 * expected_m3);
  EXPECT_LT(area_vector_sum(capsule).norm(), 1e-9);
  expect_outward_convex(capsule, 0.7);
  const auto [lo, hi] = bounds(capsule);
  EXPECT_NEAR(lo.z(), -(0.5 * length_m + r_m), 1e-7);
  EXPECT_NEAR(hi.z(), 0.5 * length_m + r_m, 1e-7);
  EXPECT_NEAR(hi.x(), r_m, 1e-7);

  // Every vertex is r from the capsule's axis segment
  for (const Eigen::Vector3f& p : capsule.positions) {
    const double z_clamped = std::clamp(static_cast<double>(p.z()), -0.5 * length_m, 0.5 * length_m);
    EXPECT_NEAR((p.cast<double>() - Eigen::Vector3d(0.0, 0.0, z_clamped)).norm(), r_m, 1e-6);
  }
}

// Bad sizes are refused
TEST(Mesh, PrimitivesRejectBadSizes) {
  EXPECT_THROW(make_box({0.1, 0.0, 0.1}), std::invalid_argument);
  EXPECT_THROW(make_cylinder(-0.1, 0.1), std::invalid_argument);
  EXPECT_THROW(make_sphere(0.1, 2), std::invalid_argument);
}

// A scratch directory removed at the end of the test
class TempDir {
 public:
  TempDir() {
    std::random_device seed;
    path_ = std::filesystem::temp_directory_path() / ("thorgrasp_mesh_test_" + std::to_string(seed()));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Writes the mesh as a Wavefront OBJ (positions and faces only)
void write_obj(const TriangleMesh& mesh, const std::filesystem::path& file) {
  std::ofstream out(file);
  out.precision(9);
  for (const Eigen::Vector3f& p : mesh.positions) out << "v " << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
  for (std::size_t t = 0; t < mesh.triangle_count(); ++t) {
    out << "f " << mesh.indices[3 * t] + 1 << ' ' << mesh.indices[3 * t + 1] + 1 << ' ' << mesh.indices[3 * t + 2] + 1
        << '\n';
  }
}

// OBJ round trip: same triangles, volume and bounds; scale applies; normals are generated outwards
TEST(Mesh, LoadMeshRoundTripsAnObjFile) {
  const TempDir dir;
  const Eigen::Vector3d size_m(0.04, 0.06, 0.1);
  const TriangleMesh box = make_box(size_m);
  const std::filesystem::path file = dir.path() / "box.obj";
  write_obj(box, file);

  const TriangleMesh loaded = load_mesh(file);
  EXPECT_EQ(loaded.triangle_count(), box.triangle_count());
  EXPECT_NEAR(signed_volume(loaded), size_m.prod(), 1e-6 * size_m.prod());
  const auto [lo, hi] = bounds(loaded);
  EXPECT_LT((lo + 0.5 * size_m).norm(), 1e-7);
  EXPECT_LT((hi - 0.5 * size_m).norm(), 1e-7);
  expect_outward_convex(loaded, 0.3);

  // A uniform scale multiplies lengths, and volume by scale^3
  const TriangleMesh doubled = load_mesh(file, 2.0);
  EXPECT_NEAR(signed_volume(doubled), 8.0 * size_m.prod(), 1e-6 * size_m.prod());
  EXPECT_LT((bounds(doubled).second - size_m).norm(), 1e-7);
}

// A file is read once for the process (kept), and again when it changes: the same mesh from the
// same file each time, another once the file was rewritten, and a removed file is not a kept one
TEST(Mesh, AMeshIsReadAgainWhenItsFileChanged) {
  const TempDir dir;
  const std::filesystem::path file = dir.path() / "box.obj";
  write_obj(make_box({0.04, 0.06, 0.1}), file);
  const TriangleMesh first = load_mesh(file), again = load_mesh(file);
  EXPECT_EQ(first.positions, again.positions);
  EXPECT_EQ(first.indices, again.indices);
  EXPECT_EQ(load_mesh_materials(file).front().mesh.positions, first.positions);

  write_obj(make_box({0.2, 0.06, 0.1}), file);  // wider
  const TriangleMesh rewritten = load_mesh(file);
  EXPECT_NEAR(bounds(rewritten).second.x(), 0.1, 1e-7);
  EXPECT_EQ(load_mesh_materials(file).front().mesh.positions, rewritten.positions);

  std::filesystem::remove(file);
  EXPECT_THROW(load_mesh(file), std::runtime_error);
}

// Missing and unreadable files throw with the file name in the message
TEST(Mesh, LoadMeshNamesTheFileItCannotRead) {
  const TempDir dir;
  const std::filesystem::path missing = dir.path() / "no_such_mesh.obj";
  try {
    load_mesh(missing);
    FAIL() << "load_mesh did not throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_mesh.obj"), std::string::npos) << e.what();
  }

  const std::filesystem::path empty = dir.path() / "points_only.obj";
  std::ofstream(empty) << "v 0 0 0\nv 1 0 0\n";
  try {
    load_mesh(empty);
    FAIL() << "load_mesh did not throw";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("points_only.obj"), std::string::npos) << e.what();
  }
}

TEST(Mesh, AColladaFileKeepsItsZUpCoordinates) {
  // Rendered and collided as written: the tetrahedron's top corner at z = 0.3 (assimp would turn the
  // Z_UP file Y-up and put it at y = 0.3).
  const std::filesystem::path file = std::filesystem::path(THORGRASP_SOURCE_DIR) / "test/data/z_up_tetrahedron.dae";
  const auto [lo, hi] = bounds(load_mesh(file));
  EXPECT_LT((hi - Eigen::Vector3d(0.1, 0.2, 0.3)).norm(), 1e-6);
  EXPECT_LT(lo.norm(), 1e-6);
  const auto parts = load_mesh_parts(file, Eigen::Vector3d::Ones());
  ASSERT_EQ(parts.size(), 1u);
  double top = 0.0;
  for (const Eigen::Vector3d& v : parts[0]) top = std::max(top, v.z());
  EXPECT_NEAR(top, 0.3, 1e-6);
}

}  // namespace
}  // namespace thorgrasp::physics
