#include "grasp/grasp_controller.hpp"

#include <algorithm>

// Carrying the held object through the plan's poses: each segment planned beside the control loop
// (grasp/carry_plan.cpp) and taken up carry_plan_s later, then followed at the carry speed.
namespace thorgrasp::grasp {

void GraspController::after_lift(const Environment& environment, double t_s) {
  carry_.index = 0;
  carry_.replans = 0;
  if (plan_.carry_to.empty()) {
    enter(GraspPhase::Hold, t_s);
    return;
  }
  request_carry_plan(environment, t_s);
  enter(GraspPhase::Carry, t_s);
}

void GraspController::request_carry_plan(const Environment& environment, double t_s) {
  // The plan is computed beside the control loop, from copies of what it needs, and taken up
  // carry_plan_s later (blocking only if it is not done by then): the control tick stays short,
  // and the result does not depend on how fast the computation ran.
  CarryRequest request{kin_, motion_, q_cmd_, q_home_, *grip_.T_tcp_object, grip_.held_size_m, plan_.carry_to[carry_.index],
                       environment.table, environment.obstacles, {}, {}, config_.ik, config_.carry_tolerance_m,
                       config_.carry_turn_tolerance_rad, config_.symmetry_tolerance_m};
  for (const OtherRobot& other : environment.robots) {
    request.robot_collision.push_back(*other.collision);
    request.robot_kinematics.push_back(*other.kinematics);
  }
  carry_.next_plan = std::async(std::launch::async, plan_carry, std::move(request));
  carry_.plan_due_s = t_s + config_.carry_plan_s;
}

void GraspController::carry(const GraspInput& in, double dt_s) {
  // Holding still until the segment's plan is due; then along the planned path at the carry speed
  // and turn rate (the path's share s of the straight line), interpolating the planned configurations.
  if (carry_.next_plan.valid()) {
    if (in.t_s < carry_.plan_due_s) return;
    carry_.path = carry_.next_plan.get();
    carry_.plan_ms.push_back(carry_.path.plan_ms);
    carry_.s = 0.0;
    carry_.arrived_s = -1.0;
  }
  const double full_joint_rad = carry_.path.joint_rad * carry_.path.steps / std::max<double>(1.0, static_cast<double>(carry_.path.q.size() - 1));
  const double ds = std::min({config_.carry_speed_mps * dt_s / std::max(carry_.path.distance_m, 1e-12),
                              config_.carry_turn_rate_rad_s * dt_s / std::max(carry_.path.turn_rad, 1e-12),
                              motion_.config().speed_radps * dt_s / std::max(full_joint_rad, 1e-12)});
  const double s_end = static_cast<double>(carry_.path.q.size() - 1) / carry_.path.steps;   // where the path ends (1 if complete)
  carry_.s = std::min(s_end, carry_.s + ds);
  const double at = carry_.s * carry_.path.steps;
  const std::size_t i = std::min(static_cast<std::size_t>(at), carry_.path.q.size() - 1);
  const std::size_t j = std::min(i + 1, carry_.path.q.size() - 1);
  q_cmd_ = carry_.path.q[i] + (at - static_cast<double>(i)) * (carry_.path.q[j] - carry_.path.q[i]);
  // Reached when the command is at the path's end and the measured TCP too, or, where the arm
  // cannot get nearer, once the command has been there for carry_settle_s.
  if (carry_.s < s_end) {
    carry_.arrived_s = -1.0;
    return;
  }
  if (carry_.arrived_s < 0.0) carry_.arrived_s = in.t_s;
  kin_.update(carry_.path.q.back());
  const Eigen::Vector3d p_end = kin_.tcp_pose().translation();
  kin_.update(in.q);
  const bool reached = (kin_.tcp_pose().translation() - p_end).norm() < config_.carry_tolerance_m ||
                       in.t_s - carry_.arrived_s > config_.carry_settle_s;
  if (!reached) return;
  // A plan that ends short of its pose may have been blocked by something that moves on (the
  // giver's hand at its stand-off, going home): wait carry_settle_s at its end, then plan the
  // same pose again from there, at most carry_replans times.
  if (!carry_.path.complete() && carry_.replans < config_.carry_replans) {
    if (in.t_s - carry_.arrived_s <= config_.carry_settle_s) return;
    ++carry_.replans;
    request_carry_plan(in.environment, in.t_s);
    return;
  }
  carry_.replans = 0;
  if (carry_.index + 1 < plan_.carry_to.size()) {
    ++carry_.index;
    request_carry_plan(in.environment, in.t_s);
    return;
  }
  enter(plan_.give ? GraspPhase::Present : GraspPhase::Hold, in.t_s);
}

}  // namespace thorgrasp::grasp
