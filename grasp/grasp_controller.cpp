#include "grasp/grasp_controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace thorgrasp::grasp {

const char* phase_name(GraspPhase phase) {
  switch (phase) {
    case GraspPhase::Wait: return "wait";
    case GraspPhase::Approach: return "approach";
    case GraspPhase::PreGrasp: return "pregrasp";
    case GraspPhase::Close: return "close";
    case GraspPhase::TakeOver: return "takeover";
    case GraspPhase::Verify: return "verify";
    case GraspPhase::Lift: return "lift";
    case GraspPhase::Carry: return "carry";
    case GraspPhase::Present: return "present";
    case GraspPhase::Hold: return "hold";
    case GraspPhase::Release: return "release";
    case GraspPhase::Retreat: return "retreat";
    case GraspPhase::Done: return "done";
    case GraspPhase::Failed: return "failed";
  }
  return "?";
}

std::optional<GraspPhase> parse_phase(std::string_view name) {
  for (GraspPhase phase : kGraspPhases) {
    if (name == phase_name(phase)) return phase;
  }
  return std::nullopt;
}

const char* failure_name(GraspFailure failure) {
  switch (failure) {
    case GraspFailure::None: return "none";
    case GraspFailure::TrackingLost: return "tracking_lost";
    case GraspFailure::NoFeasibleGrasp: return "no_feasible_grasp";
    case GraspFailure::Collision: return "collision";
    case GraspFailure::Missed: return "missed";
    case GraspFailure::Dropped: return "dropped";
    case GraspFailure::OffGoal: return "off_goal";
    case GraspFailure::Timeout: return "timeout";
  }
  return "?";
}

ObserverConfig with_gripper_of(const RobotModel& model, ObserverConfig config) {
  if (std::isnan(config.max_opening_m)) config.max_opening_m = model.max_opening_m;
  return config;
}

GraspConfig with_gripper_of(const RobotModel& model, GraspConfig config) {
  if (std::isnan(config.gripper_open_m)) config.gripper_open_m = model.max_opening_m;
  config.observer = with_gripper_of(model, config.observer);
  return config;
}

GraspController::GraspController(const RobotModel& model, const Eigen::Isometry3d& T_world_base,
                                 const Eigen::VectorXd& q_home, GraspConfig config)
    : config_(with_gripper_of(model, config)),
      motion_(model, T_world_base, q_home, config.motion),
      kin_(model, T_world_base),
      q_home_(q_home),
      q_cmd_(q_home),
      gripper_cmd_m_(config_.gripper_open_m) {
  approach_.q_star = q_home;
  approach_.q_pre = q_home;
}

void GraspController::set_plan(GraspPlan plan) {
  plan_ = std::move(plan);
  if (plan_.take) phase_ = GraspPhase::Wait;
}

bool GraspController::holding() const {
  switch (phase_) {
    case GraspPhase::TakeOver:
    case GraspPhase::Verify:
    case GraspPhase::Lift:
    case GraspPhase::Carry:
    case GraspPhase::Present:
    case GraspPhase::Hold: return true;
    default: return false;
  }
}

void GraspController::enter(GraspPhase phase, double t_s) {
  // What the open hand carried is judged over approach and pre-grasp ticks only
  if (phase != GraspPhase::Approach && phase != GraspPhase::PreGrasp) recent_in_hand_.clear();
  phase_ = phase;
  phase_start_s_ = t_s;
}

void GraspController::retry(GraspFailure reason, double t_s) {
  ++retries_;
  last_retry_reason_ = reason;
  grip_.T_tcp_object.reset();
  approach_.chosen.reset();
  approach_.detour.clear();
  gripper_cmd_m_ = config_.gripper_open_m;
  grip_.stopped_since_s = -1.0;
  if (retries_ > config_.max_retries) {
    failure_ = reason;
    enter(GraspPhase::Failed, t_s);
    return;
  }
  enter(GraspPhase::Approach, t_s);
}

std::optional<Eigen::Isometry3d> GraspController::kinematic_map(const Eigen::VectorXd& q) {
  if (!grip_.T_tcp_object) return std::nullopt;
  kin_.update(q);
  return kin_.tcp_pose() * *grip_.T_tcp_object;
}

GraspOutput grasp_tick(GraspController& controller, GraspObserver& observer, const GraspInput& input, double dt_s) {
  if (const std::optional<TrackedCuboid> wanted = controller.sense(input, dt_s)) {
    observer.update(input.q, *wanted, input.environment);
  }
  GraspOutput out = controller.act(input, observer, dt_s);
  if (out.given_up) observer.reseed(out.given_up->candidate, out.given_up->q);
  return out;
}

std::optional<TrackedCuboid> GraspController::sense(const GraspInput& in, double dt_s) {
  const double t = in.t_s;
  sensed_ = true;
  if (!started_) {
    q_cmd_ = in.q;
    last_width_m_ = in.gripper_width_m;
    started_ = true;
  }

  // The arm is being moved by someone: comply (take the measured configuration as the command).
  // A close goes on (a hand shoved off the object closes on nothing: a retry `missed`, as any close).
  const bool disturbed = (in.q - q_cmd_).cwiseAbs().maxCoeff() > config_.disturbance_rad;
  if (disturbed) q_cmd_ = in.q;
  if (disturbed && (phase_ == GraspPhase::Verify || phase_ == GraspPhase::Lift)) {
    // Shoved with the fingers closed on the object: keep the grip (opening it drops the object, or
    // leaves it wedged in the open fingers) and go on raising the hand from where it was left, to
    // the heights above the grasp it was to reach: the raise takes the hand's measured place and
    // orientation, its base is the measured TCP height at the grasp (the one the rise test
    // compares with), and the height reached is where the hand is now. Verify's heights stay those
    // of the grasp; the slip and drop checks still judge the grip.
    kin_.update(in.q);
    grip_.T_world_tcp = kin_.tcp_pose();
    grip_.T_world_tcp.translation().z() = grip_.tcp_z_m;
    grip_.lift_height_m = std::clamp(kin_.tcp_pose().translation().z() - grip_.tcp_z_m, 0.0, raise_goal_m());
  }

  // Tracking: how long the object has been lost. A loss ends once the object has been tracked
  // `lost_regain_s` in a row: a tracker that keeps finding the object and losing it again (the hand
  // hides it from the camera, a fit on something else that does not hold) stays lost for the
  // back-off and the timeout.
  if (in.object) {
    last_object_ = in.object;
    if (tracked_since_s_ < 0.0) tracked_since_s_ = t;
    if (t - tracked_since_s_ >= config_.lost_regain_s) lost_since_s_ = -1.0;
    recent_object_positions_.emplace_back(t, in.object->T_world_box.translation());
    while (recent_object_positions_.front().first < t - config_.still_window_s) recent_object_positions_.pop_front();
  } else {
    tracked_since_s_ = -1.0;
    if (lost_since_s_ < 0.0) lost_since_s_ = t;
  }
  finger_speed_mps_ = std::abs(in.gripper_width_m - last_width_m_) / dt_s;
  last_width_m_ = in.gripper_width_m;

  // Looking for a grasp: the observer steps every candidate towards the tracked cuboid. While the
  // partner brings the object, the grasp is planned where it will be presented.
  observation_.reset();
  if ((phase_ == GraspPhase::Approach || phase_ == GraspPhase::PreGrasp) && in.object) {
    const std::optional<Eigen::Isometry3d> meet_at = in.giver ? in.giver->present_pose : std::nullopt;
    observation_ = waits_at_standoff(plan_, in) && meet_at ? TrackedCuboid{*meet_at, in.object->size_m} : *in.object;
  }
  return observation_;
}

GraspOutput GraspController::act(const GraspInput& in, const GraspObserver& observer, double dt_s) {
  if (!sensed_) throw std::logic_error("GraspController::act() without sense() in the same tick");
  sensed_ = false;
  GraspOutput out;
  t_s_ = in.t_s;
  // The phase's own part of the tick (grasp_approach.cpp, grasp_close.cpp, grasp_carry.cpp, grasp_hand_over.cpp).
  switch (phase_) {
    case GraspPhase::Wait: wait(in); break;
    case GraspPhase::Approach:
    case GraspPhase::PreGrasp: approach(in, observer, dt_s, out); break;
    case GraspPhase::Close: close(in); break;
    case GraspPhase::TakeOver: take_over(in); break;
    case GraspPhase::Verify:
    case GraspPhase::Lift:
    case GraspPhase::Carry:
    case GraspPhase::Present:
    case GraspPhase::Hold: hold_object(in, dt_s); break;
    case GraspPhase::Release: release(in); break;
    case GraspPhase::Retreat: retreat(in, dt_s); break;
    case GraspPhase::Done: gripper_cmd_m_ = config_.gripper_open_m; break;
    case GraspPhase::Failed: break;
  }

  out.q_target = q_cmd_;
  out.gripper_width_m = gripper_cmd_m_;
  out.phase = phase_;
  return out;
}

}  // namespace thorgrasp::grasp
