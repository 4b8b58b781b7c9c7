#include "grasp/collision_model.hpp"
#include "grasp/convex_hull.hpp"

#include <BulletCollision/CollisionShapes/btBoxShape.h>
#include <BulletCollision/CollisionShapes/btCapsuleShape.h>
#include <BulletCollision/CollisionShapes/btConvexHullShape.h>
#include <BulletCollision/CollisionShapes/btSphereShape.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkEpaPenetrationDepthSolver.h>
#include <BulletCollision/NarrowPhaseCollision/btGjkPairDetector.h>
#include <BulletCollision/NarrowPhaseCollision/btPointCollector.h>
#include <BulletCollision/NarrowPhaseCollision/btVoronoiSimplexSolver.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>

#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using test_support::kPandaUrdf;
using test_support::random_pose;
using test_support::random_q;
using Eigen::Isometry3d;
using Eigen::Vector3d;

// ---- Bullet as the reference ----

std::unique_ptr<btConvexShape> to_bullet(const Shape& s) {
  switch (s.kind) {
    case Shape::Kind::Sphere: return std::make_unique<btSphereShape>(s.radius_m);  // margin = radius
    case Shape::Kind::Capsule:
      return std::make_unique<btCapsuleShapeZ>(s.radius_m, 2.0 * s.half_length_m);  // margin = radius
    case Shape::Kind::Box: {
      auto box = std::make_unique<btBoxShape>(btVector3(s.half_extents_m.x(), s.half_extents_m.y(), s.half_extents_m.z()));
      box->setMargin(0.0);  // sharp corners, the full half extents
      return box;
    }
    case Shape::Kind::Hull: {
      auto hull = std::make_unique<btConvexHullShape>();
      for (const Vector3d& v : s.hull->vertices) hull->addPoint(btVector3(v.x(), v.y(), v.z()), false);
      hull->recalcLocalAabb();
      hull->setMargin(s.radius_m);  // Bullet grows a hull by its margin as the model grows it by its radius
      return hull;
    }
  }
  return nullptr;
}

btTransform to_bullet(const Isometry3d& T) {
  const Eigen::Matrix3d& R = T.linear();
  return btTransform(btMatrix3x3(R(0, 0), R(0, 1), R(0, 2), R(1, 0), R(1, 1), R(1, 2), R(2, 0), R(2, 1), R(2, 2)),
                     btVector3(T.translation().x(), T.translation().y(), T.translation().z()));
}

// Bullet's signed distance (GJK, EPA when the cores overlap) between two of our shapes.
double bullet_distance(const Shape& a, const Isometry3d& T_world_a, const Shape& b, const Isometry3d& T_world_b) {
  const auto shape_a = to_bullet(a);
  const auto shape_b = to_bullet(b);
  btVoronoiSimplexSolver simplex;
  btGjkEpaPenetrationDepthSolver epa;
  btGjkPairDetector detector(shape_a.get(), shape_b.get(), &simplex, &epa);
  btGjkPairDetector::ClosestPointInput input;
  input.m_transformA = to_bullet(T_world_a);
  input.m_transformB = to_bullet(T_world_b);
  input.m_maximumDistanceSquared = BT_LARGE_FLOAT;
  btPointCollector output;
  detector.getClosestPoints(input, output, nullptr);
  EXPECT_TRUE(output.m_hasResult);
  return output.m_distance;
}

// ---- Closed-form signed distance of a point to a shape, for surface checks ----

double point_sdf(const Shape& s, const Isometry3d& T_world_shape, const Vector3d& p_world) {
  const Vector3d p = T_world_shape.inverse() * p_world;
  switch (s.kind) {
    case Shape::Kind::Sphere: return p.norm() - s.radius_m;
    case Shape::Kind::Capsule: {
      const double z = std::clamp(p.z(), -s.half_length_m, s.half_length_m);
      return (p - Vector3d(0, 0, z)).norm() - s.radius_m;
    }
    case Shape::Kind::Box: {
      const Vector3d q = p.cwiseAbs() - s.half_extents_m;
      return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
    }
    case Shape::Kind::Hull: break;  // not used: the hull tests compare with Bullet and with boxes
  }
  return 0.0;
}

// ---- Random shapes and poses ----

Shape random_shape(Shape::Kind kind, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> size(0.01, 0.1);
  Shape s;
  s.kind = kind;
  s.radius_m = size(rng) * 0.7;
  s.half_length_m = size(rng) * 1.2;
  s.half_extents_m = Vector3d(size(rng), size(rng), size(rng));
  return s;
}

const char* name(Shape::Kind k) {
  return k == Shape::Kind::Sphere ? "sphere" : k == Shape::Kind::Capsule ? "capsule" : "box";
}

constexpr Shape::Kind kKinds[3] = {Shape::Kind::Sphere, Shape::Kind::Capsule, Shape::Kind::Box};

// ---- shape_distance ----

// Separated pairs to 1e-6 m, penetrating pairs (Bullet's EPA is accurate to ~1e-4 m) to 2e-4 m.
TEST(ShapeDistance, EqualsBulletGjkEpaForEveryKindPair) {
  std::mt19937_64 rng(1);
  for (Shape::Kind ka : kKinds) {
    for (Shape::Kind kb : kKinds) {
      int separated = 0, penetrating = 0;
      for (int trial = 0; trial < 400; ++trial) {
        const Shape a = random_shape(ka, rng), b = random_shape(kb, rng);
        const Isometry3d Ta = random_pose(rng, 0.1), Tb = random_pose(rng, 0.1);
        const double expected = bullet_distance(a, Ta, b, Tb);
        const Distance d = shape_distance(a, Ta, b, Tb);
        if (expected > 1e-4) {
          ++separated;
          EXPECT_NEAR(d.distance_m, expected, 1e-6) << name(ka) << "-" << name(kb) << " trial " << trial;
        } else if (expected < -1e-4) {
          ++penetrating;
          EXPECT_NEAR(d.distance_m, expected, 2e-4) << name(ka) << "-" << name(kb) << " trial " << trial;
        }
      }
      // Both regimes must have been exercised.
      EXPECT_GT(separated, 50) << name(ka) << "-" << name(kb);
      EXPECT_GT(penetrating, 50) << name(ka) << "-" << name(kb);
    }
  }
}

// A random convex polytope: the hull of 6 to 30 points in a random box, grown by up to 1 cm.
Shape random_hull(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> size(0.01, 0.1), unit(-1.0, 1.0), growth(0.0, 0.01);
  const Vector3d half(size(rng), size(rng), size(rng));
  std::vector<Vector3d> points(static_cast<std::size_t>(std::uniform_int_distribution<int>(6, 30)(rng)));
  for (Vector3d& p : points) p = Vector3d(unit(rng), unit(rng), unit(rng)).cwiseProduct(half);
  Shape s;
  s.kind = Shape::Kind::Hull;
  s.hull = std::make_shared<const ConvexHull>(convex_hull(points));
  s.radius_m = growth(rng);
  return s;
}

// Hulls against every kind, hulls included: as for the primitives, separated pairs to 1e-6 m,
// penetrating ones to Bullet's EPA accuracy.
TEST(ShapeDistance, HullPairsEqualBulletGjkEpa) {
  std::mt19937_64 rng(11);
  for (const Shape::Kind kb : {Shape::Kind::Sphere, Shape::Kind::Capsule, Shape::Kind::Box, Shape::Kind::Hull}) {
    int separated = 0, penetrating = 0;
    for (int trial = 0; trial < 400; ++trial) {
      const Shape a = random_hull(rng);
      const Shape b = kb == Shape::Kind::Hull ? random_hull(rng) : random_shape(kb, rng);
      const Isometry3d Ta = random_pose(rng, 0.1), Tb = random_pose(rng, 0.1);
      const double expected = bullet_distance(a, Ta, b, Tb);
      for (const bool swapped : {false, true}) {
        const Distance d = swapped ? shape_distance(b, Tb, a, Ta) : shape_distance(a, Ta, b, Tb);
        if (expected > 1e-4) {
          EXPECT_NEAR(d.distance_m, expected, 1e-6) << "hull-" << static_cast<int>(kb) << " trial " << trial << " swapped " << swapped;
        } else if (expected < -1e-4) {
          EXPECT_NEAR(d.distance_m, expected, 2e-4) << "hull-" << static_cast<int>(kb) << " trial " << trial << " swapped " << swapped;
        }
        // The witness points are distance * normal apart.
        EXPECT_LT((d.point_robot_world - d.point_other_world - d.distance_m * d.normal_world).norm(), 1e-6);
      }
      separated += expected > 1e-4;
      penetrating += expected < -1e-4;
    }
    EXPECT_GT(separated, 50) << static_cast<int>(kb);
    EXPECT_GT(penetrating, 50) << static_cast<int>(kb);
  }
}

// The hull of a box's eight corners is that box: same distances to every kind, separated or not
// (the hull takes the general polytope path, the box its own), to 1e-9 m.
TEST(ShapeDistance, TheHullOfABoxIsTheBox) {
  std::mt19937_64 rng(12);
  for (int trial = 0; trial < 300; ++trial) {
    const Shape box = random_shape(Shape::Kind::Box, rng);
    std::vector<Vector3d> corners;
    for (int i = 0; i < 8; ++i) {
      corners.push_back(Vector3d(i & 1 ? 1 : -1, i & 2 ? 1 : -1, i & 4 ? 1 : -1).cwiseProduct(box.half_extents_m));
    }
    Shape hull;
    hull.kind = Shape::Kind::Hull;
    hull.hull = std::make_shared<const ConvexHull>(convex_hull(corners));
    const Isometry3d Ta = random_pose(rng, 0.1), Tb = random_pose(rng, 0.1);
    for (const Shape::Kind kb : kKinds) {
      const Shape other = random_shape(kb, rng);
      EXPECT_NEAR(shape_distance(hull, Ta, other, Tb).distance_m, shape_distance(box, Ta, other, Tb).distance_m, 1e-9)
          << name(kb) << " trial " << trial;
    }
  }
}

// The witness points lie on the two surfaces, and their difference is distance * normal.
TEST(ShapeDistance, WitnessPointsLieOnTheSurfaces) {
  std::mt19937_64 rng(2);
  for (Shape::Kind ka : kKinds) {
    for (Shape::Kind kb : kKinds) {
      for (int trial = 0; trial < 200; ++trial) {
        const Shape a = random_shape(ka, rng), b = random_shape(kb, rng);
        const Isometry3d Ta = random_pose(rng, 0.15), Tb = random_pose(rng, 0.15);
        const Distance d = shape_distance(a, Ta, b, Tb);
        EXPECT_NEAR(point_sdf(a, Ta, d.point_robot_world), 0.0, 1e-9) << name(ka) << "-" << name(kb);
        EXPECT_NEAR(point_sdf(b, Tb, d.point_other_world), 0.0, 1e-9) << name(ka) << "-" << name(kb);
        EXPECT_NEAR(d.normal_world.norm(), 1.0, 1e-12);
        EXPECT_LT((d.point_robot_world - d.point_other_world - d.distance_m * d.normal_world).norm(), 1e-9)
            << name(ka) << "-" << name(kb) << " d " << d.distance_m;
      }
    }
  }
}

// Translating shape a by t changes the distance at the rate normal . t (central differences; points
// where the one-sided derivatives differ, the kinks of the penetration depth, are skipped).
TEST(ShapeDistance, NormalIsTheGradientUnderTranslation) {
  std::mt19937_64 rng(3);
  const double h = 1e-6;
  for (Shape::Kind ka : kKinds) {
    for (Shape::Kind kb : kKinds) {
      int checked = 0;
      const int trials = 200;
      for (int trial = 0; trial < trials; ++trial) {
        const Shape a = random_shape(ka, rng), b = random_shape(kb, rng);
        const Isometry3d Ta = random_pose(rng, 0.15), Tb = random_pose(rng, 0.15);
        const Distance d = shape_distance(a, Ta, b, Tb);
        Vector3d gradient_fd;
        bool smooth = true;
        for (int axis = 0; axis < 3; ++axis) {
          Isometry3d Tp = Ta, Tm = Ta;
          Tp.translation()[axis] += h;
          Tm.translation()[axis] -= h;
          const double dp = shape_distance(a, Tp, b, Tb).distance_m, dm = shape_distance(a, Tm, b, Tb).distance_m;
          smooth = smooth && std::abs((dp - d.distance_m) - (d.distance_m - dm)) < 1e-3 * h;
          gradient_fd[axis] = (dp - dm) / (2 * h);
        }
        if (!smooth) continue;
        ++checked;
        EXPECT_LT((gradient_fd - d.normal_world).norm(), 1e-5) << name(ka) << "-" << name(kb) << " d " << d.distance_m;
      }
      EXPECT_GT(checked, trials * 9 / 10) << name(ka) << "-" << name(kb);
    }
  }
}

// Exact distance of two separated boxes (or a segment and a box) by enumerating their features:
// vertices against the other box, edges against edges.
double segment_segment_distance(const Vector3d& p1, const Vector3d& q1, const Vector3d& p2, const Vector3d& q2) {
  // For each s the best t is a clamped projection; the distance is convex in s: ternary search.
  const Vector3d d1 = q1 - p1, d2 = q2 - p2;
  auto at = [&](double s) {
    const Vector3d p = p1 + s * d1;
    const double t = std::clamp((p - p2).dot(d2) / d2.squaredNorm(), 0.0, 1.0);
    return (p - p2 - t * d2).norm();
  };
  double lo = 0.0, hi = 1.0;
  for (int i = 0; i < 100; ++i) {
    const double m1 = lo + (hi - lo) / 3, m2 = hi - (hi - lo) / 3;
    if (at(m1) < at(m2)) {
      hi = m2;
    } else {
      lo = m1;
    }
  }
  return std::min({at(0.5 * (lo + hi)), at(0.0), at(1.0)});
}

struct Features {
  std::vector<Vector3d> vertices;
  std::vector<std::pair<Vector3d, Vector3d>> edges;
};

Features features(const Shape& s, const Isometry3d& T) {
  Features f;
  if (s.kind == Shape::Kind::Capsule) {
    f.vertices = {T * Vector3d(0, 0, -s.half_length_m), T * Vector3d(0, 0, s.half_length_m)};
    f.edges = {{f.vertices[0], f.vertices[1]}};
    return f;
  }
  for (int i = 0; i < 8; ++i) {
    f.vertices.push_back(T * Vector3d((i & 1 ? 1 : -1) * s.half_extents_m.x(), (i & 2 ? 1 : -1) * s.half_extents_m.y(),
                                      (i & 4 ? 1 : -1) * s.half_extents_m.z()));
  }
  for (int i = 0; i < 8; ++i) {
    for (int k = 0; k < 3; ++k) {
      if (!(i & (1 << k))) f.edges.push_back({f.vertices[i], f.vertices[i | (1 << k)]});
    }
  }
  return f;
}

double enumerated_distance(const Shape& a, const Isometry3d& Ta, const Shape& b, const Isometry3d& Tb) {
  const Features fa = features(a, Ta), fb = features(b, Tb);
  double best = std::numeric_limits<double>::infinity();
  for (const Vector3d& v : fa.vertices) best = std::min(best, point_sdf(b, Tb, v));
  if (b.kind == Shape::Kind::Box && a.kind == Shape::Kind::Box) {
    for (const Vector3d& v : fb.vertices) best = std::min(best, point_sdf(a, Ta, v));
  }
  for (const auto& [p1, q1] : fa.edges) {
    for (const auto& [p2, q2] : fb.edges) best = std::min(best, segment_segment_distance(p1, q1, p2, q2));
  }
  return best - (a.kind == Shape::Kind::Capsule ? a.radius_m : 0.0);
}

TEST(ShapeDistance, SeparatedBoxPairsEqualFeatureEnumeration) {
  std::mt19937_64 rng(13);
  for (Shape::Kind ka : {Shape::Kind::Capsule, Shape::Kind::Box}) {
    int separated = 0;
    for (int trial = 0; trial < 300; ++trial) {
      const Shape a = random_shape(ka, rng), b = random_shape(Shape::Kind::Box, rng);
      const Isometry3d Ta = random_pose(rng, 0.15), Tb = random_pose(rng, 0.15);
      const Distance d = shape_distance(a, Ta, b, Tb);
      if (d.distance_m <= 1e-4) continue;
      ++separated;
      EXPECT_NEAR(d.distance_m, enumerated_distance(a, Ta, b, Tb), 1e-9) << name(ka) << " trial " << trial;
    }
    EXPECT_GT(separated, 100) << name(ka);
  }
}

// The penetration depth is the shortest translation that separates the shapes: moving a by
// |d| + 1e-6 along the normal leaves them 1e-6 m apart, moving it by |d| in any other direction
// leaves them overlapping.
TEST(ShapeDistance, PenetrationDepthIsTheShortestSeparatingTranslation) {
  std::mt19937_64 rng(14);
  std::normal_distribution<double> gauss;
  for (Shape::Kind ka : kKinds) {
    for (Shape::Kind kb : kKinds) {
      int penetrating = 0;
      for (int trial = 0; trial < 300; ++trial) {
        const Shape a = random_shape(ka, rng), b = random_shape(kb, rng);
        const Isometry3d Ta = random_pose(rng, 0.1), Tb = random_pose(rng, 0.1);
        const Distance d = shape_distance(a, Ta, b, Tb);
        if (d.distance_m > -1e-3) continue;
        ++penetrating;
        const double depth = -d.distance_m;
        const Isometry3d T_out = Eigen::Translation3d((depth + 1e-6) * d.normal_world) * Ta;
        EXPECT_NEAR(shape_distance(a, T_out, b, Tb).distance_m, 1e-6, 1e-10) << name(ka) << "-" << name(kb);
        for (int k = 0; k < 50; ++k) {
          const Vector3d u = Vector3d(gauss(rng), gauss(rng), gauss(rng)).normalized();
          if ((u - d.normal_world).norm() < 1e-3) continue;
          const Isometry3d T_moved = Eigen::Translation3d(depth * u) * Ta;
          EXPECT_LT(shape_distance(a, T_moved, b, Tb).distance_m, 1e-12) << name(ka) << "-" << name(kb);
        }
      }
      EXPECT_GT(penetrating, 30) << name(ka) << "-" << name(kb);
    }
  }
}

// Hand-checked configurations: exact distances from elementary geometry.
TEST(ShapeDistance, KnownConfigurations) {
  Shape sphere;
  sphere.radius_m = 0.05;
  Shape capsule;
  capsule.kind = Shape::Kind::Capsule;
  capsule.radius_m = 0.02;
  capsule.half_length_m = 0.1;
  const Shape box = box_shape(Vector3d(0.1, 0.2, 0.3));
  auto at = [](double x, double y, double z) { return Isometry3d(Eigen::Translation3d(x, y, z)); };

  // Sphere 0.1 m above the box's top face; sphere sunk 0.01 m into it.
  EXPECT_NEAR(shape_distance(sphere, at(0, 0, 0.45), box, Isometry3d::Identity()).distance_m, 0.1, 1e-12);
  const Distance sunk = shape_distance(sphere, at(0.02, 0, 0.34), box, Isometry3d::Identity());
  EXPECT_NEAR(sunk.distance_m, -0.01, 1e-12);
  EXPECT_LT((sunk.normal_world - Vector3d::UnitZ()).norm(), 1e-12);
  // Capsule lying along x, 0.05 m beside the box's +y face, and diagonal off its corner edge.
  Isometry3d T_capsule = at(0, 0.27, 0) * Eigen::AngleAxisd(M_PI / 2, Vector3d::UnitY());
  EXPECT_NEAR(shape_distance(capsule, T_capsule, box, Isometry3d::Identity()).distance_m, 0.05, 1e-12);
  T_capsule = at(0.2, 0.3, 0);  // axis along z, parallel to the box's x-y corner edge
  EXPECT_NEAR(shape_distance(capsule, T_capsule, box, Isometry3d::Identity()).distance_m, std::hypot(0.1, 0.1) - 0.02,
              1e-12);
  // Two unit-ish boxes, one turned 45 degrees about z: its edge faces the other's face.
  const Shape cube = box_shape(Vector3d(0.05, 0.05, 0.05));
  const Isometry3d T_turned = at(0.2, 0, 0) * Eigen::AngleAxisd(M_PI / 4, Vector3d::UnitZ());
  EXPECT_NEAR(shape_distance(cube, Isometry3d::Identity(), cube, T_turned).distance_m, 0.15 - 0.05 * std::sqrt(2.0),
              1e-12);
  // The same pair pushed together until the edge is 0.01 m deep into the face.
  const Isometry3d T_deep = at(0.05 + 0.05 * std::sqrt(2.0) - 0.01, 0, 0) * Eigen::AngleAxisd(M_PI / 4, Vector3d::UnitZ());
  const Distance deep = shape_distance(cube, Isometry3d::Identity(), cube, T_deep);
  EXPECT_NEAR(deep.distance_m, -0.01, 1e-12);
  EXPECT_LT((deep.normal_world + Vector3d::UnitX()).norm(), 1e-12);
}

// ---- The Panda's collision model ----

class PandaCollision : public ::testing::Test {
 protected:
  RobotModel model = load_urdf(kPandaUrdf);
  CollisionModel collision{model};

  // A shape's world pose from forward_kinematics, independently of Kinematics and shape_pose().
  Isometry3d fk_shape_pose(const Isometry3d& T_world_base, const Eigen::VectorXd& q, double finger_m, int shape) const {
    const Shape& s = collision.shapes()[shape];
    return T_world_base * forward_kinematics(model, q, finger_m)[s.link] * s.T_link_shape;
  }

  // Every robot shape's distance to `trials` random cuboids, at random configurations, equals
  // Bullet's for the same shapes placed by forward_kinematics: separated to 1e-6 m, penetrating to
  // 2e-4 m, with both regimes exercised.
  void expect_cuboid_distances_equal_bullet(std::uint64_t seed, int trials) const {
    std::mt19937_64 rng(seed);
    const Isometry3d T_world_base = Isometry3d(Eigen::Translation3d(0.1, -0.2, 0.05) * Eigen::AngleAxisd(0.3, Vector3d::UnitZ()));
    Kinematics kin(model, T_world_base);
    int separated = 0, penetrating = 0;
    for (int trial = 0; trial < trials; ++trial) {
      const Eigen::VectorXd q = random_q(model, rng);
      const double finger_m = std::uniform_real_distribution<double>(0.0, 0.04)(rng);
      kin.update(q, finger_m);
      Cuboid cuboid = random_cuboid(rng);
      cuboid.T_world_box = T_world_base * cuboid.T_world_box;
      const std::vector<Distance> distances = collision.distances(kin, cuboid);
      ASSERT_EQ(distances.size(), collision.shapes().size());
      for (const Distance& d : distances) {
        const Shape& s = collision.shapes()[d.shape];
        EXPECT_EQ(d.link, s.link);
        EXPECT_EQ(d.other_shape, -1);
        const double expected =
            bullet_distance(s, fk_shape_pose(T_world_base, q, finger_m, d.shape), box_shape(cuboid.half_extents_m), cuboid.T_world_box);
        if (expected > 1e-4) {
          ++separated;
          EXPECT_NEAR(d.distance_m, expected, 1e-6) << model.links[s.link].name;
        } else if (expected < -1e-4) {
          ++penetrating;
          EXPECT_NEAR(d.distance_m, expected, 2e-4) << model.links[s.link].name;
        }
      }
    }
    EXPECT_GT(separated, 1000);
    EXPECT_GT(penetrating, 20);
  }

  // A cuboid somewhere in front of the robot.
  Cuboid random_cuboid(std::mt19937_64& rng) const {
    std::uniform_real_distribution<double> u(-1.0, 1.0), size(0.02, 0.15);
    Cuboid c;
    c.T_world_box = random_pose(rng, 0.0);
    c.T_world_box.translation() = Vector3d(0.45 + 0.25 * u(rng), 0.3 * u(rng), 0.35 + 0.3 * u(rng));
    c.half_extents_m = Vector3d(size(rng), size(rng), size(rng));
    return c;
  }
};

// distances(..., within_m) is the full list less some shapes (pairs) farther than within_m: every
// shape within it is there, in the same order, with bit-identical fields; the far ones are mostly
// left out. Over random configurations, cuboids and second robots, with margins from a
// penetration's to 0.1 m.
void expect_within_leaves_out_only_far_shapes(const RobotModel& model, const CollisionModel& collision,
                                              const std::function<Cuboid(std::mt19937_64&)>& random_cuboid) {
  const auto same = [](const Distance& a, const Distance& b) {
    return a.shape == b.shape && a.other_shape == b.other_shape && a.link == b.link && a.distance_m == b.distance_m &&
           a.point_robot_world == b.point_robot_world && a.point_other_world == b.point_other_world &&
           a.normal_world == b.normal_world;
  };
  // Checks `some` against `all`; counts the kept and the left-out far entries
  int kept = 0, left_out = 0, far = 0;
  const auto check = [&](const std::vector<Distance>& all, const std::vector<Distance>& some, double within_m) {
    std::size_t next = 0;
    for (const Distance& d : all) {
      far += d.distance_m > within_m;
      if (next < some.size() && same(some[next], d)) {
        ++next;
        ++kept;
        continue;
      }
      ++left_out;
      EXPECT_GT(d.distance_m, within_m) << "shape " << d.shape << " (other " << d.other_shape << ") left out";
    }
    EXPECT_EQ(next, some.size()) << "an entry of the short list is not one of the full list, in order";
  };
  std::mt19937_64 rng(31);
  Kinematics kin(model), other(model, Eigen::Translation3d(1.0, 0.1, 0) * Eigen::AngleAxisd(M_PI, Vector3d::UnitZ()));
  const double margins_m[] = {-0.006, 0.0, 0.003, 0.02, 0.1};
  for (int trial = 0; trial < 60; ++trial) {
    kin.update(random_q(model, rng));
    other.update(random_q(model, rng));
    const Cuboid cuboid = random_cuboid(rng);
    const std::vector<Distance> to_cuboid = collision.distances(kin, cuboid);
    const std::vector<Distance> to_robot = collision.distances(kin, collision, other);
    for (const double within_m : margins_m) {
      check(to_cuboid, collision.distances(kin, cuboid, {}, within_m), within_m);
      std::vector<Distance> into;
      collision.distances(kin, cuboid, {}, into, within_m);
      check(to_cuboid, into, within_m);
      check(to_robot, collision.distances(kin, collision, other, within_m), within_m);
    }
  }
  EXPECT_GT(kept, 200);
  EXPECT_GT(left_out, far / 2) << "most far shapes are left out unqueried";
}

// Cylinders became capsules of the same radius and length, spheres and boxes stayed.
TEST_F(PandaCollision, ShapesFollowTheUrdfCollisionGeometry) {
  int cylinders = 0, spheres = 0, boxes = 0;
  for (const Link& link : model.links) {
    for (const Geometry& g : link.collisions) {
      cylinders += g.kind == Geometry::Kind::Cylinder;
      spheres += g.kind == Geometry::Kind::Sphere;
      boxes += g.kind == Geometry::Kind::Box;
    }
  }
  ASSERT_EQ(collision.shapes().size(), static_cast<std::size_t>(cylinders + spheres + boxes));
  const int hand = model.link_index("panda_hand");
  for (const Shape& s : collision.shapes()) {
    if (s.link == hand) {
      ASSERT_EQ(s.kind, Shape::Kind::Box);
      EXPECT_LT((s.half_extents_m - Vector3d(0.03, 0.1, 0.029)).norm(), 1e-12);
    }
  }
  // link1's cylinder: radius 0.06, length 0.2.
  const int link1 = model.link_index("panda_link1");
  bool found = false;
  for (const Shape& s : collision.shapes()) {
    if (s.link == link1 && s.kind == Shape::Kind::Capsule) {
      found = true;
      EXPECT_NEAR(s.radius_m, 0.06, 1e-12);
      EXPECT_NEAR(s.half_length_m, 0.1, 1e-12);
    }
  }
  EXPECT_TRUE(found);
}

// Every robot shape's distance to a random cuboid equals Bullet's for the same shapes placed by
// forward_kinematics.
TEST_F(PandaCollision, DistancesToACuboidEqualBullet) { expect_cuboid_distances_equal_bullet(4, 100); }

// The mesh variant of the Panda (assets/panda_mesh_description): every collision mesh part is a
// hull shape that holds the part's vertices, and the distances of the whole robot to cuboids equal
// Bullet's for the same hulls.
class MeshPandaCollision : public PandaCollision {
 protected:
  void SetUp() override {
    model = load_urdf(std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/panda_mesh_description/urdf/panda.urdf");
    collision = CollisionModel(model);
  }
};

TEST_F(MeshPandaCollision, EveryMeshPartIsAHullThatHoldsItsVertices) {
  std::size_t parts = 0;
  for (const Link& link : model.links) {
    for (const Geometry& g : link.collisions) {
      ASSERT_EQ(g.kind, Geometry::Kind::Mesh) << link.name;
      const std::vector<std::vector<Vector3d>> vertices = mesh_part_vertices(g.mesh_file, g.mesh_scale);
      ASSERT_EQ(vertices.size(), g.hulls.size());
      for (std::size_t p = 0; p < g.hulls.size(); ++p) {
        ++parts;
        for (const Vector3d& v : vertices[p]) {
          Shape point;
          point.kind = Shape::Kind::Sphere;
          Shape hull;
          hull.kind = Shape::Kind::Hull;
          hull.hull = g.hulls[p];
          hull.radius_m = g.hulls[p]->outside_m;
          EXPECT_LE(shape_distance(point, Isometry3d(Eigen::Translation3d(v)), hull, Isometry3d::Identity()).distance_m, 1e-9)
              << link.name << " part " << p;
        }
      }
    }
  }
  EXPECT_EQ(collision.shapes().size(), parts);
  EXPECT_EQ(parts, 17u) << "one part per primitive of the built-in Panda";
  for (const Shape& s : collision.shapes()) EXPECT_EQ(s.kind, Shape::Kind::Hull);
}

TEST_F(MeshPandaCollision, DistancesToACuboidEqualBullet) { expect_cuboid_distances_equal_bullet(5, 300); }

TEST_F(PandaCollision, DistancesWithinAMarginAreTheFullListsNearOnes) {
  expect_within_leaves_out_only_far_shapes(model, collision, [&](std::mt19937_64& rng) { return random_cuboid(rng); });
}

TEST_F(MeshPandaCollision, DistancesWithinAMarginAreTheFullListsNearOnes) {
  expect_within_leaves_out_only_far_shapes(model, collision, [&](std::mt19937_64& rng) { return random_cuboid(rng); });
}

// Skipped links give no distances; the rest are unchanged.
TEST_F(PandaCollision, SkippedLinksAreLeftOut) {
  std::mt19937_64 rng(6);
  Kinematics kin(model);
  kin.update(random_q(model, rng));
  const Cuboid cuboid = random_cuboid(rng);
  const std::vector<int> fingers = {model.link_index("panda_leftfinger"), model.link_index("panda_rightfinger")};
  const auto all = collision.distances(kin, cuboid);
  const auto some = collision.distances(kin, cuboid, fingers);
  EXPECT_EQ(some.size(), all.size() - 2);
  for (const Distance& d : some) {
    EXPECT_NE(d.link, fingers[0]);
    EXPECT_NE(d.link, fingers[1]);
    EXPECT_EQ(d.distance_m, all[d.shape].distance_m);
  }
}

// Inflating by m brings every sphere and capsule exactly m closer and every box at least m closer.
TEST_F(PandaCollision, InflationShrinksDistancesByTheMargin) {
  const double inflate_m = 0.01;
  const CollisionModel inflated(model, inflate_m);
  std::mt19937_64 rng(8);
  Kinematics kin(model);
  for (int trial = 0; trial < 50; ++trial) {
    kin.update(random_q(model, rng));
    const Cuboid cuboid = random_cuboid(rng);
    const auto plain = collision.distances(kin, cuboid);
    const auto grown = inflated.distances(kin, cuboid);
    ASSERT_EQ(plain.size(), grown.size());
    for (std::size_t i = 0; i < plain.size(); ++i) {
      if (plain[i].distance_m < 0.0) continue;  // penetration depth of a grown box is not additive
      if (collision.shapes()[i].kind == Shape::Kind::Box) {
        EXPECT_LE(grown[i].distance_m, plain[i].distance_m - inflate_m + 1e-12);
      } else {
        EXPECT_NEAR(grown[i].distance_m, plain[i].distance_m - inflate_m, 1e-12);
      }
    }
  }
}

// gradient() is the derivative of each distance in q (central differences, skipping kinks).
TEST_F(PandaCollision, GradientEqualsFiniteDifferencesInQ) {
  std::mt19937_64 rng(10);
  Kinematics kin(model), kin_h(model);
  const double h = 1e-6;
  int checked = 0, total = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const Eigen::VectorXd q = random_q(model, rng);
    kin.update(q);
    const Cuboid cuboid = random_cuboid(rng);
    const auto distances = collision.distances(kin, cuboid);
    // Distances at q +- h e_i for every joint.
    std::vector<std::vector<Distance>> plus(model.dof()), minus(model.dof());
    for (int i = 0; i < model.dof(); ++i) {
      Eigen::VectorXd qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      kin_h.update(qp);
      plus[i] = collision.distances(kin_h, cuboid);
      kin_h.update(qm);
      minus[i] = collision.distances(kin_h, cuboid);
    }
    for (const Distance& d : distances) {
      const Eigen::RowVectorXd g = collision.gradient(kin, d);
      ASSERT_EQ(g.size(), model.dof());
      ++total;
      Eigen::RowVectorXd g_fd(model.dof());
      bool smooth = true;
      for (int i = 0; i < model.dof(); ++i) {
        const double dp = plus[i][d.shape].distance_m, dm = minus[i][d.shape].distance_m;
        smooth = smooth && std::abs((dp - d.distance_m) - (d.distance_m - dm)) < 1e-3 * h;
        g_fd[i] = (dp - dm) / (2 * h);
      }
      if (!smooth) continue;
      ++checked;
      EXPECT_LT((g - g_fd).norm(), 1e-5) << model.links[d.link].name << " d " << d.distance_m;
    }
  }
  EXPECT_GT(checked, total * 9 / 10);
}

// Two Pandas facing each other 1.2 m apart: every shape pair equals Bullet, the pair list is
// symmetric, and the gradient w.r.t. the first robot's q matches finite differences.
TEST_F(PandaCollision, RobotRobotDistancesEqualBullet) {
  const Isometry3d T_world_a = Isometry3d::Identity();
  const Isometry3d T_world_b = Eigen::Translation3d(1.2, 0, 0) * Eigen::AngleAxisd(M_PI, Vector3d::UnitZ());
  Kinematics a(model, T_world_a), b(model, T_world_b), a_h(model, T_world_a);
  std::mt19937_64 rng(12);
  const std::size_t n = collision.shapes().size();
  int separated = 0, penetrating = 0, gradients_checked = 0;
  const double h = 1e-6;
  for (int trial = 0; trial < 30; ++trial) {
    const Eigen::VectorXd qa = random_q(model, rng), qb = random_q(model, rng);
    a.update(qa);
    b.update(qb);
    const auto ab = collision.distances(a, collision, b);
    const auto ba = collision.distances(b, collision, a);
    ASSERT_EQ(ab.size(), n * n);
    ASSERT_EQ(ba.size(), n * n);
    for (const Distance& d : ab) {
      const Shape& sa = collision.shapes()[d.shape];
      const Shape& sb = collision.shapes()[d.other_shape];
      const double expected = bullet_distance(sa, fk_shape_pose(T_world_a, qa, 0.04, d.shape), sb,
                                              fk_shape_pose(T_world_b, qb, 0.04, d.other_shape));
      if (expected > 1e-4) {
        ++separated;
        EXPECT_NEAR(d.distance_m, expected, 1e-6);
      } else if (expected < -1e-4) {
        ++penetrating;
        EXPECT_NEAR(d.distance_m, expected, 2e-4);
      }
      // The same pair seen from robot b.
      const Distance& mirrored = ba[d.other_shape * n + d.shape];
      ASSERT_EQ(mirrored.shape, d.other_shape);
      ASSERT_EQ(mirrored.other_shape, d.shape);
      EXPECT_NEAR(mirrored.distance_m, d.distance_m, 1e-9);
    }
    // Gradient of the closest pair w.r.t. robot a's joints.
    const Distance& closest = *std::min_element(ab.begin(), ab.end(), [](const Distance& x, const Distance& y) {
      return x.distance_m < y.distance_m;
    });
    const Eigen::RowVectorXd g = collision.gradient(a, closest);
    Eigen::RowVectorXd g_fd(model.dof());
    bool smooth = true;
    const std::size_t pair = closest.shape * n + closest.other_shape;
    for (int i = 0; i < model.dof(); ++i) {
      Eigen::VectorXd qp = qa, qm = qa;
      qp[i] += h;
      qm[i] -= h;
      a_h.update(qp);
      const double dp = collision.distances(a_h, collision, b)[pair].distance_m;
      a_h.update(qm);
      const double dm = collision.distances(a_h, collision, b)[pair].distance_m;
      smooth = smooth && std::abs((dp - closest.distance_m) - (closest.distance_m - dm)) < 1e-3 * h;
      g_fd[i] = (dp - dm) / (2 * h);
    }
    if (!smooth) continue;
    ++gradients_checked;
    EXPECT_LT((g - g_fd).norm(), 1e-5);
  }
  EXPECT_GT(separated, 1000);
  EXPECT_GT(gradients_checked, 20);
  RecordProperty("penetrating_pairs", penetrating);
}

// ---- The self-filter ----

// A point is near a shape exactly when its distance to the shape is within the padding (the exact
// distance: shape_distance to a sphere of radius 0 at the point); a hull's face-plane test never
// misses a near point and takes far ones only within its corners' reach.
void expect_near_shape_is_the_distance(const Shape& shape, std::mt19937_64& rng, bool exact) {
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  const double padding_m = 0.02;
  Shape point;
  point.kind = Shape::Kind::Sphere;
  const Isometry3d T_world_shape = random_pose(rng, 0.05);
  int near = 0, far = 0;
  for (int i = 0; i < 3000; ++i) {
    const Vector3d p(u(rng), u(rng), u(rng));
    Isometry3d T_point = Isometry3d::Identity();
    T_point.translation() = p;
    const double distance_m = shape_distance(shape, T_world_shape, point, T_point).distance_m;
    if (std::abs(distance_m - padding_m) < 1e-9) continue;
    const bool is_near = near_shape(shape, T_world_shape, p, padding_m);
    if (distance_m <= padding_m) {
      EXPECT_TRUE(is_near) << "distance " << distance_m;
      ++near;
    } else if (exact) {
      EXPECT_FALSE(is_near) << "distance " << distance_m;
      ++far;
    } else if (is_near) {
      // A corner's reach: within padding * sqrt(3) of the grown hull's surface.
      EXPECT_LT(distance_m, padding_m * std::sqrt(3.0) + shape.radius_m);
    }
  }
  EXPECT_GT(near, 50);
  if (exact) {
    EXPECT_GT(far, 50);
  }
}

TEST(SelfFilter, ANearPointIsOneWithinThePaddingOfTheShape) {
  std::mt19937_64 rng(61);
  for (const Shape::Kind kind : kKinds) {
    SCOPED_TRACE(name(kind));
    expect_near_shape_is_the_distance(random_shape(kind, rng), rng, true);
  }
  std::vector<Vector3d> vertices;
  std::uniform_real_distribution<double> v(-0.06, 0.06);
  for (int i = 0; i < 40; ++i) vertices.emplace_back(v(rng), v(rng), v(rng));
  Shape hull;
  hull.kind = Shape::Kind::Hull;
  hull.hull = std::make_shared<const ConvexHull>(convex_hull(vertices));
  hull.radius_m = 0.003;
  SCOPED_TRACE("hull");
  expect_near_shape_is_the_distance(hull, rng, false);
}

// The filter takes a point exactly when a shape of the robot at its configuration is near it, and
// the points on the links' shapes (their origins) are the robot's at every configuration; every
// point it takes lies in one of its bounding spheres, and one shape's near() takes it.
TEST_F(PandaCollision, TheSelfFilterTakesThePointsNearTheRobotsShapes) {
  std::mt19937_64 rng(62);
  const double padding_m = 0.02;
  SelfFilter filter(collision, padding_m);
  Kinematics kin(model);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int taken = 0, left = 0;
  for (int trial = 0; trial < 5; ++trial) {
    kin.update(random_q(model, rng));
    filter.update(kin);
    for (std::size_t i = 0; i < collision.shapes().size(); ++i) {
      EXPECT_TRUE(filter.contains(collision.shape_pose(kin, static_cast<int>(i)).translation())) << i;
    }
    for (int k = 0; k < 4000; ++k) {
      const Vector3d p(0.6 * u(rng), 0.6 * u(rng), 0.45 + 0.45 * u(rng));
      bool expected = false;
      for (std::size_t i = 0; i < collision.shapes().size() && !expected; ++i) {
        expected = near_shape(collision.shapes()[i], collision.shape_pose(kin, static_cast<int>(i)), p, padding_m);
      }
      EXPECT_EQ(filter.contains(p), expected) << p.transpose();
      (expected ? taken : left)++;
      // A point the filter takes lies in one of its bounding spheres
      const std::vector<SelfFilter::Bound> bounds = filter.bounds();
      const bool in_a_bound = std::any_of(bounds.begin(), bounds.end(), [&](const SelfFilter::Bound& b) {
        return (p - b.centre_world).norm() <= b.radius_m;
      });
      if (expected) {
        EXPECT_TRUE(in_a_bound) << p.transpose();
      }
      bool near_one = false;
      for (std::size_t i = 0; i < collision.shapes().size(); ++i) near_one = near_one || filter.near(i, p);
      EXPECT_EQ(near_one, expected) << p.transpose();
    }
  }
  EXPECT_GT(taken, 100);
  EXPECT_GT(left, 10000);
}

}  // namespace
}  // namespace thorgrasp::grasp
