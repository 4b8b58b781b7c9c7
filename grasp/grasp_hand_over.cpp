#include "grasp/grasp_controller.hpp"

#include <algorithm>

// The hand-over: the taker waits, closes on the object in the giver's hand and holds it until the
// giver lets go; the giver presents, releases and retreats. The partners talk only through
// HandOverMessage (docs/grasping.md, "Carrying and hand-over").
namespace thorgrasp::grasp {

GraspController::PartnerSignals GraspController::partner_signals(const GraspInput& in) {
  PartnerSignals p;
  p.coming = in.giver && (in.giver->phase == GraspPhase::Lift || in.giver->phase == GraspPhase::Carry ||
                          in.giver->phase == GraspPhase::Present);
  p.presenting = in.giver && in.giver->presenting;
  p.released = in.giver && in.giver->released;
  p.holding = in.taker && in.taker->phase == GraspPhase::TakeOver;
  return p;
}

HandOverMessage GraspController::message() const {
  HandOverMessage m;
  m.phase = phase_;
  if (plan_.give && !plan_.carry_to.empty()) m.present_pose = plan_.carry_to.back();
  m.presenting = phase_ == GraspPhase::Present && t_s_ - phase_start_s_ > config_.present_settle_s;
  m.released = let_go();
  return m;
}

void GraspController::wait(const GraspInput& in) {
  // Hand-over taker: stay home, open, until the partner presents the object.
  gripper_cmd_m_ = config_.gripper_open_m;
  const PartnerSignals partner = partner_signals(in);
  if (partner.coming || partner.presenting) enter(GraspPhase::Approach, in.t_s);
}

void GraspController::take_over(const GraspInput& in) {
  const double t = in.t_s;
  // Closed on the object in the partner's hand: hold still until the partner lets go, then carry.
  gripper_cmd_m_ = config_.gripper_closed_m;
  if (in.gripper_width_m < config_.min_grip_width_m) {
    retry(GraspFailure::Missed, t);
    return;
  }
  if (!partner_signals(in).released) return;
  if (!time_lifted_s_) time_lifted_s_ = t;
  after_lift(in.environment, t);
}

void GraspController::present(const GraspInput& in) {
  // Held still at the hand-over pose; once the partner has closed on the object, let go.
  const double t = in.t_s;
  if (partner_signals(in).holding && t - phase_start_s_ > config_.present_settle_s) {
    gripper_cmd_m_ = config_.gripper_open_m;
    enter(GraspPhase::Release, t);
  }
}

void GraspController::release(const GraspInput& in) {
  const double t = in.t_s;
  // Open until each finger is release_gap_m off the object (at most release_s), then back off
  // along the approach axis.
  gripper_cmd_m_ = config_.gripper_open_m;
  const bool open = in.gripper_width_m >= std::min(grip_.width_m + 2.0 * config_.release_gap_m, config_.gripper_open_m);
  if (!open && t - phase_start_s_ < config_.release_s) return;
  grip_.T_tcp_object.reset();
  kin_.update(q_cmd_);
  Eigen::Isometry3d T_back = kin_.tcp_pose();
  T_back.translation() -= config_.pregrasp_distance_m * T_back.linear().col(2);
  hand_over_.q_backoff = solve_tcp_pose(kin_, q_cmd_, T_back, config_.ik).q;
  enter(GraspPhase::Retreat, t);
}

void GraspController::retreat(const GraspInput& in, double dt_s) {
  const double t = in.t_s;
  // Back off to the stand-off, then home, at the motion's speed limits.
  gripper_cmd_m_ = config_.gripper_open_m;
  const Eigen::VectorXd& goal = hand_over_.backed_off ? q_home_ : hand_over_.q_backoff;
  q_cmd_ = motion_.limited_step(q_cmd_, goal, dt_s);
  if ((q_cmd_ - goal).norm() < motion_.config().arrived_rad) {
    if (hand_over_.backed_off) enter(GraspPhase::Done, t);
    hand_over_.backed_off = true;
  }
}

}  // namespace thorgrasp::grasp
