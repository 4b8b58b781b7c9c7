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
    case GraspFailure::Disturbed: return "disturbed";
    case GraspFailure::OffGoal: return "off_goal";
    case GraspFailure::Timeout: return "timeout";
  }
  return "?";
}

GraspController::GraspController(const RobotModel& model, const Eigen::Isometry3d& T_world_base,
                                 const Eigen::VectorXd& q_home, GraspConfig config)
    : config_(config),
      motion_(model, T_world_base, q_home, config.motion),
      kin_(model, T_world_base),
      q_home_(q_home),
      q_cmd_(q_home),
      gripper_cmd_m_(config.gripper_open_m),
      q_star_(q_home),
      q_pre_(q_home) {}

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

void GraspController::after_lift(const Environment& environment, double t_s) {
  carry_index_ = 0;
  carry_replans_ = 0;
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
  CarryRequest request{kin_, motion_, q_cmd_, q_home_, *T_tcp_object_, held_size_m_, plan_.carry_to[carry_index_],
                       environment.table, {}, {}, config_.ik, config_.carry_tolerance_m,
                       config_.carry_turn_tolerance_rad, config_.symmetry_tolerance_m};
  for (const OtherRobot& other : environment.robots) {
    request.robot_collision.push_back(*other.collision);
    request.robot_kinematics.push_back(*other.kinematics);
  }
  carry_plan_ = std::async(std::launch::async, plan_carry, std::move(request));
  carry_plan_due_s_ = t_s + config_.carry_plan_s;
}

void GraspController::carry(const GraspInput& in, double dt_s) {
  // Holding still until the segment's plan is due; then along the planned path at the carry speed
  // and turn rate (the path's share s of the straight line), interpolating the planned configurations.
  if (carry_plan_.valid()) {
    if (in.t_s < carry_plan_due_s_) return;
    carry_ = carry_plan_.get();
    carry_plan_ms_.push_back(carry_.plan_ms);
    carry_s_ = 0.0;
    carry_arrived_s_ = -1.0;
  }
  const double full_joint_rad = carry_.joint_rad * carry_.steps / std::max<double>(1.0, static_cast<double>(carry_.q.size() - 1));
  const double ds = std::min({config_.carry_speed_mps * dt_s / std::max(carry_.distance_m, 1e-12),
                              config_.carry_turn_rate_rad_s * dt_s / std::max(carry_.turn_rad, 1e-12),
                              motion_.config().speed_radps * dt_s / std::max(full_joint_rad, 1e-12)});
  const double s_end = static_cast<double>(carry_.q.size() - 1) / carry_.steps;   // where the path ends (1 if complete)
  carry_s_ = std::min(s_end, carry_s_ + ds);
  const double at = carry_s_ * carry_.steps;
  const std::size_t i = std::min(static_cast<std::size_t>(at), carry_.q.size() - 1);
  const std::size_t j = std::min(i + 1, carry_.q.size() - 1);
  q_cmd_ = carry_.q[i] + (at - static_cast<double>(i)) * (carry_.q[j] - carry_.q[i]);
  // Reached when the command is at the path's end and the measured TCP too, or, where the arm
  // cannot get nearer, once the command has been there for carry_settle_s.
  if (carry_s_ < s_end) {
    carry_arrived_s_ = -1.0;
    return;
  }
  if (carry_arrived_s_ < 0.0) carry_arrived_s_ = in.t_s;
  kin_.update(carry_.q.back());
  const Eigen::Vector3d p_end = kin_.tcp_pose().translation();
  kin_.update(in.q);
  const bool reached = (kin_.tcp_pose().translation() - p_end).norm() < config_.carry_tolerance_m ||
                       in.t_s - carry_arrived_s_ > config_.carry_settle_s;
  if (!reached) return;
  // A plan that ends short of its pose may have been blocked by something that moves on (the
  // giver's hand at its stand-off, going home): wait carry_settle_s at its end, then plan the
  // same pose again from there, at most carry_replans times.
  if (!carry_.complete() && carry_replans_ < config_.carry_replans) {
    if (in.t_s - carry_arrived_s_ <= config_.carry_settle_s) return;
    ++carry_replans_;
    request_carry_plan(in.environment, in.t_s);
    return;
  }
  carry_replans_ = 0;
  if (carry_index_ + 1 < plan_.carry_to.size()) {
    ++carry_index_;
    request_carry_plan(in.environment, in.t_s);
    return;
  }
  enter(plan_.give ? GraspPhase::Present : GraspPhase::Hold, in.t_s);
}

void GraspController::enter(GraspPhase phase, double t_s) {
  phase_ = phase;
  phase_start_s_ = t_s;
}

void GraspController::retry(GraspFailure reason, double t_s) {
  ++retries_;
  last_retry_reason_ = reason;
  T_tcp_object_.reset();
  chosen_.reset();
  detour_.clear();
  gripper_cmd_m_ = config_.gripper_open_m;
  stopped_since_s_ = -1.0;
  if (retries_ > config_.max_retries) {
    failure_ = reason;
    enter(GraspPhase::Failed, t_s);
    return;
  }
  enter(GraspPhase::Approach, t_s);
}

void GraspController::give_up_candidate(GraspOutput& out, double t_s) {
  // The way to the followed candidate collides (stalled after the detour, or its final approach
  // keeps running into the object): the observer re-seeds it. When that keeps happening the object
  // cannot be reached without collision.
  out.given_up = GiveUp{*chosen_, q_cmd_};
  chosen_.reset();
  given_up_s_ = t_s;
  detour_.clear();
  blocked_approaches_ = 0;
  if (++blocked_candidates_ > config_.max_blocked_candidates) {
    failure_ = GraspFailure::Collision;
    enter(GraspPhase::Failed, t_s);
  }
}

int nearest_good_candidate(const std::vector<GraspCandidate>& candidates, int best, const Eigen::VectorXd& q,
                           double window_m) {
  const double limit_m = candidates[static_cast<std::size_t>(best)].centre_distance_m + window_m;
  int chosen = best;
  double chosen_gap = (candidates[static_cast<std::size_t>(best)].q - q).squaredNorm();
  for (int i = 0; i < static_cast<int>(candidates.size()); ++i) {
    const GraspCandidate& c = candidates[static_cast<std::size_t>(i)];
    if (!c.usable() || c.centre_distance_m > limit_m) continue;
    const double gap = (c.q - q).squaredNorm();
    if (gap < chosen_gap) chosen = i, chosen_gap = gap;
  }
  return chosen;
}

void GraspController::choose_candidate(const GraspObserver& observer, double t_s) {
  const std::vector<GraspCandidate>& c = observer.candidates();
  const auto at = [&](int i) -> const GraspCandidate& { return c[static_cast<std::size_t>(i)]; };
  const auto usable = [&](int i) { return at(i).usable(); };
  // A followed candidate that was re-seeded is a new candidate: drop it at once.
  if (chosen_ && at(*chosen_).age < chosen_age_) chosen_.reset();
  // The followed candidate survives short lapses (tracking noise flickers feasibility).
  if (chosen_) {
    unusable_ticks_ = usable(*chosen_) ? 0 : unusable_ticks_ + 1;
    if (unusable_ticks_ > config_.chosen_patience_ticks) chosen_.reset();
  }
  const std::optional<int> best = observer.best();
  if (!best) return;
  const bool recently_given_up = t_s - given_up_s_ < config_.stall_s;
  // Hysteresis: a settled candidate takes over only when clearly nearer the centre, and never
  // during the final approach (the hand is at the object: a new target would sweep it across).
  const bool settled = at(*best).age >= config_.observer.alpha_ticks && phase_ != GraspPhase::PreGrasp;
  if (!chosen_ || (settled && usable(*chosen_) &&
                   at(*best).centre_distance_m < at(*chosen_).centre_distance_m - config_.switch_improvement_m) ||
      (!usable(*chosen_) && unusable_ticks_ > config_.chosen_patience_ticks / 2)) {
    // Just after a give-up the nearest posture is mostly the given-up grasp again (re-seeded at
    // the arm): then the best.
    chosen_ = recently_given_up ? *best : nearest_good_candidate(c, *best, q_cmd_, config_.posture_window_m);
    unusable_ticks_ = 0;
  } else if (phase_ != GraspPhase::PreGrasp && !recently_given_up && usable(*chosen_)) {
    // About as good a grasp in a settled posture much nearer the arm (the arm was dragged away,
    // say): take it, rather than going round to the far posture.
    const int nearer = nearest_good_candidate(c, *best, q_cmd_, config_.posture_window_m);
    if (nearer != *chosen_ && at(nearer).age >= config_.observer.alpha_ticks &&
        (at(nearer).q - q_cmd_).norm() < (at(*chosen_).q - q_cmd_).norm() - config_.switch_posture_rad) {
      chosen_ = nearer;
      unusable_ticks_ = 0;
    }
  }
  chosen_age_ = chosen_ ? at(*chosen_).age : 0;
}

std::vector<Eigen::VectorXd> GraspController::pregrasp_path(const GraspCandidate& candidate) {
  // Configurations whose TCP lies on the straight line from the stand-off to the grasp (the
  // candidate's orientation), from the stand-off inwards, each solved from the next one.
  const int n = std::max(1, config_.pregrasp_waypoints);
  std::vector<Eigen::VectorXd> path(static_cast<std::size_t>(n));
  Eigen::VectorXd q = candidate.q;
  for (int i = n - 1; i >= 0; --i) {
    Eigen::Isometry3d T = candidate.T_world_tcp;
    const double back_m = config_.pregrasp_distance_m * (n - i) / n;
    T.translation() -= back_m * candidate.T_world_tcp.linear().col(2);
    q = solve_tcp_pose(kin_, q, T, config_.ik).q;
    path[static_cast<std::size_t>(i)] = q;
  }
  return path;
}

std::vector<Eigen::VectorXd> GraspController::detour_above(const TrackedCuboid& object) {
  // First the hand straight up from where it stalled (q_detour_start_) until the TCP is
  // detour_clearance_m above the object's highest corner; then the stand-off pose raised as high,
  // and configurations on the vertical line down from there to the stand-off (each solved from the
  // one below): T then reaches the stand-off from straight above, over whatever blocked the direct line.
  Eigen::Isometry3d T = T_world_tcp_target_;
  T.translation() -= config_.pregrasp_distance_m * T_world_tcp_target_.linear().col(2);
  const Eigen::Matrix3d& R = object.T_world_box.linear();
  const double clear_z = object.T_world_box.translation().z() + 0.5 * (R.row(2).cwiseAbs().dot(object.size_m)) +
                         config_.detour_clearance_m;
  const double z_pre = T.translation().z();
  const double rise_m = std::max(0.0, clear_z - z_pre);
  const int n = std::max(1, config_.pregrasp_waypoints - 1);
  std::vector<Eigen::VectorXd> path(static_cast<std::size_t>(n) + 1);
  Eigen::VectorXd q = via_.front();
  for (int i = n - 1; i >= 0; --i) {
    T.translation().z() = z_pre + rise_m * (n - i) / n;
    q = solve_tcp_pose(kin_, q, T, config_.ik).q;
    path[static_cast<std::size_t>(i) + 1] = q;
  }
  kin_.update(q_detour_start_);
  Eigen::Isometry3d T_lift = kin_.tcp_pose();
  T_lift.translation().z() = std::max(T_lift.translation().z(), clear_z);
  path.front() = solve_tcp_pose(kin_, q_detour_start_, T_lift, config_.ik).q;
  return path;
}

Eigen::VectorXd GraspController::lift_target(double height_m) {
  Eigen::Isometry3d T = T_world_tcp_grasp_;
  T.translation().z() += height_m;
  return solve_tcp_pose(kin_, q_cmd_, T, config_.ik).q;
}

Eigen::VectorXd GraspController::tcp_speed_limited(const Eigen::VectorXd& q_next, double speed_mps, double dt_s) {
  // Over one tick the TCP's displacement is linear in the joint step.
  kin_.update(q_cmd_);
  const Eigen::Vector3d p_from = kin_.tcp_pose().translation();
  kin_.update(q_next);
  const double moved_m = (kin_.tcp_pose().translation() - p_from).norm();
  const double max_m = speed_mps * dt_s;
  return moved_m > max_m ? Eigen::VectorXd(q_cmd_ + (max_m / moved_m) * (q_next - q_cmd_)) : q_next;
}

std::optional<Eigen::Isometry3d> GraspController::kinematic_map(const Eigen::VectorXd& q) {
  if (!T_tcp_object_) return std::nullopt;
  kin_.update(q);
  return kin_.tcp_pose() * *T_tcp_object_;
}

HandOverMessage GraspController::message() const {
  HandOverMessage m;
  m.phase = phase_;
  if (plan_.give && !plan_.carry_to.empty()) m.present_pose = plan_.carry_to.back();
  m.presenting = phase_ == GraspPhase::Present && t_s_ - phase_start_s_ > config_.present_settle_s;
  m.released = let_go();
  return m;
}

GraspOutput grasp_tick(GraspController& controller, GraspObserver& observer, const GraspInput& input, double dt_s) {
  if (const std::optional<Observation> wanted = controller.sense(input, dt_s)) {
    observer.update(wanted->q_t, wanted->object, input.environment);
  }
  GraspOutput out = controller.act(input, observer, dt_s);
  if (out.given_up) observer.reseed(out.given_up->candidate, out.given_up->q);
  return out;
}

namespace {
// Hand-over taker while the giver still moves the object: it goes only as far as the stand-off;
// the final approach waits until the object is held still at the hand-over pose. Once the giver
// has let go (the object fell in the hand-over, say), the taker picks it up wherever it is.
bool waits_at_standoff(const GraspPlan& plan, const GraspInput& in) {
  const bool released = in.giver && in.giver->released;
  const bool presenting = in.giver && in.giver->presenting;
  return plan.take && !released && !presenting;
}
}  // namespace

std::optional<Observation> GraspController::sense(const GraspInput& in, double dt_s) {
  const double t = in.t_s;
  sensed_ = true;
  if (!started_) {
    q_cmd_ = in.q;
    last_width_m_ = in.gripper_width_m;
    started_ = true;
  }

  // The arm is being moved by someone: comply (take the measured configuration as the command).
  const bool disturbed = (in.q - q_cmd_).cwiseAbs().maxCoeff() > config_.disturbance_rad;
  if (disturbed) q_cmd_ = in.q;
  if (disturbed && (phase_ == GraspPhase::Close || phase_ == GraspPhase::Verify || phase_ == GraspPhase::Lift)) {
    retry(GraspFailure::Disturbed, t);
  }

  // Tracking: how long the object has been lost.
  if (in.object) {
    last_object_ = in.object;
    lost_since_s_ = -1.0;
  } else if (lost_since_s_ < 0.0) {
    lost_since_s_ = t;
  }
  finger_speed_mps_ = std::abs(in.gripper_width_m - last_width_m_) / dt_s;
  last_width_m_ = in.gripper_width_m;

  // Looking for a grasp: the observer steps every candidate towards the tracked cuboid. While the
  // partner brings the object, the grasp is planned where it will be presented.
  observation_.reset();
  if ((phase_ == GraspPhase::Approach || phase_ == GraspPhase::PreGrasp) && in.object) {
    const std::optional<Eigen::Isometry3d> meet_at = in.giver ? in.giver->present_pose : std::nullopt;
    observation_ = Observation{q_cmd_, waits_at_standoff(plan_, in) && meet_at ? TrackedCuboid{*meet_at, in.object->size_m}
                                                                                 : *in.object};
  }
  return observation_;
}

GraspOutput GraspController::act(const GraspInput& in, const GraspObserver& observer, double dt_s) {
  if (!sensed_) throw std::logic_error("GraspController::act() without sense() in the same tick");
  sensed_ = false;
  GraspOutput out;
  const double t = in.t_s;
  t_s_ = t;
  const bool partner_coming = in.giver && (in.giver->phase == GraspPhase::Lift || in.giver->phase == GraspPhase::Carry ||
                                           in.giver->phase == GraspPhase::Present);
  const bool partner_presenting = in.giver && in.giver->presenting;
  const bool partner_released = in.giver && in.giver->released;
  const bool partner_holding = in.taker && in.taker->phase == GraspPhase::TakeOver;

  switch (phase_) {
    case GraspPhase::Wait:
      // Hand-over taker: stay home, open, until the partner presents the object.
      gripper_cmd_m_ = config_.gripper_open_m;
      if (partner_coming || partner_presenting) enter(GraspPhase::Approach, t);
      break;
    case GraspPhase::Approach:
    case GraspPhase::PreGrasp: {
      gripper_cmd_m_ = config_.gripper_open_m;
      if (!in.object) {
        if (t - lost_since_s_ > config_.lost_timeout_s) {
          failure_ = GraspFailure::TrackingLost;
          enter(GraspPhase::Failed, t);
        }
        // Hold still until the tracker has the object again; if that takes long, the hand itself
        // may hide the object from the camera: back off slowly towards home.
        if (t - lost_since_s_ > config_.lost_backoff_s) {
          q_cmd_ = tcp_speed_limited(motion_.limited_step(q_cmd_, q_home_, dt_s), config_.pregrasp_speed_mps, dt_s);
        }
        break;
      }
      // Follow the chosen one of the candidates the observer stepped towards `observed` this tick.
      const bool wait_at_standoff = waits_at_standoff(plan_, in);
      const TrackedCuboid& observed = observation_->object;
      choose_candidate(observer, t);
      if (!chosen_) {
        if (no_grasp_since_s_ < 0.0) no_grasp_since_s_ = t;
        if (t - no_grasp_since_s_ > config_.no_grasp_timeout_s) {
          failure_ = GraspFailure::NoFeasibleGrasp;
          enter(GraspPhase::Failed, t);
        }
        break;
      }
      no_grasp_since_s_ = -1.0;
      if (chosen_ != last_chosen_) {
        blocked_approaches_ = 0;
        detour_.clear();
        stall_gap_rad_ = std::numeric_limits<double>::infinity();
        stall_since_s_ = t;
      }
      last_chosen_ = chosen_;
      const GraspCandidate& candidate = observer.candidates()[static_cast<std::size_t>(*chosen_)];
      // The target follows the candidate; during pre-grasp it is held (a candidate still settling
      // in its null space would keep moving the end of T) unless the grasp pose itself moved.
      const bool target_moved =
          (candidate.T_world_tcp.translation() - T_world_tcp_target_.translation()).norm() > config_.retarget_m ||
          Eigen::AngleAxisd(candidate.T_world_tcp.linear().transpose() * T_world_tcp_target_.linear()).angle() >
              config_.retarget_rad;
      if (phase_ != GraspPhase::PreGrasp || target_moved || via_.empty()) {
        q_star_ = candidate.q;
        T_world_tcp_target_ = candidate.T_world_tcp;
        via_ = pregrasp_path(candidate);
        if (!detour_.empty()) detour_ = detour_above(observed);
      }
      q_pre_ = via_.front();

      // Move along T = q0 -> [detour] -> q_pre -> (straight line of the TCP) -> q*, slower after
      // q_pre (pre-grasp).
      std::vector<Eigen::VectorXd> via;
      via.reserve(detour_.size() + via_.size());
      via.insert(via.end(), detour_.begin(), detour_.end());
      via.insert(via.end(), via_.begin(), via_.end());
      std::vector<Eigen::VectorXd> T = {q_home_};
      T.insert(T.end(), via.begin(), via.end());
      T.push_back(q_star_);
      const PolylinePoint at = closest_on_polyline(T, q_cmd_);
      // Arc length of T up to q_pre: where the final segment starts.
      double s_pre = 0.0;
      for (std::size_t k = 0; k <= detour_.size(); ++k) s_pre += (T[k + 1] - T[k]).norm();
      const bool final_segment = at.s >= s_pre - motion_.config().tau_rad;
      const MotionStep m = wait_at_standoff
                               ? motion_.step(q_cmd_, q_pre_, detour_, &*in.object, in.environment, dt_s)   // T = q0 -> [detour] -> q_pre
                               : motion_.step(q_cmd_, q_star_, via, &*in.object, in.environment, dt_s);
      // The final approach at the pre-grasp TCP speed (within the joint limits of the step).
      q_cmd_ = final_segment && !wait_at_standoff ? tcp_speed_limited(m.q_next, config_.pregrasp_speed_mps, dt_s) : m.q_next;
      out.backstep = m.backstep;
      out.blocking = m.blocking;
      // Stalled: backstepping at the same place, T blocked and q* not moving (the backstep limit
      // cycle). First send T over the object; stalled again, give the candidate up.
      const double gap_rad = (q_cmd_ - q_star_).norm();
      if (gap_rad < stall_gap_rad_ - config_.stall_progress_rad) {
        stall_gap_rad_ = gap_rad;
        stall_since_s_ = t;
      } else if (m.backstep && t - stall_since_s_ > config_.stall_s) {
        if (detour_.empty()) {
          q_detour_start_ = q_cmd_;
          detour_ = detour_above(observed);
          ++detours_;
        } else {
          give_up_candidate(out, t);
        }
        stall_gap_rad_ = gap_rad;
        stall_since_s_ = t;
      }
      const GraspPhase now =
          final_segment && !m.backstep && !wait_at_standoff ? GraspPhase::PreGrasp : GraspPhase::Approach;
      // A final approach that keeps running into the object: that candidate cannot be executed.
      if (chosen_ && phase_ == GraspPhase::PreGrasp && now == GraspPhase::Approach && ++blocked_approaches_ >= config_.max_blocked_approaches) {
        give_up_candidate(out, t);
      }
      if (phase_ == GraspPhase::Failed) break;
      if (now != phase_) enter(now, t);

      // At the grasp configuration, with the measured TCP there too: close.
      kin_.update(in.q);
      const double tcp_error_m = (kin_.tcp_pose().translation() - T_world_tcp_target_.translation()).norm();
      const bool usable = candidate.usable();
      if (phase_ == GraspPhase::PreGrasp && usable && m.arrived && tcp_error_m < config_.grasp_position_tolerance_m) {
        extent_m_ = candidate.closing_extent_m;
        gripper_cmd_m_ = config_.gripper_closed_m;
        stopped_since_s_ = -1.0;
        enter(GraspPhase::Close, t);
      }
      break;
    }
    case GraspPhase::Close: {
      // Close force-limited until the fingers stop, then judge the width.
      gripper_cmd_m_ = config_.gripper_closed_m;
      if (finger_speed_mps_ > config_.finger_stopped_mps || t - phase_start_s_ < config_.close_min_s) {
        stopped_since_s_ = -1.0;
        break;
      }
      if (stopped_since_s_ < 0.0) stopped_since_s_ = t;
      if (t - stopped_since_s_ < config_.close_settle_s) break;
      if (in.gripper_width_m < config_.min_grip_width_m ||
          in.gripper_width_m < extent_m_ - config_.grip_width_slack_m) {
        retry(GraspFailure::Missed, t);
        break;
      }
      grasp_width_m_ = in.gripper_width_m;
      kin_.update(q_cmd_);
      T_world_tcp_grasp_ = kin_.tcp_pose();
      kin_.update(in.q);
      tcp_z_grasp_m_ = kin_.tcp_pose().translation().z();
      object_z_grasp_m_ = last_object_ ? last_object_->T_world_box.translation().z() : 0.0;
      if (last_object_) {
        T_tcp_grasp_object_ = kin_.tcp_pose().inverse() * last_object_->T_world_box;
        held_size_m_ = last_object_->size_m;
      }
      // The kinematic map starts with the grasp: verify then judges the tracker's pose, registered
      // from the map's guess. A hand-over taker's map guides the tracker once the giver lets go.
      T_tcp_object_ = T_tcp_grasp_object_;
      lift_height_m_ = 0.0;
      enter(plan_.take && !partner_released ? GraspPhase::TakeOver : GraspPhase::Verify, t);
      break;
    }
    case GraspPhase::TakeOver: {
      // Closed on the object in the partner's hand: hold still until the partner lets go, then carry.
      gripper_cmd_m_ = config_.gripper_closed_m;
      if (in.gripper_width_m < config_.min_grip_width_m) {
        retry(GraspFailure::Missed, t);
        break;
      }
      if (!partner_released) break;
      if (!time_lifted_s_) time_lifted_s_ = t;
      after_lift(in.environment, t);
      break;
    }
    case GraspPhase::Verify:
    case GraspPhase::Lift:
    case GraspPhase::Carry:
    case GraspPhase::Present:
    case GraspPhase::Hold: {
      gripper_cmd_m_ = config_.gripper_closed_m;
      // Slip: the fingers close further than at the grasp.
      if (in.gripper_width_m < grasp_width_m_ - config_.slip_width_m) {
        retry(GraspFailure::Dropped, t);
        break;
      }
      // Drop: the tracked object left the hand (compared with the kinematic map while lifted).
      if (phase_ != GraspPhase::Verify && in.object) {
        const std::optional<Eigen::Isometry3d> expected = kinematic_map(in.q);
        if (expected && (expected->translation() - in.object->T_world_box.translation()).norm() >
                            config_.drop_distance_m) {
          retry(GraspFailure::Dropped, t);
          break;
        }
      }
      if (phase_ == GraspPhase::Carry) {
        carry(in, dt_s);
        break;
      }
      if (phase_ == GraspPhase::Present) {
        // Held still at the hand-over pose; once the partner has closed on the object, let go.
        if (partner_holding && t - phase_start_s_ > config_.present_settle_s) {
          gripper_cmd_m_ = config_.gripper_open_m;
          enter(GraspPhase::Release, t);
        }
        break;
      }
      if (phase_ == GraspPhase::Hold) break;
      const double goal_m = phase_ == GraspPhase::Verify ? config_.verify_lift_m : config_.lift_m;
      if (phase_ != GraspPhase::Hold) {
        lift_height_m_ = std::min(goal_m, lift_height_m_ + config_.lift_speed_mps * dt_s);
        q_cmd_ = lift_target(lift_height_m_);
      }
      kin_.update(in.q);
      const double tcp_rise_m = kin_.tcp_pose().translation().z() - tcp_z_grasp_m_;
      if (lift_height_m_ < goal_m || tcp_rise_m < config_.lift_rise_fraction * goal_m) break;
      if (phase_ == GraspPhase::Verify) {
        // The object must have come along.
        const double object_rise_m = last_object_ ? last_object_->T_world_box.translation().z() - object_z_grasp_m_ : 0.0;
        if (!in.object || object_rise_m < config_.verify_follow_fraction * tcp_rise_m) {
          retry(GraspFailure::Missed, t);
          break;
        }
        enter(GraspPhase::Lift, t);
      } else if (phase_ == GraspPhase::Lift) {
        if (!time_lifted_s_) time_lifted_s_ = t;
        after_lift(in.environment, t);
      }
      break;
    }
    case GraspPhase::Release: {
      // Open until each finger is release_gap_m off the object (at most release_s), then back off
      // along the approach axis.
      gripper_cmd_m_ = config_.gripper_open_m;
      const bool open = in.gripper_width_m >= std::min(grasp_width_m_ + 2.0 * config_.release_gap_m, config_.gripper_open_m);
      if (!open && t - phase_start_s_ < config_.release_s) break;
      T_tcp_object_.reset();
      kin_.update(q_cmd_);
      Eigen::Isometry3d T_back = kin_.tcp_pose();
      T_back.translation() -= config_.pregrasp_distance_m * T_back.linear().col(2);
      q_pre_ = solve_tcp_pose(kin_, q_cmd_, T_back, config_.ik).q;
      enter(GraspPhase::Retreat, t);
      break;
    }
    case GraspPhase::Retreat: {
      // Back off to the stand-off, then home, at the motion's speed limits.
      gripper_cmd_m_ = config_.gripper_open_m;
      const Eigen::VectorXd& goal = backed_off_ ? q_home_ : q_pre_;
      q_cmd_ = motion_.limited_step(q_cmd_, goal, dt_s);
      if ((q_cmd_ - goal).norm() < motion_.config().arrived_rad) {
        if (backed_off_) enter(GraspPhase::Done, t);
        backed_off_ = true;
      }
      break;
    }
    case GraspPhase::Done:
      gripper_cmd_m_ = config_.gripper_open_m;
      break;
    case GraspPhase::Failed:
      break;
  }

  out.q_target = q_cmd_;
  out.gripper_width_m = gripper_cmd_m_;
  out.phase = phase_;
  return out;
}

}  // namespace thorgrasp::grasp
