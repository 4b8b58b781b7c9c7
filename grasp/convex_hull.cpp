#include "grasp/convex_hull.hpp"

#include <assimp/Importer.hpp>
#include <assimp/config.h>
#include <assimp/postprocess.h>
#include <assimp/scene.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <map>
#include <mutex>
#include <tuple>

extern "C" {
#include <libqhull_r/qhull_ra.h>
}

namespace thorgrasp::grasp {
namespace {

using Eigen::Vector3d;

// A triangulated hull as qhull gives it: vertex indices into the input, outward triangles.
struct RawHull {
  std::vector<int> vertices;
  std::vector<std::array<int, 3>> triangles;
  std::vector<Vector3d> normals;
  std::vector<double> offsets;
};

// qhull's reentrant library on `points`; its messages go to a buffer, named in the error.
RawHull qhull(const std::vector<Vector3d>& points) {
  if (points.size() < 4) throw ConvexHullError("a convex hull needs at least four points, got " + std::to_string(points.size()));
  std::vector<coordT> coords;
  coords.reserve(3 * points.size());
  for (const Vector3d& p : points) {
    if (!p.allFinite()) throw ConvexHullError("a point is not finite (NaN or infinite)");
    coords.insert(coords.end(), {p.x(), p.y(), p.z()});
  }
  char* message = nullptr;
  std::size_t message_size = 0;
  FILE* errors = open_memstream(&message, &message_size);
  qhT qh_storage;
  qhT* qh = &qh_storage;
  qh_zero(qh, errors);
  char flags[] = "qhull Qt";  // triangulated output
  const int code = qh_new_qhull(qh, 3, static_cast<int>(points.size()), coords.data(), False, flags, nullptr, errors);
  RawHull out;
  if (code == 0) {
    std::vector<int> index_of(points.size(), -1);
    vertexT *vertex, **vertexp;
    facetT* facet;
    FORALLfacets {
      std::array<int, 3> triangle{};
      int k = 0;
      FOREACHvertex_(facet->vertices) {
        const int id = qh_pointid(qh, vertex->point);
        if (k < 3) triangle[static_cast<std::size_t>(k)] = id;
        ++k;
        if (index_of[static_cast<std::size_t>(id)] < 0) {
          index_of[static_cast<std::size_t>(id)] = static_cast<int>(out.vertices.size());
          out.vertices.push_back(id);
        }
      }
      if (k != 3) continue;
      const Vector3d n(facet->normal[0], facet->normal[1], facet->normal[2]);
      // Orient the triangle counter-clockwise seen from outside.
      const Vector3d &a = points[static_cast<std::size_t>(triangle[0])], &b = points[static_cast<std::size_t>(triangle[1])],
                     &c = points[static_cast<std::size_t>(triangle[2])];
      if ((b - a).cross(c - a).dot(n) < 0.0) std::swap(triangle[1], triangle[2]);
      out.triangles.push_back(triangle);
      out.normals.push_back(n);
      out.offsets.push_back(-facet->offset);  // qhull: n . x + offset = 0 on the plane
    }
  }
  qh_freeqhull(qh, !qh_ALL);
  int still_long = 0, total_long = 0;
  qh_memfreeshort(qh, &still_long, &total_long);
  std::fclose(errors);
  std::string why(message ? message : "", message_size);
  std::free(message);
  if (code != 0 || out.triangles.size() < 4) {
    const std::size_t line_end = why.find('\n', why.find_first_not_of('\n'));
    throw ConvexHullError("the points have no 3-D convex hull (flat or degenerate)" +
                          (why.empty() ? std::string() : ": qhull: " + why.substr(0, line_end)));
  }
  return out;
}

// Closest point of triangle abc to p (Ericson, Real-Time Collision Detection 5.1.5); its distance.
double point_triangle_distance(const Vector3d& p, const Vector3d& a, const Vector3d& b, const Vector3d& c) {
  const Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) return ap.norm();
  const Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) return bp.norm();
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return (p - (a + d1 / (d1 - d3) * ab)).norm();
  const Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) return cp.norm();
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return (p - (a + d2 / (d2 - d6) * ac)).norm();
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) return (p - (b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b))).norm();
  const double denom = 1.0 / (va + vb + vc);
  return (p - (a + ab * (vb * denom) + ac * (vc * denom))).norm();
}

// Distance of p outside a hull (0 inside): the nearest boundary triangle of a point outside.
double distance_outside(const Vector3d& p, const RawHull& hull, const std::vector<Vector3d>& points) {
  bool outside = false;
  for (std::size_t f = 0; f < hull.normals.size() && !outside; ++f) outside = hull.normals[f].dot(p) > hull.offsets[f] + 1e-12;
  if (!outside) return 0.0;
  double best = std::numeric_limits<double>::infinity();
  for (const auto& t : hull.triangles) {
    best = std::min(best, point_triangle_distance(p, points[static_cast<std::size_t>(t[0])], points[static_cast<std::size_t>(t[1])],
                                                  points[static_cast<std::size_t>(t[2])]));
  }
  return best;
}

// Appends `v` to `out` unless a direction within ~1e-6 rad of it (or of -v when `unsigned_dir`) is there.
void add_direction(std::vector<Vector3d>& out, const Vector3d& v, bool unsigned_dir) {
  for (const Vector3d& u : out) {
    const double c = u.dot(v);
    if (c > 1.0 - 1e-12 || (unsigned_dir && c < -1.0 + 1e-12)) return;
  }
  out.push_back(v);
}

// The ConvexHull of the points a RawHull was made from.
ConvexHull assemble(const RawHull& raw, const std::vector<Vector3d>& points, double outside_m) {
  ConvexHull hull;
  hull.outside_m = outside_m;
  for (int v : raw.vertices) hull.vertices.push_back(points[static_cast<std::size_t>(v)]);
  for (std::size_t f = 0; f < raw.normals.size(); ++f) {
    const std::size_t before = hull.face_normals.size();
    add_direction(hull.face_normals, raw.normals[f], false);
    if (hull.face_normals.size() > before) hull.face_offsets.push_back(raw.offsets[f]);
  }
  // Adjacency along the edges, by hull vertex index.
  std::map<int, int> index_of;
  for (std::size_t i = 0; i < raw.vertices.size(); ++i) index_of[raw.vertices[i]] = static_cast<int>(i);
  std::vector<std::vector<int>> adjacent(raw.vertices.size());
  for (const auto& t : raw.triangles) {
    for (int k = 0; k < 3; ++k) {
      const int from = index_of.at(t[static_cast<std::size_t>(k)]), to = index_of.at(t[static_cast<std::size_t>((k + 1) % 3)]);
      for (const auto& [i, j] : {std::pair{from, to}, std::pair{to, from}}) {
        auto& list = adjacent[static_cast<std::size_t>(i)];
        if (std::find(list.begin(), list.end(), j) == list.end()) list.push_back(j);
      }
    }
  }
  for (const Vector3d& v : hull.vertices) hull.centroid += v / static_cast<double>(hull.vertices.size());
  for (int axis = 0; axis < 3; ++axis) {
    for (int sign = 0; sign < 2; ++sign) {
      Vector3d dir = Vector3d::Zero();
      dir[axis] = sign == 0 ? 1.0 : -1.0;
      const Vector3d& best = hull.support(dir);
      hull.axis_support[2 * axis + sign] = static_cast<int>(&best - hull.vertices.data());
    }
  }
  hull.neighbour_offsets.push_back(0);
  for (const auto& list : adjacent) {
    hull.neighbours.insert(hull.neighbours.end(), list.begin(), list.end());
    hull.neighbour_offsets.push_back(static_cast<int>(hull.neighbours.size()));
  }
  for (const auto& t : raw.triangles) {
    for (int k = 0; k < 3; ++k) {
      const Vector3d e = points[static_cast<std::size_t>(t[static_cast<std::size_t>((k + 1) % 3)])] -
                         points[static_cast<std::size_t>(t[static_cast<std::size_t>(k)])];
      if (e.norm() > 1e-12) add_direction(hull.edge_directions, e.normalized(), true);
    }
  }
  return hull;
}

}  // namespace

const Eigen::Vector3d& ConvexHull::support(const Eigen::Vector3d& dir) const {
  std::size_t best = 0;
  double best_dot = -std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < vertices.size(); ++i) {
    const double d = vertices[i].dot(dir);
    if (d > best_dot) {
      best_dot = d;
      best = i;
    }
  }
  return vertices[best];
}

int ConvexHull::support_index(const Eigen::Vector3d& dir, int start) const {
  int current = start;
  if (current < 0) {
    int axis = 0;
    dir.cwiseAbs().maxCoeff(&axis);
    current = axis_support[2 * axis + (dir[axis] >= 0.0 ? 0 : 1)];
  }
  double best = vertices[static_cast<std::size_t>(current)].dot(dir);
  // Steepest ascent: each step to the best neighbour of the current vertex.
  for (int from = -1; from != current;) {
    from = current;
    const int* n = neighbours.data() + neighbour_offsets[static_cast<std::size_t>(from)];
    const int* end = neighbours.data() + neighbour_offsets[static_cast<std::size_t>(from) + 1];
    for (; n != end; ++n) {
      const double d = vertices[static_cast<std::size_t>(*n)].dot(dir);
      if (d > best) {
        best = d;
        current = *n;
      }
    }
  }
  return current;
}

ConvexHull convex_hull(const std::vector<Eigen::Vector3d>& points, int max_vertices) {
  const RawHull full = qhull(points);
  if (max_vertices <= 0 || static_cast<int>(full.vertices.size()) <= max_vertices) return assemble(full, points, 0.0);
  if (max_vertices < 4) throw ConvexHullError("a vertex budget below four cannot hold a 3-D hull");

  // The full hull's vertices; every input point is inside their hull, so the farthest input point
  // outside a sub-hull is one of them (the distance outside a convex set is a convex function).
  std::vector<Vector3d> corners;
  for (int v : full.vertices) corners.push_back(points[static_cast<std::size_t>(v)]);

  // A first tetrahedron: an extreme point, the farthest from it, from their line, from their plane.
  std::vector<int> chosen;
  const auto farthest = [&](auto&& score) {
    int best = 0;
    double best_score = -1.0;
    for (std::size_t i = 0; i < corners.size(); ++i) {
      const double s = score(corners[i]);
      if (s > best_score) {
        best_score = s;
        best = static_cast<int>(i);
      }
    }
    return best;
  };
  chosen.push_back(farthest([](const Vector3d& p) { return -p.x(); }));
  const Vector3d a = corners[static_cast<std::size_t>(chosen[0])];
  chosen.push_back(farthest([&](const Vector3d& p) { return (p - a).norm(); }));
  const Vector3d b = corners[static_cast<std::size_t>(chosen[1])];
  chosen.push_back(farthest([&](const Vector3d& p) { return (p - a).cross(b - a).norm(); }));
  const Vector3d c = corners[static_cast<std::size_t>(chosen[2])];
  const Vector3d normal = (b - a).cross(c - a);
  chosen.push_back(farthest([&](const Vector3d& p) { return std::abs((p - a).dot(normal)); }));

  // Greedy: add the corner farthest outside, until the budget is spent.
  for (;;) {
    std::vector<Vector3d> subset;
    for (int i : chosen) subset.push_back(corners[static_cast<std::size_t>(i)]);
    const RawHull hull = qhull(subset);
    int worst = -1;
    double worst_m = 0.0;
    for (std::size_t i = 0; i < corners.size(); ++i) {
      const double d = distance_outside(corners[i], hull, subset);
      if (d > worst_m) {
        worst_m = d;
        worst = static_cast<int>(i);
      }
    }
    if (worst < 0 || static_cast<int>(hull.vertices.size()) >= max_vertices) return assemble(hull, subset, worst_m);
    chosen.push_back(worst);
  }
}

std::vector<std::vector<Eigen::Vector3d>> mesh_part_vertices(const std::filesystem::path& file, const Eigen::Vector3d& scale) {
  Assimp::Importer importer;
  // A DAE's coordinates as written: assimp would turn a Z_UP file into Y-up, but URDF meshes are in
  // their link's frame (the meshes of franka_description are Z_UP Collada files).
  importer.SetPropertyBool(AI_CONFIG_IMPORT_COLLADA_IGNORE_UP_DIRECTION, true);
  const aiScene* scene = importer.ReadFile(file.string(), aiProcess_JoinIdenticalVertices);
  if (scene == nullptr || scene->mRootNode == nullptr) {
    throw std::runtime_error("cannot read mesh " + file.string() + ": " + importer.GetErrorString());
  }
  // Each node that holds meshes is one part, its vertices carried to the file's frame.
  std::vector<std::vector<Vector3d>> parts;
  const auto walk = [&](auto&& self, const aiNode* node, const aiMatrix4x4& T_parent) -> void {
    const aiMatrix4x4 T = T_parent * node->mTransformation;
    std::vector<Vector3d> part;
    for (unsigned m = 0; m < node->mNumMeshes; ++m) {
      const aiMesh* mesh = scene->mMeshes[node->mMeshes[m]];
      for (unsigned i = 0; i < mesh->mNumVertices; ++i) {
        const aiVector3D p = T * mesh->mVertices[i];
        const Vector3d v(scale.x() * p.x, scale.y() * p.y, scale.z() * p.z);
        if (!v.allFinite()) throw std::runtime_error("mesh " + file.string() + " has a vertex that is not finite (NaN or infinite)");
        part.push_back(v);
      }
    }
    if (!part.empty()) parts.push_back(std::move(part));
    for (unsigned c = 0; c < node->mNumChildren; ++c) self(self, node->mChildren[c], T);
  };
  walk(walk, scene->mRootNode, aiMatrix4x4());
  if (parts.empty()) throw std::runtime_error("mesh " + file.string() + " holds no vertices");
  return parts;
}

std::vector<std::shared_ptr<const ConvexHull>> mesh_hulls(const std::filesystem::path& file, const Eigen::Vector3d& scale,
                                                          int max_vertices) {
  using Key = std::tuple<std::string, std::int64_t, double, double, double, int>;
  static std::mutex mutex;
  static std::map<Key, std::vector<std::shared_ptr<const ConvexHull>>> cache;
  std::error_code ec;
  const auto modified = std::filesystem::last_write_time(file, ec);
  const Key key{file.string(), ec ? 0 : static_cast<std::int64_t>(modified.time_since_epoch().count()), scale.x(), scale.y(),
                scale.z(), max_vertices};
  {
    const std::lock_guard<std::mutex> lock(mutex);
    if (const auto it = cache.find(key); it != cache.end()) return it->second;
  }
  std::vector<std::shared_ptr<const ConvexHull>> hulls;
  const std::vector<std::vector<Vector3d>> parts = mesh_part_vertices(file, scale);
  for (std::size_t p = 0; p < parts.size(); ++p) {
    try {
      hulls.push_back(std::make_shared<const ConvexHull>(convex_hull(parts[p], max_vertices)));
    } catch (const ConvexHullError& e) {
      throw std::runtime_error("mesh " + file.string() + (parts.size() > 1 ? ", part " + std::to_string(p + 1) : std::string()) +
                               ": " + e.what());
    }
  }
  const std::lock_guard<std::mutex> lock(mutex);
  cache.emplace(key, hulls);
  return hulls;
}

}  // namespace thorgrasp::grasp
