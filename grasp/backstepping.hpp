#pragma once
// The backstepping controller (paper, "Trajectory Planning"): follow the target trajectory T, the
// linear interpolation with step tau from the home configuration q0 to the best candidate's q*.
// Each tick: find q_s on T closest to the current q_t; if a step of size tau towards T (and along
// it towards q*) would end in collision, step towards q0 instead. T changes whenever q* does.

#include <Eigen/Core>
#include <string>
#include <vector>

#include "grasp/grasp_config.hpp"
#include "grasp/observer.hpp"

namespace thorgrasp::grasp {

/// One tick of the controller.
struct MotionStep {
  Eigen::VectorXd q_next;      ///< joint position target for this tick
  bool backstep = false;       ///< stepped towards q0 because the forward step would collide
  double progress = 0.0;       ///< arc-length position of q_s on T, 0 at q0 .. 1 at q*
  bool arrived = false;        ///< q_t is at q*
  std::string blocking;        ///< when backstepping: "<link> - object|table|robot|obstacle", what the forward step hit
};

/// The controller for one robot. State between ticks: none besides the counters (T is rebuilt
/// from q0 and the current q* every tick, so a new q* changes T at once).
class BacksteppingController {
 public:
  BacksteppingController(const RobotModel& model, const Eigen::Isometry3d& T_world_base, const Eigen::VectorXd& q_home,
                         BacksteppingConfig config = {});

  /// One tick of dt_s towards q_star along T = q0 -> via... -> q_star. `object` may be null
  /// (nothing to avoid but the environment).
  MotionStep step(const Eigen::VectorXd& q_t, const Eigen::VectorXd& q_star, const std::vector<Eigen::VectorXd>& via,
                  const TrackedCuboid* object, const Environment& environment, double dt_s);

  /// Whether q collides: a robot shape nearer than its margin to the object, the table, a robot or an obstacle.
  bool collides(const Eigen::VectorXd& q, const TrackedCuboid* object, const Environment& environment);
  /// Sum of the gradients (d distance / d q) of every distance below its margin: the way out.
  Eigen::VectorXd clearance_gradient(const Eigen::VectorXd& q, const TrackedCuboid* object, const Environment& environment);
  /// Moves from q_t towards q_goal by at most the speed limits over dt_s.
  Eigen::VectorXd limited_step(const Eigen::VectorXd& q_t, const Eigen::VectorXd& q_goal, double dt_s) const;

  const Eigen::VectorXd& q_home() const { return q_home_; }
  const BacksteppingConfig& config() const { return config_; }
  int backsteps() const { return backsteps_; }   ///< ticks that stepped back since construction

 private:
  const RobotModel* model_;
  BacksteppingConfig config_;
  Kinematics kin_;
  CollisionModel collision_;
  Eigen::VectorXd q_home_, dq_max_;
  std::vector<LinkKind> link_kind_;   ///< indexed like RobotModel::links
  double object_margin(int link) const { return config_.object_margin(link_kind_[static_cast<std::size_t>(link)]); }
  double obstacle_margin(int link) const { return config_.obstacle_margin(link_kind_[static_cast<std::size_t>(link)]); }
  int backsteps_ = 0;
  std::string blocking_;
  std::vector<Distance> scratch_;  ///< the obstacle queries' storage, reused
};

/// The point of the polyline `points` nearest to q: its arc-length parameter (m of joint space,
/// 0 at points.front()) and the total length.
struct PolylinePoint {
  double s = 0.0;
  double length = 0.0;
};
PolylinePoint closest_on_polyline(const std::vector<Eigen::VectorXd>& points, const Eigen::VectorXd& q);
/// The polyline's point at arc length s (clamped to [0, length]).
Eigen::VectorXd polyline_at(const std::vector<Eigen::VectorXd>& points, double s);

}  // namespace thorgrasp::grasp
