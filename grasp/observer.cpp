#include "grasp/observer.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "perception/pose.hpp"

namespace thorgrasp::grasp {

namespace {

// The end-effector axes the task maps use: the closing direction (TCP y), the third axis and the
// approach direction (TCP z). The paper's "x-axis of the end-effector" is our closing direction.
Eigen::Vector3d closing_axis(const Eigen::Isometry3d& T_world_tcp) { return T_world_tcp.linear().col(1); }
Eigen::Vector3d approach_axis(const Eigen::Isometry3d& T_world_tcp) { return T_world_tcp.linear().col(2); }
Eigen::Vector3d third_axis(const Eigen::Isometry3d& T_world_tcp) { return -T_world_tcp.linear().col(0); }

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d S;
  S << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return S;
}

// d axis / dq for an axis fixed to the TCP frame: d e = omega x e = -[e]x omega.
Eigen::Matrix<double, 3, Eigen::Dynamic> axis_jacobian(const Eigen::Vector3d& e,
                                                       const Eigen::Matrix<double, 6, Eigen::Dynamic>& J) {
  return -skew(e) * J.bottomRows<3>();
}

// Graspable axes of the cuboid: those whose extent the gripper can open to.
std::vector<int> graspable_axes(const TrackedCuboid& object, const ObserverConfig& config) {
  std::vector<int> axes;
  for (int k = 0; k < 3; ++k) {
    if (object.size_m[k] <= config.max_opening_m + config.opening_tolerance_m) axes.push_back(k);
  }
  return axes;
}

}  // namespace

// Accumulates lambda * (J^T J, J^T phi) of one residual block.
struct GraspObserver::NormalEquations {
  Eigen::MatrixXd H;
  Eigen::VectorXd g;
  explicit NormalEquations(int n) : H(Eigen::MatrixXd::Zero(n, n)), g(Eigen::VectorXd::Zero(n)) {}
  template <typename Phi, typename Jac>
  void add(double lambda, const Phi& phi, const Jac& J) {
    if (lambda <= 0.0) return;
    H.noalias() += lambda * J.transpose() * J;
    g.noalias() += lambda * J.transpose() * phi;
  }
};

std::vector<LinkKind> link_kinds(const Kinematics& kin) {
  const RobotModel& model = kin.model();
  const int last_arm_link = model.joints[static_cast<std::size_t>(model.arm_joints.back())].child_link;
  std::vector<LinkKind> kinds(model.links.size(), LinkKind::Arm);
  for (int l = 1; l < static_cast<int>(model.links.size()); ++l) {
    bool moved_by_all = true;
    for (int i = 0; i < model.dof(); ++i) moved_by_all = moved_by_all && kin.moves(i, l);
    if (moved_by_all && l != last_arm_link) kinds[static_cast<std::size_t>(l)] = LinkKind::Hand;
  }
  for (int l : finger_links(model)) kinds[static_cast<std::size_t>(l)] = LinkKind::Finger;
  return kinds;
}

std::vector<int> finger_links(const RobotModel& model) {
  std::vector<int> links;
  for (int j : model.finger_joints) links.push_back(model.joints[static_cast<std::size_t>(j)].child_link);
  return links;
}

double f_inc(double age, double alpha) { return 1.0 / (1.0 + std::exp(0.5 * alpha - age)); }
double f_dec(double age, double alpha) { return 1.0 / (1.0 + std::exp(age - 0.5 * alpha)); }

Eigen::Vector3d grasp_point(const TrackedCuboid& object, double height_fraction) {
  const Eigen::Matrix3d& R = object.T_world_box.linear();
  if (height_fraction == 0.0) return object.T_world_box.translation();
  Eigen::Index k = 0;
  R.row(2).cwiseAbs().maxCoeff(&k);
  const double up = R(2, k) >= 0.0 ? 1.0 : -1.0;   // the axis direction that points up
  return object.T_world_box.translation() + height_fraction * object.size_m[k] * up * R.col(k);
}

std::vector<Eigen::Matrix3d> cuboid_symmetries(const Eigen::Vector3d& size_m, double tolerance_m) {
  // The box rotations (perception::box_rotations, the identity first) that map every edge onto
  // one of the same length: S maps axis c onto the axis where its column c is non-zero.
  std::vector<Eigen::Matrix3d> out;
  for (const Eigen::Matrix3d& S : perception::box_rotations()) {
    bool keeps = true;
    for (int c = 0; c < 3; ++c) {
      int onto = 0;
      S.col(c).cwiseAbs().maxCoeff(&onto);
      keeps = keeps && std::abs(size_m[c] - size_m[onto]) <= tolerance_m;
    }
    if (keeps) out.push_back(S);
  }
  return out;
}

bool ranks_before(const GraspCandidate& a, const GraspCandidate& b, double tie_m) {
  const bool a_ok = a.usable();
  const bool b_ok = b.usable();
  if (a_ok != b_ok) return a_ok;
  if (std::abs(a.centre_distance_m - b.centre_distance_m) > tie_m) return a.centre_distance_m < b.centre_distance_m;
  return a.home_cost < b.home_cost;
}

GraspObserver::GraspObserver(const RobotModel& model, const Eigen::Isometry3d& T_world_base,
                             const Eigen::VectorXd& q_home, ObserverConfig config, const BacksteppingConfig& motion)
    : model_(&model),
      config_(with_gripper_of(model, config)),
      kin_(model, T_world_base),
      collision_(model),
      q_home_(q_home),
      q_lower_(model.lower_limits()),
      q_upper_(model.upper_limits()),
      motion_(motion),
      rng_(config.seed) {
  link_kind_ = link_kinds(kin_);
  for (int l = 0; l < static_cast<int>(model.links.size()); ++l)
    (kind_of(l) == LinkKind::Finger ? finger_links_ : non_finger_links_).push_back(l);
  candidates_.resize(static_cast<std::size_t>(std::max(config.candidates, 1)));
  reset(q_home);
}

void GraspObserver::reset(const Eigen::VectorXd& q) {
  for (GraspCandidate& c : candidates_) seed(c, q);
  best_.reset();
}

void GraspObserver::reseed(int index, const Eigen::VectorXd& q) {
  seed(candidates_.at(static_cast<std::size_t>(index)), q);
  ++reseeds_;
  if (best_ == index) best_.reset();
}

void GraspObserver::seed(GraspCandidate& c, const Eigen::VectorXd& q) {
  // A random orthonormal basis: approach v3 not from below the table, closing v1 perpendicular to it.
  std::normal_distribution<double> normal(0.0, 1.0);
  Eigen::Vector3d v3;
  do {
    v3 = Eigen::Vector3d(normal(rng_), normal(rng_), normal(rng_));
  } while (v3.norm() < 1e-6 || -v3.normalized().z() < config_.min_approach_down ||
           (!config_.approach_direction.isZero() && v3.normalized().dot(config_.approach_direction) < config_.min_approach_alignment));
  v3.normalize();
  Eigen::Vector3d v1;
  do {
    v1 = Eigen::Vector3d(normal(rng_), normal(rng_), normal(rng_));
    v1 -= v1.dot(v3) * v3;
  } while (v1.norm() < 1e-6);
  v1.normalize();
  c.R_random.col(0) = v1;
  c.R_random.col(1) = v3.cross(v1);
  c.R_random.col(2) = v3;
  c.q = q.cwiseMax(q_lower_).cwiseMin(q_upper_);
  c.age = 0;
  c.infeasible_ticks = 0;
  c.damping = 1e-2;
  c.cost = 0.0;
  c.feasible = false;
  c.inside = false;
}

double GraspObserver::objective(const Eigen::VectorXd& q, int age, const Eigen::Matrix3d& R_random,
                                const TrackedCuboid& object, const Environment& env, NormalEquations* ne,
                                double* min_distance_m, bool* clear) {
  const int n = model_->dof();
  kin_.update(q);
  const Eigen::Isometry3d& T_tcp = kin_.tcp_pose();
  Eigen::Matrix<double, 6, Eigen::Dynamic> J;
  if (ne) J = kin_.tcp_jacobian();
  const double w_inc = f_inc(age, config_.alpha_ticks);
  const double w_dec = f_dec(age, config_.alpha_ticks);
  double cost = 0.0;
  // Adds lambda ||phi||^2 to the cost and, when assembling, lambda J^T J and lambda J^T phi.
  const auto add = [&](double lambda, const auto& phi, const auto& jacobian) {
    if (lambda <= 0.0) return;
    cost += lambda * phi.squaredNorm();
    if (ne) ne->add(lambda, phi, jacobian());
  };
  const auto scalar = [](double x) { return Eigen::Matrix<double, 1, 1>(x); };

  // Position: phi_pos = p_o - p_e.
  const Eigen::Vector3d phi_pos = grasp_point(object, config_.grasp_height_fraction) - T_tcp.translation();
  add(config_.lambda_position * w_inc, phi_pos, [&] { return Eigen::MatrixXd(-J.topRows<3>()); });

  // Alignment, the paper's product form over the cuboid axes the gripper can open to.
  const Eigen::Vector3d e_close = closing_axis(T_tcp);
  const std::vector<int> axes = graspable_axes(object, config_);
  if (!axes.empty()) {
    std::vector<double> factors;
    double phi_align = 1.0;
    for (int k : axes) {
      factors.push_back(1.0 - std::pow(object.T_world_box.linear().col(k).dot(e_close), 2));
      phi_align *= factors.back();
    }
    add(config_.lambda_alignment * w_inc, scalar(phi_align), [&] {
      Eigen::RowVector3d dphi_de = Eigen::RowVector3d::Zero();
      for (std::size_t i = 0; i < axes.size(); ++i) {
        double others = 1.0;
        for (std::size_t j = 0; j < axes.size(); ++j) others *= j == i ? 1.0 : factors[j];
        const Eigen::Vector3d v = object.T_world_box.linear().col(axes[i]);
        dphi_de += -2.0 * v.dot(e_close) * others * v.transpose();
      }
      return Eigen::MatrixXd(dphi_de * axis_jacobian(e_close, J));
    });
  }

  // Random alignment: each end-effector axis along its column of the candidate's basis.
  const Eigen::Vector3d axes_e[3] = {e_close, third_axis(T_tcp), approach_axis(T_tcp)};
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d v = R_random.col(k);
    const double dot = v.dot(axes_e[k]);
    add(config_.lambda_random * w_dec, scalar(1.0 - dot * dot),
        [&] { return Eigen::MatrixXd(-2.0 * dot * v.transpose() * axis_jacobian(axes_e[k], J)); });
  }

  // Collision: hinge (d - m)[d < m] against the object, the table, the obstacles and other
  // robots; each distance is also held against the backstepping motion's margin for the pair
  // (`required`), below which the arm could not be taken to q.
  double nearest_m = std::numeric_limits<double>::infinity();
  bool all_clear = true;
  const double slack_m = config_.feasible_slack_m;
  const auto hinges = [&](const std::vector<Distance>& distances, double weight, auto margin_of, auto required) {
    for (const Distance& d : distances) {
      nearest_m = std::min(nearest_m, d.distance_m);
      all_clear = all_clear && d.distance_m >= required(d) + slack_m;
      const double m = margin_of(d);
      if (d.distance_m >= m) continue;
      add(config_.lambda_collision * weight, scalar(d.distance_m - m),
          [&] { return Eigen::MatrixXd(collision_.gradient(kin_, d)); });
    }
  };
  const auto constant = [](double m) { return [m](const Distance&) { return m; }; };
  // Without the nearest distance and the clearance, only the distances below a hinge's margin
  // count: the shapes farther than the largest margin of a query are left out of it
  const bool every_distance = clear || min_distance_m;
  const auto within = [&](double largest_margin_m) { return every_distance ? CollisionModel::kEverything : largest_margin_m; };
  const Cuboid object_box{object.T_world_box, 0.5 * object.size_m};
  hinges(collision_.distances(kin_, object_box, finger_links_, within(config_.largest_object_margin())), w_inc,
         [&](const Distance& d) { return config_.object_margin(kind_of(d.link)); },
         [&](const Distance& d) { return motion_.object_margin(kind_of(d.link)); });
  // The fingers have no hinge (a TCP inside the cuboid with a closing extent that fits puts them
  // beside it, and the box of a round object is wider than the object), but they must clear the
  // motion's margin: an off-centre hand runs one into the object. Not part of the cost, so only
  // queried when the caller asks for the distances (evaluate), not in the Gauss-Newton steps.
  if (every_distance) {
    for (const Distance& d : collision_.distances(kin_, object_box, non_finger_links_)) {
      nearest_m = std::min(nearest_m, d.distance_m);
      all_clear = all_clear && d.distance_m >= motion_.object_margin(kind_of(d.link)) + slack_m;
    }
  }
  if (env.table) {
    hinges(collision_.distances(kin_, *env.table, {0}, within(config_.margin_table_m)), 1.0, constant(config_.margin_table_m),
           constant(motion_.margin_table_m));
  }
  for (const OtherRobot& other : env.robots) {
    hinges(collision_.distances(kin_, *other.collision, *other.kinematics, within(config_.margin_robot_m)), 1.0,
           constant(config_.margin_robot_m),
           constant(motion_.margin_robot_m));
  }
  for (const Cuboid& obstacle : env.obstacles) {
    collision_.distances(kin_, obstacle, {0}, obstacle_distances_,
                         within(config_.largest_obstacle_margin()));
    hinges(obstacle_distances_, 1.0,
           [&](const Distance& d) { return config_.obstacle_margin(kind_of(d.link)); },
           [&](const Distance& d) { return motion_.obstacle_margin(kind_of(d.link)); });
  }
  if (clear) *clear = all_clear;

  // Joint limits (hinge inside the limits) and homing.
  for (int j = 0; j < n; ++j) {
    const double lo = q_lower_[j] + config_.limit_margin_rad, hi = q_upper_[j] - config_.limit_margin_rad;
    const double phi = q[j] < lo ? q[j] - lo : (q[j] > hi ? q[j] - hi : 0.0);
    if (phi == 0.0) continue;
    add(config_.lambda_limits, scalar(phi), [&] { return Eigen::MatrixXd(Eigen::RowVectorXd::Unit(n, j)); });
  }
  add(config_.lambda_home, Eigen::VectorXd(q - q_home_), [&] { return Eigen::MatrixXd::Identity(n, n); });
  if (min_distance_m) *min_distance_m = nearest_m;
  return cost;
}

void GraspObserver::gauss_newton_step(GraspCandidate& c, const TrackedCuboid& object, const Environment& env) {
  // The damped step: (W + mu I + sum lambda J^T J) dq = -sum lambda J^T phi, capped per joint.
  NormalEquations ne(model_->dof());
  const double cost_before = objective(c.q, c.age, c.R_random, object, env, &ne);
  ne.H.diagonal().array() += config_.step_regularization + c.damping;
  Eigen::VectorXd dq = -ne.H.ldlt().solve(ne.g);
  const double largest = dq.cwiseAbs().maxCoeff();
  if (largest > config_.max_step_rad) dq *= config_.max_step_rad / largest;
  if (!dq.allFinite()) return;
  // Levenberg-Marquardt: keep the step if it lowered the cost, else raise the damping.
  const Eigen::VectorXd q_new = (c.q + dq).cwiseMax(q_lower_).cwiseMin(q_upper_);
  const double cost_after = objective(q_new, c.age, c.R_random, object, env, nullptr);
  if (cost_after <= cost_before) {
    c.q = q_new;
    c.damping = std::max(config_.min_damping, c.damping * config_.damping_decrease);
  } else {
    c.damping = std::min(config_.max_damping, c.damping * config_.damping_increase);
  }
}

void GraspObserver::evaluate(GraspCandidate& c, const TrackedCuboid& object, const Environment& env) {
  // The paper's objective at q (without the step regularization) and the nearest robot shape to
  // the object, the table or another robot; kin_ is left at q.
  c.cost = objective(c.q, c.age, c.R_random, object, env, nullptr, &c.min_distance_m, &c.clear);
  const Eigen::Isometry3d& T_tcp = kin_.tcp_pose();
  c.T_world_tcp = T_tcp;

  // Where the TCP is in the cuboid.
  const Eigen::Vector3d p_box = object.T_world_box.inverse() * T_tcp.translation();
  c.inside = (p_box.cwiseAbs().array() <= 0.5 * object.size_m.array()).all();
  c.centre_distance_m = (grasp_point(object, config_.grasp_height_fraction) - T_tcp.translation()).norm();
  c.home_cost = (c.q - q_home_).squaredNorm();
  const Eigen::Matrix<double, 6, Eigen::Dynamic> J = kin_.tcp_jacobian();
  Eigen::Matrix<double, 6, 1> along;
  along << approach_axis(T_tcp), Eigen::Vector3d::Zero();
  const Eigen::Matrix<double, 6, 6> JJt = J * J.transpose() + 1e-9 * Eigen::Matrix<double, 6, 6>::Identity();
  c.approach_dq_per_m = J.transpose() * JJt.ldlt().solve(along);

  // The cuboid axis the closing direction is aligned with, and whether the gripper spans it.
  const Eigen::Vector3d e_close = closing_axis(T_tcp);
  c.closing_axis = -1;
  double best_dot = std::cos(config_.closing_axis_window_deg * M_PI / 180.0);
  for (int k = 0; k < 3; ++k) {
    const double dot = std::abs(object.T_world_box.linear().col(k).dot(e_close));
    if (dot > best_dot) {
      best_dot = dot;
      c.closing_axis = k;
    }
  }
  c.closing_extent_m = c.closing_axis >= 0 ? object.size_m[c.closing_axis] : 0.0;
  // The open fingers must pass both sides: the extent plus twice the TCP's offset from the centre
  // along that axis fits the opening (an off-centre hand runs one finger into the object).
  const double offset_m = c.closing_axis >= 0 ? std::abs(p_box[c.closing_axis]) : 0.0;
  const bool spans = c.closing_axis >= 0 &&
                     c.closing_extent_m + 2.0 * offset_m <= config_.max_opening_m + config_.opening_tolerance_m;

  const bool within_limits = ((c.q - q_lower_).array() >= -1e-9).all() && ((q_upper_ - c.q).array() >= -1e-9).all();
  const bool approach_ok = config_.approach_direction.isZero() ||
                           T_tcp.linear().col(2).dot(config_.approach_direction) >= config_.min_approach_alignment;
  c.feasible = c.inside && spans && approach_ok && c.clear && within_limits &&
               std::isfinite(c.cost);
}

void GraspObserver::update(const Eigen::VectorXd& q_t, const TrackedCuboid& object, const Environment& env) {
  for (GraspCandidate& c : candidates_) {
    // Re-seed what diverged or stayed infeasible too long. A settled candidate infeasible for a
    // few ticks (tracking noise at a margin) is kept through the lapse, as the controller keeps it.
    if (!c.q.allFinite() ||
        (c.age >= config_.reseed_age_ticks && c.infeasible_ticks >= config_.reseed_infeasible_ticks)) {
      seed(c, q_t);
      ++reseeds_;
    }
    gauss_newton_step(c, object, env);
    ++c.age;
    evaluate(c, object, env);
    c.infeasible_ticks = c.feasible ? 0 : c.infeasible_ticks + 1;
  }
  // Rank.
  best_.reset();
  for (int i = 0; i < static_cast<int>(candidates_.size()); ++i) {
    const GraspCandidate& c = candidates_[static_cast<std::size_t>(i)];
    if (!c.usable()) continue;
    if (!best_ || ranks_before(c, candidates_[static_cast<std::size_t>(*best_)], config_.ranking_tie_m)) best_ = i;
  }
}

}  // namespace thorgrasp::grasp
