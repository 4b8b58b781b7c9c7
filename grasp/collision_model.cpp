#include "grasp/collision_model.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace thorgrasp::grasp {
namespace {

using Eigen::Matrix3d;
using Eigen::Vector3d;

// Every shape is a core (a point, a segment, a box or a polytope) grown by a radius: sphere =
// point + r, capsule = segment + r, box = box + 0, hull = polytope + its growth. Distances are
// computed between the cores.
struct Core {
  enum class Kind { Point, Segment, Box, Hull };
  Kind kind = Kind::Point;
  Vector3d c = Vector3d::Zero();  ///< centre, world
  Vector3d u = Vector3d::Zero();  ///< segment: from the centre to one end, world
  Matrix3d R = Matrix3d::Identity();  ///< box, hull: its axes as columns, world
  Vector3d h = Vector3d::Zero();  ///< box: half extents (m)
  const ConvexHull* hull = nullptr;  ///< hull: in the frame (c, R)
  mutable int hint = -1;             ///< hull: the last support vertex, where the next search starts
  double radius_m = 0.0;

  /// The core's farthest point along dir.
  Vector3d support(const Vector3d& dir) const {
    switch (kind) {
      case Kind::Point: return c;
      case Kind::Segment: return u.dot(dir) >= 0.0 ? Vector3d(c + u) : Vector3d(c - u);
      case Kind::Box: {
        const Vector3d d_local = R.transpose() * dir;
        const Vector3d corner(d_local.x() >= 0.0 ? h.x() : -h.x(), d_local.y() >= 0.0 ? h.y() : -h.y(),
                              d_local.z() >= 0.0 ? h.z() : -h.z());
        return c + R * corner;
      }
      case Kind::Hull:
        hint = hull->support_index(R.transpose() * dir, hint);
        return c + R * hull->vertices[static_cast<std::size_t>(hint)];
    }
    return c;
  }

  /// Half the width of a primitive core's projection onto the unit axis L.
  double projected_radius(const Vector3d& L) const {
    switch (kind) {
      case Kind::Point: return 0.0;
      case Kind::Segment: return std::abs(u.dot(L));
      case Kind::Box: return h.x() * std::abs(R.col(0).dot(L)) + h.y() * std::abs(R.col(1).dot(L)) +
                             h.z() * std::abs(R.col(2).dot(L));
      case Kind::Hull: break;  // not symmetric about c: see interval()
    }
    return 0.0;
  }

  /// The core's projection onto the unit axis L: [lo, hi].
  std::pair<double, double> interval(const Vector3d& L) const {
    const double centre = c.dot(L);
    switch (kind) {
      case Kind::Point:
      case Kind::Segment:
      case Kind::Box: {
        const double r = projected_radius(L);
        return {centre - r, centre + r};
      }
      case Kind::Hull: {
        const Vector3d L_local = R.transpose() * L;
        double lo = std::numeric_limits<double>::infinity(), hi = -lo;
        for (const Vector3d& v : hull->vertices) {
          const double d = v.dot(L_local);
          lo = std::min(lo, d);
          hi = std::max(hi, d);
        }
        return {centre + lo, centre + hi};
      }
    }
    return {centre, centre};
  }
};

Core make_core(const Shape& s, const Eigen::Isometry3d& T_world_shape) {
  Core core;
  core.c = T_world_shape.translation();
  switch (s.kind) {
    case Shape::Kind::Sphere:
      core.kind = Core::Kind::Point;
      core.radius_m = s.radius_m;
      break;
    case Shape::Kind::Capsule:
      core.kind = s.half_length_m > 0.0 ? Core::Kind::Segment : Core::Kind::Point;
      core.u = T_world_shape.linear().col(2) * s.half_length_m;
      core.radius_m = s.radius_m;
      break;
    case Shape::Kind::Box:
      core.kind = Core::Kind::Box;
      core.R = T_world_shape.linear();
      core.h = s.half_extents_m;
      break;
    case Shape::Kind::Hull:
      core.kind = Core::Kind::Hull;
      core.R = T_world_shape.linear();
      core.hull = s.hull.get();
      core.radius_m = s.radius_m;
      break;
  }
  return core;
}

// Closest points of two cores: pa on a, pb on b, pa - pb = d * n with n unit (d < 0: penetration).
struct CoreDistance {
  double d = 0.0;
  Vector3d pa = Vector3d::Zero();
  Vector3d pb = Vector3d::Zero();
  Vector3d n = Vector3d::UnitZ();
};

CoreDistance flipped(const CoreDistance& r) { return {r.d, r.pb, r.pa, -r.n}; }

// Some unit vector perpendicular to v (UnitZ for v = 0).
Vector3d any_perpendicular(const Vector3d& v) {
  const Vector3d p = std::abs(v.x()) < 0.9 * v.norm() ? v.cross(Vector3d::UnitX()) : v.cross(Vector3d::UnitY());
  const double norm = p.norm();
  return norm > 0.0 ? Vector3d(p / norm) : Vector3d::UnitZ();
}

// Fills d and n from the witness points; `fallback` is the normal used when they coincide.
CoreDistance from_points(const Vector3d& pa, const Vector3d& pb, const Vector3d& fallback) {
  CoreDistance r;
  r.pa = pa;
  r.pb = pb;
  const Vector3d diff = pa - pb;
  r.d = diff.norm();
  r.n = r.d > 1e-14 ? Vector3d(diff / r.d) : fallback;
  return r;
}

CoreDistance point_point(const Core& a, const Core& b) { return from_points(a.c, b.c, Vector3d::UnitZ()); }

CoreDistance point_segment(const Core& a, const Core& b) {
  const double t = std::clamp((a.c - b.c).dot(b.u) / b.u.squaredNorm(), -1.0, 1.0);
  return from_points(a.c, b.c + t * b.u, any_perpendicular(b.u));
}

// Closest points of two segments c + s u, s in [-1, 1] (Ericson, Real-Time Collision Detection 5.1.9).
CoreDistance segment_segment(const Core& a, const Core& b) {
  const Vector3d r = a.c - b.c;
  const double aa = a.u.squaredNorm(), ee = b.u.squaredNorm(), bb = a.u.dot(b.u);
  const double cc = a.u.dot(r), ff = b.u.dot(r);
  const double denom = aa * ee - bb * bb;
  // Unconstrained minimum in s (s = 0 for parallel segments), then t, then s again when t clamps.
  double s = denom > 1e-12 * aa * ee ? std::clamp((bb * ff - cc * ee) / denom, -1.0, 1.0) : 0.0;
  double t = (bb * s + ff) / ee;
  if (t < -1.0) {
    t = -1.0;
    s = std::clamp((-bb - cc) / aa, -1.0, 1.0);
  } else if (t > 1.0) {
    t = 1.0;
    s = std::clamp((bb - cc) / aa, -1.0, 1.0);
  }
  const Vector3d cross = a.u.cross(b.u);
  const double cross_norm = cross.norm();
  return from_points(a.c + s * a.u, b.c + t * b.u,
                     cross_norm > 1e-12 ? Vector3d(cross / cross_norm) : any_perpendicular(a.u));
}

// A point (a) and a box (b): clamp into the box; inside, the nearest face gives the depth.
CoreDistance point_box(const Core& a, const Core& b) {
  const Vector3d local = b.R.transpose() * (a.c - b.c);
  const Vector3d clamped = local.cwiseMax(-b.h).cwiseMin(b.h);
  const Vector3d outside = local - clamped;
  const double outside2 = outside.squaredNorm();
  CoreDistance r;
  r.pa = a.c;
  if (outside2 > 0.0) {
    r.d = std::sqrt(outside2);
    r.n = b.R * (outside / r.d);
    r.pb = b.c + b.R * clamped;
    return r;
  }
  int face = 0;
  const Vector3d gap = b.h - local.cwiseAbs();
  gap.minCoeff(&face);
  const double sign = local[face] >= 0.0 ? 1.0 : -1.0;
  Vector3d on_face = local;
  on_face[face] = sign * b.h[face];
  r.d = -gap[face];
  r.n = sign * b.R.col(face);
  r.pb = b.c + b.R * on_face;
  return r;
}

// ---- GJK on the Minkowski difference a - b (Gilbert, Johnson, Keerthi 1988) ----

struct SimplexVertex {
  Vector3d w, pa, pb;  ///< w = pa - pb
};

// The closest point to the origin of a sub-simplex, by its vertices and barycentric weights.
struct SubSimplex {
  int n = 0;
  int index[4] = {0, 0, 0, 0};
  double weight[4] = {0, 0, 0, 0};
  Vector3d v = Vector3d::Zero();
};

SubSimplex vertex(const SimplexVertex* s, int i) {
  SubSimplex r;
  r.n = 1;
  r.index[0] = i;
  r.weight[0] = 1.0;
  r.v = s[i].w;
  return r;
}

SubSimplex on_segment(const SimplexVertex* s, int i, int j) {
  const Vector3d ab = s[j].w - s[i].w;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0.0 ? -s[i].w.dot(ab) / len2 : 0.0;
  if (t <= 0.0) return vertex(s, i);
  if (t >= 1.0) return vertex(s, j);
  SubSimplex r;
  r.n = 2;
  r.index[0] = i;
  r.index[1] = j;
  r.weight[0] = 1.0 - t;
  r.weight[1] = t;
  r.v = s[i].w + t * ab;
  return r;
}

// Closest point of a triangle to the origin by its Voronoi regions (Ericson 5.1.5).
SubSimplex on_triangle(const SimplexVertex* s, int ia, int ib, int ic) {
  const Vector3d &a = s[ia].w, &b = s[ib].w, &c = s[ic].w;
  const Vector3d ab = b - a, ac = c - a;
  const double d1 = -ab.dot(a), d2 = -ac.dot(a);
  if (d1 <= 0.0 && d2 <= 0.0) return vertex(s, ia);
  const double d3 = -ab.dot(b), d4 = -ac.dot(b);
  if (d3 >= 0.0 && d4 <= d3) return vertex(s, ib);
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) return on_segment(s, ia, ib);
  const double d5 = -ab.dot(c), d6 = -ac.dot(c);
  if (d6 >= 0.0 && d5 <= d6) return vertex(s, ic);
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) return on_segment(s, ia, ic);
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) return on_segment(s, ib, ic);
  const double sum = va + vb + vc;
  if (!(sum > 0.0)) {
    // Degenerate (collinear) triangle: the best of its edges.
    SubSimplex best = on_segment(s, ia, ib);
    for (const SubSimplex& e : {on_segment(s, ia, ic), on_segment(s, ib, ic)}) {
      if (e.v.squaredNorm() < best.v.squaredNorm()) best = e;
    }
    return best;
  }
  SubSimplex r;
  r.n = 3;
  r.index[0] = ia;
  r.index[1] = ib;
  r.index[2] = ic;
  r.weight[1] = vb / sum;
  r.weight[2] = vc / sum;
  r.weight[0] = 1.0 - r.weight[1] - r.weight[2];
  r.v = a + r.weight[1] * ab + r.weight[2] * ac;
  return r;
}

// Closest point of a tetrahedron to the origin: the best face the origin lies outside of, or the
// whole tetrahedron (n = 4) when it contains the origin (Ericson 5.1.6).
SubSimplex on_tetrahedron(const SimplexVertex* s) {
  static constexpr int kFaces[4][4] = {{0, 1, 2, 3}, {0, 2, 3, 1}, {0, 3, 1, 2}, {1, 3, 2, 0}};
  SubSimplex best;
  double best2 = std::numeric_limits<double>::infinity();
  bool outside_any = false;
  for (const auto& f : kFaces) {
    const Vector3d &a = s[f[0]].w, &b = s[f[1]].w, &c = s[f[2]].w, &d = s[f[3]].w;
    const Vector3d normal = (b - a).cross(c - a);
    const double sign_origin = -a.dot(normal);
    const double sign_opposite = (d - a).dot(normal);
    // A flat tetrahedron cannot tell inside from outside: try every face.
    const bool flat = std::abs(sign_opposite) <= 1e-14 * (d - a).norm() * normal.norm();
    if (!flat && sign_origin * sign_opposite > 0.0) continue;
    outside_any = true;
    const SubSimplex r = on_triangle(s, f[0], f[1], f[2]);
    const double r2 = r.v.squaredNorm();
    if (r2 < best2) {
      best2 = r2;
      best = r;
    }
  }
  if (outside_any) return best;
  SubSimplex inside;
  inside.n = 4;
  for (int i = 0; i < 4; ++i) inside.index[i] = i;
  return inside;  // v = 0
}

struct GjkResult {
  bool intersect = false;
  Vector3d pa = Vector3d::Zero(), pb = Vector3d::Zero();
};

// Closest points of two convex cores (distance 0 and intersect = true when they overlap).
GjkResult gjk(const Core& a, const Core& b) {
  constexpr int kMaxIterations = 64;
  constexpr double kRelativeGap2 = 1e-14;  // stop when |v|^2 - v.w <= this * |v|^2
  SimplexVertex simplex[4];
  double weight[4] = {1.0, 0.0, 0.0, 0.0};
  int n = 1;

  // Start from the support point opposite to the centre difference (a hull's centre: its centroid).
  const auto centre = [](const Core& core) { return core.kind == Core::Kind::Hull ? Vector3d(core.c + core.R * core.hull->centroid) : core.c; };
  Vector3d v = centre(a) - centre(b);
  if (v.squaredNorm() == 0.0) v = Vector3d::UnitX();
  simplex[0].pa = a.support(-v);
  simplex[0].pb = b.support(v);
  simplex[0].w = simplex[0].pa - simplex[0].pb;
  v = simplex[0].w;

  GjkResult result;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    const double vv = v.squaredNorm();
    if (vv <= 1e-28) {
      result.intersect = true;
      break;
    }
    // New support point; converged when it brings no closer bound.
    SimplexVertex w;
    w.pa = a.support(-v);
    w.pb = b.support(v);
    w.w = w.pa - w.pb;
    if (vv - v.dot(w.w) <= kRelativeGap2 * vv + 1e-30) break;
    bool duplicate = false;
    for (int i = 0; i < n; ++i) duplicate = duplicate || (simplex[i].w - w.w).squaredNorm() <= 1e-28;
    if (duplicate) break;
    simplex[n++] = w;

    // Reduce the simplex to the vertices supporting its closest point.
    const SubSimplex sub = n == 2 ? on_segment(simplex, 0, 1)
                           : n == 3 ? on_triangle(simplex, 0, 1, 2)
                                    : on_tetrahedron(simplex);
    if (sub.n == 4) {
      result.intersect = true;
      n = 3;  // the weights still describe the previous triangle
      break;
    }
    SimplexVertex reduced[4];
    for (int i = 0; i < sub.n; ++i) {
      reduced[i] = simplex[sub.index[i]];
      weight[i] = sub.weight[i];
    }
    n = sub.n;
    for (int i = 0; i < n; ++i) simplex[i] = reduced[i];
    const double progress = vv - sub.v.squaredNorm();
    v = sub.v;
    if (progress <= 1e-15 * vv) break;
  }

  // Witness points from the barycentric weights of the final simplex.
  for (int i = 0; i < n; ++i) {
    result.pa += weight[i] * simplex[i].pa;
    result.pb += weight[i] * simplex[i].pb;
  }
  return result;
}

// ---- Separating axes for the pairs with a box or a hull ----

// Tests the face and edge axes of two cores of which one is a box or a hull. Overlapping on every
// axis (true): depth and n give the smallest translation of a along n that separates them.
// Separated (false): n is a separating axis pointing from b towards a.
bool overlap_on_all_axes(const Core& a, const Core& b, double& depth, Vector3d& n) {
  depth = std::numeric_limits<double>::infinity();
  const bool primitives = a.kind != Core::Kind::Hull && b.kind != Core::Kind::Hull;
  const Vector3d centre_diff = a.c - b.c;
  auto test = [&](const Vector3d& axis) {
    double move_plus = 0.0, move_minus = 0.0;  // translation of a along +axis, -axis to separate
    if (primitives) {  // symmetric projections about the centres
      const double c_ab = centre_diff.dot(axis);
      const double reach = a.projected_radius(axis) + b.projected_radius(axis);
      move_plus = reach - c_ab;
      move_minus = reach + c_ab;
    } else {
      const auto [a_lo, a_hi] = a.interval(axis);
      const auto [b_lo, b_hi] = b.interval(axis);
      move_plus = b_hi - a_lo;
      move_minus = a_hi - b_lo;
    }
    if (move_plus < 0.0 || move_minus < 0.0) {
      n = move_plus < 0.0 ? axis : Vector3d(-axis);
      return false;
    }
    if (move_plus < depth) {
      depth = move_plus;
      n = axis;
    }
    if (move_minus < depth) {
      depth = move_minus;
      n = -axis;
    }
    return true;
  };
  // A core's face normals and edge directions (world): a box's three axes serve as both, a
  // segment has one edge, a hull its own lists.
  const auto faces = [&](const Core& core, auto&& visit) {
    if (core.kind == Core::Kind::Box) {
      for (int i = 0; i < 3; ++i) if (!visit(Vector3d(core.R.col(i)))) return false;
    } else if (core.kind == Core::Kind::Hull) {
      for (const Vector3d& f : core.hull->face_normals) if (!visit(Vector3d(core.R * f))) return false;
    }
    return true;
  };
  const auto edges = [&](const Core& core, auto&& visit) {
    if (core.kind == Core::Kind::Segment) return visit(Vector3d(core.u.normalized()));
    if (core.kind == Core::Kind::Box) {
      for (int i = 0; i < 3; ++i) if (!visit(Vector3d(core.R.col(i)))) return false;
    } else if (core.kind == Core::Kind::Hull) {
      for (const Vector3d& e : core.hull->edge_directions) if (!visit(Vector3d(core.R * e))) return false;
    }
    return true;
  };
  if (!faces(a, test) || !faces(b, test)) return false;
  return edges(a, [&](const Vector3d& ea) {
    return edges(b, [&](const Vector3d& eb) {
      const Vector3d axis = ea.cross(eb);
      const double norm = axis.norm();
      return norm <= 1e-9 || test(axis / norm);
    });
  });
}

// Witness points of penetrating cores: shift a out along n by the depth plus a margin, take the
// closest points of the separated pair, and shift a's point back.
CoreDistance penetration(const Core& a, const Core& b, double depth, const Vector3d& n) {
  constexpr double kShift_m = 1e-3;
  const Vector3d shift = (depth + kShift_m) * n;
  Core shifted = a;
  shifted.c += shift;
  const GjkResult g = gjk(shifted, b);
  CoreDistance r;
  r.d = -depth;
  r.n = n;
  r.pa = g.pa - shift;
  r.pb = g.pb;
  return r;
}

CoreDistance core_distance(const Core& a, const Core& b) {
  using K = Core::Kind;
  const bool polytope_a = a.kind == K::Box || a.kind == K::Hull, polytope_b = b.kind == K::Box || b.kind == K::Hull;
  // Point and segment pairs: closed forms.
  if (!polytope_a && !polytope_b) {
    if (a.kind == K::Point && b.kind == K::Point) return point_point(a, b);
    if (a.kind == K::Point) return point_segment(a, b);
    if (b.kind == K::Point) return flipped(point_segment(b, a));
    return segment_segment(a, b);
  }
  // Point and box: closed form.
  if (a.kind == K::Point && b.kind == K::Box) return point_box(a, b);
  if (b.kind == K::Point && a.kind == K::Box) return flipped(point_box(b, a));
  // With a hull: GJK first (the separating-axis test of a hull has many axes, and most pairs are
  // apart), the separating axes only for a penetration's depth and normal.
  double depth = 0.0;
  Vector3d n = Vector3d::UnitZ();
  if (a.kind == K::Hull || b.kind == K::Hull) {
    const GjkResult g = gjk(a, b);
    const Vector3d centres = a.c - b.c;
    if (!g.intersect) return from_points(g.pa, g.pb, centres.norm() > 0.0 ? Vector3d(centres.normalized()) : Vector3d::UnitZ());
    if (overlap_on_all_axes(a, b, depth, n)) return penetration(a, b, depth, n);
    return from_points(g.pa, g.pb, n);  // touching within GJK's tolerance: the distance is ~0
  }
  // The rest (boxes with segments or boxes): separating axes, then GJK for the separated ones.
  if (overlap_on_all_axes(a, b, depth, n)) return penetration(a, b, depth, n);
  const GjkResult g = gjk(a, b);
  return from_points(g.pa, g.pb, n);
}

bool contains(const std::vector<int>& v, int x) { return std::find(v.begin(), v.end(), x) != v.end(); }

}  // namespace

Distance shape_distance(const Shape& a, const Eigen::Isometry3d& T_world_a, const Shape& b,
                        const Eigen::Isometry3d& T_world_b) {
  const Core ca = make_core(a, T_world_a);
  const Core cb = make_core(b, T_world_b);
  const CoreDistance r = core_distance(ca, cb);
  // Grow the cores by their radii along the normal.
  Distance out;
  out.distance_m = r.d - ca.radius_m - cb.radius_m;
  out.link = a.link;
  out.normal_world = r.n;
  out.point_robot_world = r.pa - ca.radius_m * r.n;
  out.point_other_world = r.pb + cb.radius_m * r.n;
  return out;
}

double bounding_radius(const Shape& shape) {
  switch (shape.kind) {
    case Shape::Kind::Sphere: return shape.radius_m;
    case Shape::Kind::Capsule: return shape.half_length_m + shape.radius_m;
    case Shape::Kind::Box: return shape.half_extents_m.norm();
    case Shape::Kind::Hull: {
      double r = 0.0;
      for (const Eigen::Vector3d& v : shape.hull->vertices) r = std::max(r, v.norm());
      return r + shape.radius_m;
    }
  }
  return std::numeric_limits<double>::infinity();
}

Shape box_shape(const Eigen::Vector3d& half_extents_m) {
  Shape s;
  s.kind = Shape::Kind::Box;
  s.half_extents_m = half_extents_m;
  return s;
}

CollisionModel::CollisionModel(const RobotModel& model, double inflate_m) {
  for (std::size_t l = 0; l < model.links.size(); ++l) {
    for (const Geometry& g : model.links[l].collisions) {
      Shape s;
      s.link = static_cast<int>(l);
      s.T_link_shape = g.T_link_geometry;
      switch (g.kind) {
        case Geometry::Kind::Sphere:
          s.kind = Shape::Kind::Sphere;
          s.radius_m = g.radius_m + inflate_m;
          break;
        case Geometry::Kind::Cylinder:
          s.kind = Shape::Kind::Capsule;
          s.radius_m = g.radius_m + inflate_m;
          s.half_length_m = 0.5 * g.length_m;
          break;
        case Geometry::Kind::Box:
          s.kind = Shape::Kind::Box;
          s.half_extents_m = 0.5 * g.size_m + Eigen::Vector3d::Constant(inflate_m);
          break;
        case Geometry::Kind::Mesh:
          // Each part's hull, in the mesh's frame scaled as the URDF says.
          for (const std::shared_ptr<const ConvexHull>& hull : g.hulls) {
            Shape part = s;
            part.kind = Shape::Kind::Hull;
            part.hull = hull;
            part.radius_m = hull->outside_m + inflate_m;
            shapes_.push_back(part);
          }
          continue;
      }
      shapes_.push_back(s);
    }
  }
  for (const Shape& s : shapes_) bound_m_.push_back(bounding_radius(s));
}

Eigen::Isometry3d CollisionModel::shape_pose(const Kinematics& kin, int shape) const {
  const Shape& s = shapes_[shape];
  return kin.link_pose(s.link) * s.T_link_shape;
}

namespace {

// A bounding sphere's lower bound on a distance, rounded down by this much so that rounding never
// leaves out a shape whose distance equals the bound
constexpr double kBoundSlackM = 1e-9;

}  // namespace

std::vector<Distance> CollisionModel::distances(const Kinematics& kin, const Cuboid& obstacle,
                                                const std::vector<int>& skip_links, double within_m) const {
  std::vector<Distance> out;
  distances(kin, obstacle, skip_links, out, within_m);
  return out;
}

void CollisionModel::distances(const Kinematics& kin, const Cuboid& obstacle, const std::vector<int>& skip_links,
                               std::vector<Distance>& out, double within_m) const {
  out.clear();
  const Shape box = box_shape(obstacle.half_extents_m);
  const Eigen::Isometry3d T_box_world = obstacle.T_world_box.inverse();
  for (std::size_t i = 0; i < shapes_.size(); ++i) {
    if (contains(skip_links, shapes_[i].link)) continue;
    const Eigen::Isometry3d T_world_shape = shape_pose(kin, static_cast<int>(i));
    if (within_m < kEverything) {
      // The shape lies within its sphere: it is at least the sphere's distance from the box
      const Eigen::Vector3d c_box = T_box_world * T_world_shape.translation();
      const double beyond_m = (c_box.cwiseAbs() - obstacle.half_extents_m).cwiseMax(0.0).norm() - bound_m_[i];
      if (beyond_m - kBoundSlackM > within_m) continue;
    }
    Distance d = shape_distance(shapes_[i], T_world_shape, box, obstacle.T_world_box);
    d.shape = static_cast<int>(i);
    out.push_back(d);
  }
}

std::vector<Distance> CollisionModel::distances(const Kinematics& a, const CollisionModel& other, const Kinematics& b,
                                                double within_m) const {
  // The other robot's shape poses once, then every pair.
  std::vector<Eigen::Isometry3d> poses_b(other.shapes_.size());
  for (std::size_t j = 0; j < poses_b.size(); ++j) poses_b[j] = other.shape_pose(b, static_cast<int>(j));
  std::vector<Distance> out;
  out.reserve(shapes_.size() * other.shapes_.size());
  for (std::size_t i = 0; i < shapes_.size(); ++i) {
    const Eigen::Isometry3d T_world_a = shape_pose(a, static_cast<int>(i));
    for (std::size_t j = 0; j < other.shapes_.size(); ++j) {
      if (within_m < kEverything) {
        const double beyond_m = (T_world_a.translation() - poses_b[j].translation()).norm() - bound_m_[i] - other.bound_m_[j];
        if (beyond_m - kBoundSlackM > within_m) continue;
      }
      Distance d = shape_distance(shapes_[i], T_world_a, other.shapes_[j], poses_b[j]);
      d.shape = static_cast<int>(i);
      d.other_shape = static_cast<int>(j);
      out.push_back(d);
    }
  }
  return out;
}

Eigen::RowVectorXd CollisionModel::gradient(const Kinematics& kin, const Distance& d) const {
  Eigen::RowVectorXd g(kin.model().dof());
  kin.linear_projection(d.link, d.point_robot_world, d.normal_world, g);
  return g;
}


namespace {

/// near_shape for a point given in the shape's frame.
bool near_shape_local(const Shape& shape, const Eigen::Vector3d& p, double padding_m) {
  switch (shape.kind) {
    case Shape::Kind::Sphere: return p.norm() <= shape.radius_m + padding_m;
    case Shape::Kind::Capsule: {
      const double z = std::clamp(p.z(), -shape.half_length_m, shape.half_length_m);
      return (p - Eigen::Vector3d(0.0, 0.0, z)).norm() <= shape.radius_m + padding_m;
    }
    case Shape::Kind::Box: {
      const Eigen::Vector3d outside = (p.cwiseAbs() - shape.half_extents_m).cwiseMax(0.0);
      return outside.norm() <= padding_m;
    }
    case Shape::Kind::Hull: {
      const ConvexHull& hull = *shape.hull;
      const double reach_m = shape.radius_m + padding_m;
      for (std::size_t f = 0; f < hull.face_normals.size(); ++f) {
        if (hull.face_normals[f].dot(p) - hull.face_offsets[f] > reach_m) return false;
      }
      return true;
    }
  }
  return false;
}

}  // namespace

bool near_shape(const Shape& shape, const Eigen::Isometry3d& T_world_shape, const Eigen::Vector3d& p_world,
                double padding_m) {
  return near_shape_local(shape, T_world_shape.inverse() * p_world, padding_m);
}

SelfFilter::SelfFilter(const CollisionModel& model, double padding_m) : model_(&model), padding_m_(padding_m) {
  // A sphere about each shape's origin that holds the padded shape.
  for (const Shape& s : model.shapes()) bound_m_.push_back(bounding_radius(s) + padding_m);
  poses_.resize(bound_m_.size());
  inverses_.resize(bound_m_.size());
}

void SelfFilter::update(const Kinematics& kin) {
  box_.setEmpty();
  for (std::size_t i = 0; i < poses_.size(); ++i) {
    poses_[i] = model_->shape_pose(kin, static_cast<int>(i));
    inverses_[i] = poses_[i].inverse();
    const Eigen::Vector3d c = poses_[i].translation();
    box_.extend(c - Eigen::Vector3d::Constant(bound_m_[i]));
    box_.extend(c + Eigen::Vector3d::Constant(bound_m_[i]));
  }
}

std::vector<SelfFilter::Bound> SelfFilter::bounds() const {
  std::vector<Bound> out;
  out.reserve(poses_.size());
  for (std::size_t i = 0; i < poses_.size(); ++i) out.push_back({poses_[i].translation(), bound_m_[i]});
  return out;
}

bool SelfFilter::contains(const Eigen::Vector3d& p_world) const {
  if (!box_.contains(p_world)) return false;
  for (std::size_t i = 0; i < poses_.size(); ++i) {
    if (near_in_box(i, p_world)) return true;
  }
  return false;
}

bool SelfFilter::near(std::size_t shape, const Eigen::Vector3d& p_world) const {
  return box_.contains(p_world) && near_in_box(shape, p_world);
}

bool SelfFilter::near_in_box(std::size_t shape, const Eigen::Vector3d& p_world) const {
  if ((p_world - poses_[shape].translation()).squaredNorm() > bound_m_[shape] * bound_m_[shape]) return false;
  return near_shape_local(model_->shapes()[shape], inverses_[shape] * p_world, padding_m_);
}

}  // namespace thorgrasp::grasp
