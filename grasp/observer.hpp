#pragma once
// The grasp configuration observer (paper, "Grasp Configuration Observer"): N grasp candidates
// g = (q, cost, age). Every control tick each candidate takes one damped Gauss-Newton step on
//   ||dq||_W^2 + sum_i lambda_i ||phi_i(q)||^2
// with the task maps position, alignment, collision, joint limits, homing and the random
// alignment phi_rand (one random orthonormal basis per candidate), then is re-costed, aged and
// ranked. It sees only joint angles and the tracked cuboid, as on a real robot.

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <random>
#include <vector>

#include "grasp/collision_model.hpp"
#include "grasp/grasp_config.hpp"
#include "grasp/kinematics.hpp"

namespace thorgrasp::grasp {

/// The object as the controller sees it: the tracked cuboid (pose of its centre, axes along its edges).
struct TrackedCuboid {
  Eigen::Isometry3d T_world_box = Eigen::Isometry3d::Identity();
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();  ///< edge lengths along the box axes
};

/// Another robot the candidates must keep away from (its model and its measured configuration).
struct OtherRobot {
  const CollisionModel* collision = nullptr;
  const Kinematics* kinematics = nullptr;
};

/// What the robot must not touch besides the target: the table, other robots and the obstacles
/// its perception found (the other objects on the table, each as its detected box).
struct Environment {
  std::optional<Cuboid> table;
  std::vector<OtherRobot> robots;
  std::vector<Cuboid> obstacles;
};


/// Paper's weighting functions of the candidate age a: f_inc(a) = 1 / (1 + exp(alpha/2 - a)).
double f_inc(double age, double alpha);
/// f_dec(a) = 1 / (1 + exp(a - alpha/2)).
double f_dec(double age, double alpha);

/// One grasp candidate g = (q, cost, age) with its random basis and what the ranking needs.
struct GraspCandidate {
  Eigen::VectorXd q;                 ///< arm configuration
  double cost = 0.0;                 ///< weighted sum of squared task maps at q
  int age = 0;                       ///< ticks since it was seeded
  int infeasible_ticks = 0;          ///< ticks in a row it has been infeasible
  double damping = 1e-2;             ///< its Levenberg-Marquardt damping mu
  Eigen::Matrix3d R_random = Eigen::Matrix3d::Identity();  ///< columns v1 (closing), v2, v3 (approach)
  // Evaluated at q against the newest tracked cuboid:
  Eigen::Isometry3d T_world_tcp = Eigen::Isometry3d::Identity();
  bool inside = false;               ///< TCP inside the cuboid (the ranking's hard requirement)
  double centre_distance_m = 0.0;    ///< TCP to the grasp point (the cuboid centre by default)
  double home_cost = 0.0;            ///< ||q - q_home||^2
  int closing_axis = -1;             ///< cuboid axis the closing direction is aligned with (-1: none)
  double closing_extent_m = 0.0;     ///< the cuboid's extent along that axis
  double min_distance_m = 0.0;       ///< nearest robot shape to the object, table, obstacles or other robots
  bool clear = false;                ///< every distance clears the backstepping motion's margin
  bool feasible = false;             ///< inside, graspable extent, clear, within limits
  /// The least-norm joint motion per metre that moves the TCP along its approach axis with its
  /// orientation held, J^+ [a; 0] at q (rad/m): the final approach near q costs about
  /// pregrasp distance x its norm in joint space, much more where the arm is badly conditioned.
  Eigen::VectorXd approach_dq_per_m;
  /// Feasible and TCP inside: the ranking's and the controller's requirement.
  bool usable() const { return feasible && inside; }
};

/// The point the position task pulls the TCP to: the cuboid centre moved along the cuboid axis
/// nearest the world vertical by `height_fraction` of that extent (0: the centre, -0.5: the
/// bottom face, 0.5: the top face).
Eigen::Vector3d grasp_point(const TrackedCuboid& object, double height_fraction);

/// The rotations (in the cuboid's own frame) that map a cuboid of edge lengths size_m onto itself:
/// the identity and the half turns about its axes, and the axis permutations between edges equal
/// within tolerance_m (quarter turns of a square bar, the 24 rotations of a cube). The poses T and
/// T * S, S among them, describe the same cuboid. The identity comes first.
std::vector<Eigen::Matrix3d> cuboid_symmetries(const Eigen::Vector3d& size_m, double tolerance_m);

/// Each link's kind, indexed like RobotModel::links: the fingers (children of the finger joints);
/// the rest of the hand (moved by every arm joint, but not the last arm link itself: the hand and
/// its TCP frame); the arm.
std::vector<LinkKind> link_kinds(const Kinematics& kin);
/// The finger links (children of the finger joints).
std::vector<int> finger_links(const RobotModel& model);

/// The ranking of the paper: feasible and inside first, then the smaller distance to the centre
/// (ties within `tie_m`), then the lower homing cost. Returns whether a ranks before b.
bool ranks_before(const GraspCandidate& a, const GraspCandidate& b, double tie_m = 1e-3);

/// The observer: owns the candidate set (the per-tick state) for one robot.
class GraspObserver {
 public:
  /// `motion`: the margins below which the backstepping motion blocks a configuration; a candidate
  /// is feasible only where every distance clears them (by `feasible_slack_m`), so that the arm
  /// can be taken there.
  GraspObserver(const RobotModel& model, const Eigen::Isometry3d& T_world_base, const Eigen::VectorXd& q_home,
                ObserverConfig config, const BacksteppingConfig& motion);

  /// Re-seeds every candidate at q (new random bases, age 0).
  void reset(const Eigen::VectorXd& q);
  /// Re-seeds one candidate at q (a new random basis, age 0): the controller gives up on it.
  void reseed(int index, const Eigen::VectorXd& q);
  /// One tick: one Gauss-Newton step per candidate towards the cuboid, age + 1, re-cost, rank.
  /// Candidates that diverged or stayed infeasible too long are re-seeded at q_t.
  void update(const Eigen::VectorXd& q_t, const TrackedCuboid& object, const Environment& environment);

  const std::vector<GraspCandidate>& candidates() const { return candidates_; }
  /// Index of the best feasible candidate, nullopt when none is feasible.
  std::optional<int> best() const { return best_; }
  const ObserverConfig& config() const { return config_; }
  const Kinematics& kinematics() const { return kin_; }
  const CollisionModel& collision_model() const { return collision_; }
  int reseeds() const { return reseeds_; }

  /// Evaluates a configuration against a cuboid (what update() stores in each candidate).
  void evaluate(GraspCandidate& candidate, const TrackedCuboid& object, const Environment& environment);

 private:
  void seed(GraspCandidate& candidate, const Eigen::VectorXd& q);
  struct NormalEquations;
  /// The objective at q; when `ne` is given, also its Gauss-Newton normal equations.
  double objective(const Eigen::VectorXd& q, int age, const Eigen::Matrix3d& R_random, const TrackedCuboid& object,
                   const Environment& environment, NormalEquations* ne, double* min_distance_m = nullptr,
                   bool* clear = nullptr);
  void gauss_newton_step(GraspCandidate& candidate, const TrackedCuboid& object, const Environment& environment);
  LinkKind kind_of(int link) const { return link_kind_[static_cast<std::size_t>(link)]; }

  const RobotModel* model_;
  ObserverConfig config_;
  Kinematics kin_;
  CollisionModel collision_;
  Eigen::VectorXd q_home_, q_lower_, q_upper_;
  std::vector<LinkKind> link_kind_;
  std::vector<int> finger_links_;
  std::vector<int> non_finger_links_;  ///< every link but the fingers (skipped by the finger query)
  BacksteppingConfig motion_;          ///< the margins that make a candidate feasible
  std::vector<GraspCandidate> candidates_;
  std::vector<Distance> obstacle_distances_;  ///< scratch of the obstacle queries
  std::optional<int> best_;
  std::mt19937_64 rng_;
  int reseeds_ = 0;
};

}  // namespace thorgrasp::grasp
