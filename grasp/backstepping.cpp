#include "grasp/backstepping.hpp"

#include <algorithm>
#include <cmath>

namespace thorgrasp::grasp {

PolylinePoint closest_on_polyline(const std::vector<Eigen::VectorXd>& points, const Eigen::VectorXd& q) {
  PolylinePoint best;
  double best_d2 = std::numeric_limits<double>::infinity();
  double s0 = 0.0;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const Eigen::VectorXd d = points[i + 1] - points[i];
    const double len2 = d.squaredNorm();
    const double len = std::sqrt(len2);
    const double u = len2 > 0.0 ? std::clamp((q - points[i]).dot(d) / len2, 0.0, 1.0) : 0.0;
    const double d2 = (points[i] + u * d - q).squaredNorm();
    if (d2 < best_d2) {
      best_d2 = d2;
      best.s = s0 + u * len;
    }
    s0 += len;
  }
  if (points.size() == 1) best.s = 0.0;
  best.length = s0;
  return best;
}

Eigen::VectorXd polyline_at(const std::vector<Eigen::VectorXd>& points, double s) {
  double s0 = 0.0;
  for (std::size_t i = 0; i + 1 < points.size(); ++i) {
    const double len = (points[i + 1] - points[i]).norm();
    if (s <= s0 + len && len > 0.0) return points[i] + std::max(0.0, s - s0) / len * (points[i + 1] - points[i]);
    s0 += len;
  }
  return points.back();
}

BacksteppingController::BacksteppingController(const RobotModel& model, const Eigen::Isometry3d& T_world_base,
                                               const Eigen::VectorXd& q_home, BacksteppingConfig config)
    : model_(&model),
      config_(config),
      kin_(model, T_world_base),
      collision_(model),
      q_home_(q_home),
      dq_max_(model.velocity_limits()),
      link_kind_(link_kinds(kin_)) {}

Eigen::VectorXd BacksteppingController::limited_step(const Eigen::VectorXd& q_t, const Eigen::VectorXd& q_goal,
                                                     double dt_s) const {
  Eigen::VectorXd d = q_goal - q_t;
  // Joint-space speed, then each joint's velocity limit.
  const double norm = d.norm();
  const double max_norm = config_.speed_radps * dt_s;
  if (norm > max_norm) d *= max_norm / norm;
  double scale = 1.0;
  for (Eigen::Index j = 0; j < d.size(); ++j) {
    const double cap = config_.velocity_fraction * dq_max_[j] * dt_s;
    if (std::abs(d[j]) > cap) scale = std::min(scale, cap / std::abs(d[j]));
  }
  return q_t + scale * d;
}

bool BacksteppingController::collides(const Eigen::VectorXd& q, const TrackedCuboid* object, const Environment& env) {
  // Only distances below a margin count here and in clearance_gradient: each query leaves out the
  // shapes farther than its largest margin
  kin_.update(q);
  const auto block = [&](const Distance& d, const char* what) {
    blocking_ = model_->links[static_cast<std::size_t>(d.link)].name + " - " + what;
    return true;
  };
  if (object) {
    const Cuboid box{object->T_world_box, 0.5 * object->size_m};
    for (const Distance& d : collision_.distances(kin_, box, {}, config_.largest_object_margin())) {
      if (d.distance_m < object_margin(d.link)) return block(d, "object");
    }
  }
  if (env.table) {
    for (const Distance& d : collision_.distances(kin_, *env.table, {0}, config_.margin_table_m)) {
      if (d.distance_m < config_.margin_table_m) return block(d, "table");
    }
  }
  for (const OtherRobot& other : env.robots) {
    for (const Distance& d : collision_.distances(kin_, *other.collision, *other.kinematics, config_.margin_robot_m)) {
      if (d.distance_m < config_.margin_robot_m) return block(d, "robot");
    }
  }
  for (const Cuboid& obstacle : env.obstacles) {
    collision_.distances(kin_, obstacle, {0}, scratch_, config_.largest_obstacle_margin());
    for (const Distance& d : scratch_) {
      if (d.distance_m < obstacle_margin(d.link)) return block(d, "obstacle");
    }
  }
  return false;
}

Eigen::VectorXd BacksteppingController::clearance_gradient(const Eigen::VectorXd& q, const TrackedCuboid* object,
                                                           const Environment& env) {
  kin_.update(q);
  Eigen::VectorXd g = Eigen::VectorXd::Zero(q.size());
  const auto add = [&](const std::vector<Distance>& distances, auto margin_of) {
    for (const Distance& d : distances) {
      if (d.distance_m < margin_of(d)) g += collision_.gradient(kin_, d).transpose();
    }
  };
  if (object) {
    add(collision_.distances(kin_, Cuboid{object->T_world_box, 0.5 * object->size_m}, {}, config_.largest_object_margin()),
        [&](const Distance& d) { return object_margin(d.link); });
  }
  if (env.table) add(collision_.distances(kin_, *env.table, {0}, config_.margin_table_m), [&](const Distance&) { return config_.margin_table_m; });
  for (const OtherRobot& other : env.robots) {
    add(collision_.distances(kin_, *other.collision, *other.kinematics, config_.margin_robot_m),
        [&](const Distance&) { return config_.margin_robot_m; });
  }
  for (const Cuboid& obstacle : env.obstacles) {
    add(collision_.distances(kin_, obstacle, {0}, config_.largest_obstacle_margin()), [&](const Distance& d) { return obstacle_margin(d.link); });
  }
  return g;
}

MotionStep BacksteppingController::step(const Eigen::VectorXd& q_t, const Eigen::VectorXd& q_star,
                                        const std::vector<Eigen::VectorXd>& via, const TrackedCuboid* object,
                                        const Environment& env, double dt_s) {
  MotionStep out;
  // The target trajectory T: q0 -> via -> q*.
  std::vector<Eigen::VectorXd> T;
  T.reserve(via.size() + 2);
  T.push_back(q_home_);
  for (const Eigen::VectorXd& v : via) T.push_back(v);
  T.push_back(q_star);

  // q_s: the closest configuration on T; the goal one step tau further along T towards q*.
  const PolylinePoint closest = closest_on_polyline(T, q_t);
  out.progress = closest.length > 0.0 ? closest.s / closest.length : 1.0;
  out.arrived = (q_t - q_star).norm() < config_.arrived_rad;
  const Eigen::VectorXd q_goal = polyline_at(T, closest.s + config_.tau_rad);

  // This tick's step and a full step of size tau in that direction: if either ends in collision, backstep.
  const Eigen::VectorXd towards = q_goal - q_t;
  const double towards_norm = towards.norm();
  const Eigen::VectorXd q_check =
      towards_norm > config_.tau_rad ? Eigen::VectorXd(q_t + config_.tau_rad / towards_norm * towards) : q_goal;
  const Eigen::VectorXd q_forward = limited_step(q_t, q_goal, dt_s);
  if (!out.arrived && (collides(q_forward, object, env) || collides(q_check, object, env))) {
    out.backstep = true;
    out.blocking = blocking_;
    ++backsteps_;
    const Eigen::VectorXd back = q_home_ - q_t;
    const double back_norm = back.norm();
    out.q_next = back_norm > 1e-9 ? limited_step(q_t, q_t + std::min(config_.tau_rad, back_norm) / back_norm * back, dt_s)
                                  : q_t;
    // Where the way back is blocked too (the obstacle came from that side): move away from it,
    // along the gradient of the violated distances.
    // If even that collides, stay where it is free.
    if (collides(out.q_next, object, env)) {
      const Eigen::VectorXd away = clearance_gradient(out.q_next, object, env);
      out.q_next = away.norm() > 1e-9 ? limited_step(q_t, q_t + config_.tau_rad / away.norm() * away, dt_s) : q_t;
      if (collides(out.q_next, object, env) && !collides(q_t, object, env)) out.q_next = q_t;
    }
    return out;
  }
  out.q_next = q_forward;
  return out;
}

}  // namespace thorgrasp::grasp
