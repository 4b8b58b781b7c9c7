#pragma once
// The controller's collision model: the robot as convex primitives (spheres, capsules, boxes) on its
// links, with signed distances to obstacle boxes and to another robot, and their gradients in q.

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <limits>
#include <memory>
#include <vector>

#include "grasp/convex_hull.hpp"
#include "grasp/kinematics.hpp"
#include "grasp/robot_model.hpp"

namespace thorgrasp::grasp {

/// A convex shape of the controller's collision model: a primitive, or a mesh part's convex hull
/// grown by `radius_m` (its simplification error plus any inflation).
struct Shape {
  enum class Kind { Sphere, Capsule, Box, Hull };
  Kind kind = Kind::Sphere;
  int link = -1;  ///< robot link it is attached to (-1: not a robot shape)
  Eigen::Isometry3d T_link_shape = Eigen::Isometry3d::Identity();  ///< capsule axis = shape z
  double radius_m = 0.0;                                            ///< sphere, capsule, hull (its growth)
  double half_length_m = 0.0;  ///< capsule: half distance between the cap centres
  Eigen::Vector3d half_extents_m = Eigen::Vector3d::Zero();  ///< box
  std::shared_ptr<const ConvexHull> hull;                    ///< hull, in the shape's frame
};

/// Radius of a sphere about the shape's origin that holds the shape (a hull's growth included).
double bounding_radius(const Shape& shape);

/// An obstacle box in the world (the tracked object's cuboid, the table).
struct Cuboid {
  Eigen::Isometry3d T_world_box = Eigen::Isometry3d::Identity();
  Eigen::Vector3d half_extents_m = Eigen::Vector3d::Zero();
};

/// Signed distance between a robot shape and something else (negative: penetration depth).
struct Distance {
  double distance_m = 0.0;
  int shape = -1;        ///< index into CollisionModel::shapes()
  int link = -1;         ///< its robot link
  int other_shape = -1;  ///< robot-robot: the other robot's shape index; else -1
  Eigen::Vector3d point_robot_world = Eigen::Vector3d::Zero();  ///< witness point on the robot shape
  Eigen::Vector3d point_other_world = Eigen::Vector3d::Zero();  ///< witness point on the other shape
  Eigen::Vector3d normal_world = Eigen::Vector3d::UnitZ();  ///< unit; moving the robot point along it increases the distance
};

/// Signed distance between two convex shapes given their world poses (closed forms for sphere and
/// capsule pairs and sphere-box, GJK for the separated pairs with a box or a hull, the
/// separating-axis theorem for their penetration). point_robot_world is on `a`, point_other_world on `b`, and
/// point_robot_world - point_other_world = distance_m * normal_world. Allocates nothing.
Distance shape_distance(const Shape& a, const Eigen::Isometry3d& T_world_a, const Shape& b,
                        const Eigen::Isometry3d& T_world_b);

/// The robot's convex primitives, built once from its RobotModel.
class CollisionModel {
 public:
  /// From the URDF collision geometry: spheres stay spheres, cylinders become capsules of the same
  /// radius and length (conservative caps), boxes stay boxes, each part of a mesh becomes its convex
  /// hull (grown by the hull's simplification error). `inflate_m` grows every shape (radii and box
  /// half extents).
  explicit CollisionModel(const RobotModel& model, double inflate_m = 0.0);

  const std::vector<Shape>& shapes() const { return shapes_; }
  Eigen::Isometry3d shape_pose(const Kinematics& kin, int shape) const;  ///< world

  static constexpr double kEverything = std::numeric_limits<double>::infinity();

  /// Distances of every robot shape whose link is not in `skip_links` to a cuboid, in shape order.
  /// A finite `within_m` leaves out the shapes whose bounding sphere lies farther than it from the
  /// box (their distance is larger): a caller that reads only the distances below a margin passes
  /// the margin and gets those same distances, bit for bit, without querying the far shapes.
  std::vector<Distance> distances(const Kinematics& kin, const Cuboid& obstacle,
                                  const std::vector<int>& skip_links = {}, double within_m = kEverything) const;
  /// The same, written into `out` (cleared first) so that a caller can reuse its storage.
  void distances(const Kinematics& kin, const Cuboid& obstacle, const std::vector<int>& skip_links,
                 std::vector<Distance>& out, double within_m = kEverything) const;

  /// The shape pairs between two robots (this model on `a`, `other` on `b`), in this model's shape
  /// order and then the other's; a finite `within_m` leaves out the pairs whose bounding spheres
  /// lie farther apart than it.
  std::vector<Distance> distances(const Kinematics& a, const CollisionModel& other, const Kinematics& b,
                                  double within_m = kEverything) const;

  /// d distance / d q (1 x dof) = normal^T * J_linear(point_robot_world) of the shape's link.
  Eigen::RowVectorXd gradient(const Kinematics& kin, const Distance& d) const;

 private:
  std::vector<Shape> shapes_;
  std::vector<double> bound_m_;  ///< bounding_radius() of each shape
};

/// Shape of a cuboid as a Box Shape (link -1).
Shape box_shape(const Eigen::Vector3d& half_extents_m);

/// Whether a world point lies within `padding_m` of a shape at T_world_shape. Exact for spheres,
/// capsules and boxes; a hull counts a point as near when it is within radius + padding of every
/// face plane, which near the hull's edges and corners also takes points up to a little farther.
bool near_shape(const Shape& shape, const Eigen::Isometry3d& T_world_shape, const Eigen::Vector3d& p_world,
                double padding_m);

/// The robot's own points in a depth image (a self-filter, as on a real robot): which world points
/// lie on the robot as the measured joint angles place its collision shapes, within a padding that
/// covers the calibration and the shapes' fit. update() once per image, then contains() per point;
/// a bounding sphere per shape rejects most points with one distance.
class SelfFilter {
 public:
  SelfFilter(const CollisionModel& model, double padding_m);
  /// The shapes' poses at the kinematics' configuration.
  void update(const Kinematics& kin);
  bool contains(const Eigen::Vector3d& p_world) const;
  /// Whether shape `shape` takes the point: contains() is true exactly when one shape's near() is.
  bool near(std::size_t shape, const Eigen::Vector3d& p_world) const;

  /// A sphere about one shape that holds it with the padding: near() is false for a point outside
  /// the shape's sphere.
  struct Bound {
    Eigen::Vector3d centre_world;
    double radius_m;
  };
  /// Each shape's sphere at the configuration of the last update(), in the model's shape order.
  std::vector<Bound> bounds() const;

 private:
  /// near() for a point already known to lie in box_.
  bool near_in_box(std::size_t shape, const Eigen::Vector3d& p_world) const;

  const CollisionModel* model_;
  double padding_m_;
  std::vector<double> bound_m_;               ///< per shape: radius of a sphere about its origin holding it, padded
  std::vector<Eigen::Isometry3d> poses_;      ///< per shape, world
  std::vector<Eigen::Isometry3d> inverses_;   ///< per shape, the inverse of its pose
  Eigen::AlignedBox3d box_;                   ///< of the padded bounding spheres: the quick reject
};

}  // namespace thorgrasp::grasp
