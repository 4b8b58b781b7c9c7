#pragma once
// Convex hulls of a robot's collision meshes for the controller's collision model: the hull's
// vertices (for GJK's support function), its face planes and its edge directions (for the
// separating axes of a penetration), simplified to a vertex budget with a measured, conservative
// error.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace thorgrasp::grasp {

/// A point set that has no convex hull (fewer than four points, all in one plane or not finite).
class ConvexHullError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// A convex polytope in its own frame.
struct ConvexHull {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3d> face_normals;  ///< unit, outward; one per distinct face direction
  std::vector<double> face_offsets;           ///< n . x <= offset inside (one per face_normals entry)
  std::vector<Eigen::Vector3d> edge_directions;  ///< unit; one per distinct (unsigned) direction
  /// How far the points the hull was made from reach outside it (m, >= 0): 0 for the exact hull,
  /// the simplification's error for one cut to a vertex budget. A collision model grows the hull
  /// by this much, so that the simplified hull still holds every input point.
  double outside_m = 0.0;

  /// Each vertex's neighbours along the hull's edges: neighbours[neighbour_offsets[i] ..
  /// neighbour_offsets[i + 1]).
  std::vector<int> neighbour_offsets;
  std::vector<int> neighbours;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< of the vertices
  int axis_support[6] = {0, 0, 0, 0, 0, 0};  ///< the support vertex along +x, -x, +y, -y, +z, -z

  /// The vertex farthest along `dir` (hull frame), by trying every vertex.
  const Eigen::Vector3d& support(const Eigen::Vector3d& dir) const;
  /// The index of a vertex farthest along `dir`, climbing from vertex `start` to a neighbour
  /// farther along it until none is: on a convex polytope the first vertex without a farther
  /// neighbour is a farthest one. From the previous answer, as GJK asks, a few steps; `start` < 0:
  /// from the support vertex of the axis direction nearest `dir`.
  int support_index(const Eigen::Vector3d& dir, int start) const;
};

/// The convex hull of `points`. With `max_vertices` > 0 and a hull of more vertices, the hull is
/// cut to that many: vertices are added greedily, each time the input point farthest outside the
/// hull of those chosen so far, and `outside_m` is the distance of the farthest point left outside.
/// Throws ConvexHullError for a set without a 3-D hull.
ConvexHull convex_hull(const std::vector<Eigen::Vector3d>& points, int max_vertices = 0);

/// The vertices of each part of a mesh file (any format assimp reads: OBJ, STL, DAE, PLY), in the
/// file's frame, scaled per axis. A part is one mesh of the file (an OBJ object or group, a DAE
/// geometry); a non-convex link is described as several parts, each convex.
/// Throws std::runtime_error naming the file when it cannot be read or holds no vertices.
std::vector<std::vector<Eigen::Vector3d>> mesh_part_vertices(const std::filesystem::path& file,
                                                            const Eigen::Vector3d& scale = Eigen::Vector3d::Ones());

/// The hulls of a mesh file's parts, each cut to `max_vertices`; computed once per file, scale and
/// budget in a process and shared after (the file's modification time is part of the key).
std::vector<std::shared_ptr<const ConvexHull>> mesh_hulls(const std::filesystem::path& file, const Eigen::Vector3d& scale,
                                                          int max_vertices);

}  // namespace thorgrasp::grasp
