#include "physics/mesh.hpp"

#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <assimp/Importer.hpp>
#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <numbers>
#include <stdexcept>
#include <string>

namespace thorgrasp::physics {

namespace {

/// One ring of a surface of revolution about z: radius, height, outward normal and texture v.
struct LatheRing {
  double radius_m = 0.0;
  double z_m = 0.0;
  double normal_radial = 0.0;  ///< radial component of the unit normal
  double normal_z = 0.0;       ///< z component of the unit normal
  double v = 0.0;              ///< texture v of the ring, 0 at the bottom, 1 at the top
};

/// Appends one vertex to `mesh`.
void push_vertex(TriangleMesh& mesh, const Eigen::Vector3d& position_m, const Eigen::Vector3d& normal,
                 const Eigen::Vector2d& uv) {
  mesh.positions.push_back(position_m.cast<float>());
  mesh.normals.push_back(normal.normalized().cast<float>());
  mesh.uvs.push_back(uv.cast<float>());
}

/// A DAE's coordinates as written: assimp would turn a Z_UP file into Y-up, but meshes are in their
/// link's or object's frame (the meshes of franka_description are Z_UP Collada files).
void read_as_written(Assimp::Importer& importer) { importer.SetPropertyBool(AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION, true); }

/// The file read by assimp with these post-processing steps, kept for the process: an episode
/// reads a mesh for the scene's check, the world and the renderer's materials, and each read of a
/// detailed mesh takes tens of milliseconds. A file is read again when its size or modification
/// time has changed (and not kept when neither can be looked up). The scene lives as long as the
/// pointer, whatever the cache does meanwhile. Throws std::runtime_error (naming the file) when
/// assimp cannot read it.
std::shared_ptr<const aiScene> imported(const std::filesystem::path& file, unsigned steps) {
  struct Entry {
    std::uintmax_t size = 0;
    std::filesystem::file_time_type written;
    std::shared_ptr<const aiScene> scene;
  };
  static std::mutex mutex;
  static std::map<std::pair<std::string, unsigned>, Entry> kept;

  std::error_code error;
  const std::filesystem::path absolute = std::filesystem::absolute(file, error);
  const std::uintmax_t size = error ? 0 : std::filesystem::file_size(file, error);
  const auto written = error ? std::filesystem::file_time_type{} : std::filesystem::last_write_time(file, error);
  const std::pair<std::string, unsigned> key{absolute.string(), steps};
  if (!error) {
    const std::lock_guard lock(mutex);
    const auto found = kept.find(key);
    if (found != kept.end() && found->second.size == size && found->second.written == written) return found->second.scene;
  }
  auto importer = std::make_shared<Assimp::Importer>();
  read_as_written(*importer);
  const aiScene* scene = importer->ReadFile(file.string(), steps);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    throw std::runtime_error("cannot read mesh " + file.string() + ": " + importer->GetErrorString());
  }
  std::shared_ptr<const aiScene> shared(importer, scene);  // owns the importer, which owns the scene
  if (!error) {
    const std::lock_guard lock(mutex);
    kept[key] = Entry{size, written, shared};
  }
  return shared;
}

/// What load_mesh and load_mesh_materials read a file with.
constexpr unsigned kRenderSteps =
    aiProcess_Triangulate | aiProcess_JoinIdenticalVertices | aiProcess_GenSmoothNormals | aiProcess_PreTransformVertices;

/// Appends one triangle given by three vertex indices.
void push_triangle(TriangleMesh& mesh, std::uint32_t a, std::uint32_t b, std::uint32_t c) {
  mesh.indices.insert(mesh.indices.end(), {a, b, c});
}

/// Surface of revolution about z through `rings` ordered from the top (+z) to the bottom (-z).
/// Each ring has `segments` + 1 vertices so that u runs from 0 to 1 once around; rings of radius 0
/// are poles, next to which the degenerate half of each quad is left out.
TriangleMesh make_lathe(const std::vector<LatheRing>& rings, int segments) {
  TriangleMesh mesh;
  const int columns = segments + 1;

  // Vertices ring by ring, u by azimuth
  for (const LatheRing& ring : rings) {
    for (int j = 0; j < columns; ++j) {
      const double u = static_cast<double>(j) / segments;
      const double azimuth_rad = 2.0 * std::numbers::pi * u;
      const double c = std::cos(azimuth_rad);
      const double s = std::sin(azimuth_rad);
      push_vertex(mesh, {ring.radius_m * c, ring.radius_m * s, ring.z_m},
                  {ring.normal_radial * c, ring.normal_radial * s, ring.normal_z}, {u, ring.v});
    }
  }

  // Quads between consecutive rings, split in two; going down then around is counter-clockwise
  // seen from outside
  for (std::size_t i = 0; i + 1 < rings.size(); ++i) {
    for (int j = 0; j < segments; ++j) {
      const auto a = static_cast<std::uint32_t>(i * columns + j);
      const auto b = static_cast<std::uint32_t>((i + 1) * columns + j);
      const std::uint32_t c = b + 1;
      const std::uint32_t d = a + 1;
      if (rings[i + 1].radius_m > 0.0) push_triangle(mesh, a, b, c);
      if (rings[i].radius_m > 0.0) push_triangle(mesh, a, c, d);
    }
  }
  return mesh;
}

/// Rings along a circular arc of radius `radius_m` centred on the z axis at `z_centre_m`, from polar
/// angle `from_rad` to `to_rad` (0 = +z pole, pi = -z pole) in `steps` steps; poles get radius 0 exactly.
void append_arc(std::vector<LatheRing>& rings, double radius_m, double z_centre_m, double from_rad,
                double to_rad, int steps) {
  for (int k = 0; k <= steps; ++k) {
    const double polar_rad = k == steps ? to_rad : from_rad + (to_rad - from_rad) * k / steps;
    const bool pole = polar_rad == 0.0 || polar_rad == std::numbers::pi;
    const double sin_polar = pole ? 0.0 : std::sin(polar_rad);
    const double cos_polar = std::cos(polar_rad);
    rings.push_back({radius_m * sin_polar, z_centre_m + radius_m * cos_polar, sin_polar, cos_polar, 0.0});
  }
}

/// Assigns ring v by arc length along the profile, 1 at the first (top) ring and 0 at the last.
void assign_v_by_arc_length(std::vector<LatheRing>& rings) {
  std::vector<double> arc_m(rings.size(), 0.0);
  for (std::size_t i = 1; i < rings.size(); ++i) {
    arc_m[i] = arc_m[i - 1] + std::hypot(rings[i].radius_m - rings[i - 1].radius_m, rings[i].z_m - rings[i - 1].z_m);
  }
  const double total_m = arc_m.back() > 0.0 ? arc_m.back() : 1.0;
  for (std::size_t i = 0; i < rings.size(); ++i) rings[i].v = 1.0 - arc_m[i] / total_m;
}

/// Throws unless a length is positive and finite.
void require_positive(double value, const char* what) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw std::invalid_argument(std::string(what) + " must be positive, got " + std::to_string(value));
  }
}

}  // namespace

TriangleMesh make_box(const Eigen::Vector3d& size_m) {
  for (int a = 0; a < 3; ++a) require_positive(size_m[a], "box size");
  const Eigen::Vector3d half_m = 0.5 * size_m;
  TriangleMesh mesh;

  // Each face (axis a, sign s) spans tangents t_u = s e_b and t_v = e_c with (a, b, c) cyclic,
  // so that t_u x t_v = s e_a points outwards and the corner order below is counter-clockwise
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3;
    const int c = (a + 2) % 3;
    for (const double s : {1.0, -1.0}) {
      const Eigen::Vector3d normal = s * Eigen::Vector3d::Unit(a);
      const Eigen::Vector3d t_u = s * Eigen::Vector3d::Unit(b);
      const Eigen::Vector3d t_v = Eigen::Vector3d::Unit(c);
      const Eigen::Vector3d centre_m = half_m[a] * normal;
      const auto first = static_cast<std::uint32_t>(mesh.positions.size());
      for (const auto& [du, dv] : {std::pair{-1.0, -1.0}, {1.0, -1.0}, {1.0, 1.0}, {-1.0, 1.0}}) {
        push_vertex(mesh, centre_m + du * half_m[b] * t_u + dv * half_m[c] * t_v, normal,
                    {0.5 * (du + 1.0), 0.5 * (dv + 1.0)});
      }
      push_triangle(mesh, first, first + 1, first + 2);
      push_triangle(mesh, first, first + 2, first + 3);
    }
  }
  return mesh;
}

TriangleMesh make_cylinder(double radius_m, double height_m, int segments) {
  require_positive(radius_m, "cylinder radius");
  require_positive(height_m, "cylinder height");
  if (segments < 3) throw std::invalid_argument("cylinder needs at least 3 segments");
  const double half_m = 0.5 * height_m;

  // Side: two rings with smooth radial normals
  TriangleMesh mesh = make_lathe({{radius_m, half_m, 1.0, 0.0, 1.0}, {radius_m, -half_m, 1.0, 0.0, 0.0}}, segments);

  // Caps: a centre vertex and a ring with flat normals; the disc maps into the unit uv square
  for (const double s : {1.0, -1.0}) {
    const auto centre = static_cast<std::uint32_t>(mesh.positions.size());
    push_vertex(mesh, {0.0, 0.0, s * half_m}, {0.0, 0.0, s}, {0.5, 0.5});
    for (int j = 0; j < segments; ++j) {
      const double azimuth_rad = 2.0 * std::numbers::pi * j / segments;
      const double c = std::cos(azimuth_rad);
      const double sn = std::sin(azimuth_rad);
      push_vertex(mesh, {radius_m * c, radius_m * sn, s * half_m}, {0.0, 0.0, s},
                  {0.5 + 0.5 * c, 0.5 + 0.5 * sn});
    }
    for (int j = 0; j < segments; ++j) {
      const std::uint32_t r0 = centre + 1 + j;
      const std::uint32_t r1 = centre + 1 + (j + 1) % segments;
      if (s > 0.0) {
        push_triangle(mesh, centre, r0, r1);
      } else {
        push_triangle(mesh, centre, r1, r0);
      }
    }
  }
  return mesh;
}

TriangleMesh make_sphere(double radius_m, int segments) {
  require_positive(radius_m, "sphere radius");
  if (segments < 4) throw std::invalid_argument("sphere needs at least 4 segments");

  // Rings from the north to the south pole, segments / 2 stacks
  std::vector<LatheRing> rings;
  append_arc(rings, radius_m, 0.0, 0.0, std::numbers::pi, segments / 2);
  assign_v_by_arc_length(rings);
  return make_lathe(rings, segments);
}

TriangleMesh make_capsule(double radius_m, double length_m, int segments) {
  require_positive(radius_m, "capsule radius");
  if (!std::isfinite(length_m) || length_m < 0.0) throw std::invalid_argument("capsule length must be >= 0");
  if (segments < 4) throw std::invalid_argument("capsule needs at least 4 segments");

  // Top hemisphere down to its equator, then the bottom one; the step between the two equators is
  // the cylindrical part with radial normals
  const int quarter_steps = std::max(1, segments / 4);
  std::vector<LatheRing> rings;
  append_arc(rings, radius_m, 0.5 * length_m, 0.0, 0.5 * std::numbers::pi, quarter_steps);
  append_arc(rings, radius_m, -0.5 * length_m, 0.5 * std::numbers::pi, std::numbers::pi, quarter_steps);
  assign_v_by_arc_length(rings);
  return make_lathe(rings, segments);
}

TriangleMesh load_mesh(const std::filesystem::path& file, double scale) {
  if (!std::isfinite(scale) || scale <= 0.0) {
    throw std::runtime_error(file.string() + ": mesh scale must be positive, got " + std::to_string(scale));
  }

  // Read and flatten the node hierarchy into mesh coordinates
  const std::shared_ptr<const aiScene> scene = imported(file, kRenderSteps);

  // Merge every mesh's triangles; points and lines are skipped
  TriangleMesh out;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    const auto first = static_cast<std::uint32_t>(out.positions.size());
    for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
      const aiVector3D& p = mesh->mVertices[i];
      out.positions.emplace_back(static_cast<float>(scale * p.x), static_cast<float>(scale * p.y),
                                 static_cast<float>(scale * p.z));
      Eigen::Vector3f n = Eigen::Vector3f::UnitZ();
      if (mesh->HasNormals()) {
        const aiVector3D& q = mesh->mNormals[i];
        const Eigen::Vector3f candidate(q.x, q.y, q.z);
        if (candidate.allFinite() && candidate.norm() > 1e-12f) n = candidate.normalized();
      }
      out.normals.push_back(n);
      if (mesh->HasTextureCoords(0)) {
        out.uvs.emplace_back(mesh->mTextureCoords[0][i].x, mesh->mTextureCoords[0][i].y);
      } else {
        out.uvs.emplace_back(0.0f, 0.0f);
      }
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      const aiFace& face = mesh->mFaces[f];
      if (face.mNumIndices != 3) continue;
      push_triangle(out, first + face.mIndices[0], first + face.mIndices[1], first + face.mIndices[2]);
    }
  }
  if (out.indices.empty()) throw std::runtime_error("mesh " + file.string() + " holds no triangles");
  for (const Eigen::Vector3f& p : out.positions) {
    if (!p.allFinite()) throw std::runtime_error("mesh " + file.string() + " has a vertex that is not finite (NaN or infinite)");
  }
  return out;
}

std::vector<MeshMaterialPart> load_mesh_materials(const std::filesystem::path& file, double scale) {
  // The whole mesh as load_mesh reads it, then its triangles grouped by the material of the
  // assimp mesh they came from (aiProcess_PreTransformVertices keeps one material per mesh).
  const std::shared_ptr<const aiScene> scene = imported(file, kRenderSteps);
  const TriangleMesh whole = load_mesh(file, scale);
  std::vector<MeshMaterialPart> parts;
  std::vector<int> part_of_material(scene->mNumMaterials, -1);
  std::size_t vertex = 0, triangle = 0;
  for (unsigned m = 0; m < scene->mNumMeshes; ++m) {
    const aiMesh* mesh = scene->mMeshes[m];
    const unsigned material_index = mesh->mMaterialIndex;
    int& index = part_of_material[material_index];
    if (index < 0) {
      index = static_cast<int>(parts.size());
      MeshMaterialPart part;
      const aiMaterial* material = scene->mMaterials[material_index];
      aiColor4D diffuse;
      if (material->Get(AI_MATKEY_COLOR_DIFFUSE, diffuse) == AI_SUCCESS) part.color_rgb = {diffuse.r, diffuse.g, diffuse.b};
      aiString texture;
      if (material->GetTexture(aiTextureType_DIFFUSE, 0, &texture) == AI_SUCCESS && texture.length > 0 && texture.data[0] != '*') {
        part.texture_file = file.parent_path() / texture.C_Str();
      }
      parts.push_back(std::move(part));
    }
    // This mesh's vertices and triangles in `whole` (load_mesh appends the meshes in order).
    TriangleMesh& out = parts[static_cast<std::size_t>(index)].mesh;
    const auto first = static_cast<std::uint32_t>(out.positions.size());
    for (unsigned i = 0; i < mesh->mNumVertices; ++i, ++vertex) {
      out.positions.push_back(whole.positions[vertex]);
      out.normals.push_back(whole.normals[vertex]);
      out.uvs.push_back(whole.uvs[vertex]);
    }
    for (unsigned f = 0; f < mesh->mNumFaces; ++f) {
      if (mesh->mFaces[f].mNumIndices != 3) continue;
      for (int k = 0; k < 3; ++k) out.indices.push_back(first + mesh->mFaces[f].mIndices[k]);
      ++triangle;
    }
  }
  if (triangle * 3 != whole.indices.size()) throw std::logic_error("load_mesh_materials: the mesh read differently twice");
  std::erase_if(parts, [](const MeshMaterialPart& p) { return p.mesh.indices.empty(); });
  return parts;
}

std::vector<std::vector<Eigen::Vector3d>> load_mesh_parts(const std::filesystem::path& file, const Eigen::Vector3d& scale) {
  const std::shared_ptr<const aiScene> scene = imported(file, aiProcess_JoinIdenticalVertices);
  std::vector<std::vector<Eigen::Vector3d>> parts;
  std::vector<std::pair<const aiNode*, aiMatrix4x4>> stack{{scene->mRootNode, scene->mRootNode->mTransformation}};
  while (!stack.empty()) {
    const auto [node, T] = stack.back();
    stack.pop_back();
    std::vector<Eigen::Vector3d> part;
    for (unsigned m = 0; m < node->mNumMeshes; ++m) {
      const aiMesh* mesh = scene->mMeshes[node->mMeshes[m]];
      for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
        const aiVector3D p = T * mesh->mVertices[i];
        part.emplace_back(scale.x() * p.x, scale.y() * p.y, scale.z() * p.z);
        if (!part.back().allFinite()) throw std::runtime_error("mesh " + file.string() + " has a vertex that is not finite (NaN or infinite)");
      }
    }
    if (!part.empty()) parts.push_back(std::move(part));
    for (unsigned c = node->mNumChildren; c-- > 0;) stack.emplace_back(node->mChildren[c], T * node->mChildren[c]->mTransformation);
  }
  if (parts.empty()) throw std::runtime_error("mesh " + file.string() + " holds no vertices");
  return parts;
}

std::pair<Eigen::Vector3d, Eigen::Vector3d> bounds(const TriangleMesh& mesh) {
  if (mesh.positions.empty()) return {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3f& p : mesh.positions) {
    lo = lo.cwiseMin(p.cast<double>());
    hi = hi.cwiseMax(p.cast<double>());
  }
  return {lo, hi};
}

}  // namespace thorgrasp::physics
