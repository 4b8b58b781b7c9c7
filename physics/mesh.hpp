#pragma once
// Triangle meshes for rendering and collision: primitives generated in code, files loaded with assimp.

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <vector>

namespace thorgrasp::physics {

/// An indexed triangle mesh in its own frame (metres). Normals and uvs are per vertex.
struct TriangleMesh {
  std::vector<Eigen::Vector3f> positions;
  std::vector<Eigen::Vector3f> normals;
  std::vector<Eigen::Vector2f> uvs;      ///< texture coordinates in [0, 1]
  std::vector<std::uint32_t> indices;    ///< three per triangle, counter-clockwise seen from outside

  std::size_t triangle_count() const { return indices.size() / 3; }
};

/// Box centred at the origin with full edge lengths `size_m`; each face has its own uv square.
TriangleMesh make_box(const Eigen::Vector3d& size_m);
/// Cylinder along z centred at the origin; the side wraps u once around, caps map a disc.
TriangleMesh make_cylinder(double radius_m, double height_m, int segments = 48);
/// UV sphere centred at the origin.
TriangleMesh make_sphere(double radius_m, int segments = 32);
/// Capsule along z centred at the origin; `length_m` is the cylinder part between the caps' centres.
TriangleMesh make_capsule(double radius_m, double length_m, int segments = 24);

/// Loads OBJ, PLY or STL (any format assimp reads) into one mesh, scaled by `scale`.
/// Throws std::runtime_error naming the file when it cannot be read or holds no triangles.
TriangleMesh load_mesh(const std::filesystem::path& file, double scale = 1.0);

/// One material's share of a mesh file: its triangles, its diffuse colour and diffuse texture.
struct MeshMaterialPart {
  TriangleMesh mesh;
  Eigen::Vector3f color_rgb{0.9f, 0.9f, 0.9f};
  std::filesystem::path texture_file;  ///< empty: none (resolved against the mesh file's folder)
};

/// A mesh file split by material, scaled by `scale`: what a renderer needs to show it in its own
/// colours. Throws std::runtime_error naming the file when it cannot be read or holds no triangles.
std::vector<MeshMaterialPart> load_mesh_materials(const std::filesystem::path& file, double scale = 1.0);

/// The vertices of each part of a mesh file (each node of the file that holds meshes: an OBJ object
/// or group, a DAE geometry), carried to the file's frame and scaled per axis. Throws
/// std::runtime_error naming the file when it cannot be read or holds no vertices.
std::vector<std::vector<Eigen::Vector3d>> load_mesh_parts(const std::filesystem::path& file, const Eigen::Vector3d& scale);

/// Axis-aligned bounds of the mesh's vertices (min, max).
std::pair<Eigen::Vector3d, Eigen::Vector3d> bounds(const TriangleMesh& mesh);

}  // namespace thorgrasp::physics
