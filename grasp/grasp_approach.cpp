#include "grasp/grasp_controller.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

// Approach and pre-grasp: the candidate to follow, T = q0 -> [anchor] -> [detour] -> q_pre -> q*, the final
// approach at the TCP speed, stalls, detours and given-up candidates (docs/grasping.md, "Phases").
namespace thorgrasp::grasp {

// Hand-over taker while the giver still moves the object: it goes only as far as the stand-off;
// the final approach waits until the object is held still at the hand-over pose. Once the giver
// has let go (the object fell in the hand-over, say), the taker picks it up wherever it is.
bool GraspController::waits_at_standoff(const GraspPlan& plan, const GraspInput& in) {
  const bool released = in.giver && in.giver->released;
  const bool presenting = in.giver && in.giver->presenting;
  return plan.take && !released && !presenting;
}

void GraspController::give_up_candidate(GraspOutput& out, double t_s) {
  // The way to the followed candidate collides (stalled after the detour, or its final approach
  // keeps running into the object): the observer re-seeds it. When that keeps happening the object
  // cannot be reached without collision.
  out.given_up = GiveUp{*approach_.chosen, q_cmd_};
  approach_.chosen.reset();
  approach_.given_up_s = t_s;
  approach_.detour.clear();
  approach_.blocked_approaches = 0;
  if (++approach_.blocked_candidates > config_.max_blocked_candidates) {
    failure_ = GraspFailure::Collision;
    enter(GraspPhase::Failed, t_s);
  }
}

namespace {

// Whether the joint-space line from q_from to q_to collides (checked every step_rad; q_from itself
// is not checked).
bool way_collides(BacksteppingController& motion, double step_rad, const Eigen::VectorXd& q_from,
                  const Eigen::VectorXd& q_to, const TrackedCuboid& object, const Environment& environment) {
  if (!(step_rad > 0.0)) return false;
  const int n = static_cast<int>(std::ceil((q_to - q_from).norm() / step_rad));
  for (int i = 1; i <= n; ++i) {
    if (motion.collides(q_from + (static_cast<double>(i) / n) * (q_to - q_from), &object, environment)) return true;
  }
  return false;
}

}  // namespace

double way_to_candidate_rad(const GraspCandidate& candidate, const Eigen::VectorXd& q, double approach_m) {
  if (candidate.approach_dq_per_m.size() != candidate.q.size()) return (candidate.q - q).norm();
  const Eigen::VectorXd approach = approach_m * candidate.approach_dq_per_m;
  return (candidate.q - approach - q).norm() + approach.norm();
}

int nearest_good_candidate(const std::vector<GraspCandidate>& candidates, int best, const Eigen::VectorXd& q,
                           double window_m, double approach_m, int min_age) {
  const GraspCandidate& b = candidates[static_cast<std::size_t>(best)];
  const double limit_m = b.centre_distance_m + window_m;
  int chosen = best;
  double chosen_way = b.age >= min_age ? way_to_candidate_rad(b, q, approach_m) : std::numeric_limits<double>::infinity();
  for (int i = 0; i < static_cast<int>(candidates.size()); ++i) {
    const GraspCandidate& c = candidates[static_cast<std::size_t>(i)];
    if (!c.usable() || c.centre_distance_m > limit_m || c.age < min_age) continue;
    const double way = way_to_candidate_rad(c, q, approach_m);
    if (way < chosen_way) chosen = i, chosen_way = way;
  }
  return chosen;
}

void GraspController::choose_candidate(const GraspObserver& observer, double t_s) {
  const std::vector<GraspCandidate>& c = observer.candidates();
  const auto at = [&](int i) -> const GraspCandidate& { return c[static_cast<std::size_t>(i)]; };
  const auto usable = [&](int i) { return at(i).usable(); };
  // A followed candidate that was re-seeded is a new candidate: drop it at once.
  if (approach_.chosen && at(*approach_.chosen).age < approach_.chosen_age) approach_.chosen.reset();
  // The followed candidate survives short lapses (tracking noise flickers feasibility).
  if (approach_.chosen) {
    approach_.unusable_ticks = usable(*approach_.chosen) ? 0 : approach_.unusable_ticks + 1;
    if (approach_.unusable_ticks > config_.chosen_patience_ticks) approach_.chosen.reset();
  }
  const std::optional<int> best = observer.best();
  if (!best) return;
  const bool recently_given_up = t_s - approach_.given_up_s < config_.stall_s;
  // Hysteresis: a settled candidate takes over only when clearly nearer the centre, and never
  // during the final approach (the hand is at the object: a new target would sweep it across).
  const bool settled = at(*best).age >= config_.observer.alpha_ticks && phase_ != GraspPhase::PreGrasp;
  if (!approach_.chosen || (settled && usable(*approach_.chosen) &&
                   at(*best).centre_distance_m < at(*approach_.chosen).centre_distance_m - config_.switch_improvement_m) ||
      (!usable(*approach_.chosen) && approach_.unusable_ticks > config_.chosen_patience_ticks / 2)) {
    // Just after a give-up the nearest posture is mostly the given-up grasp again (re-seeded at
    // the arm, it settles next to it): then the nearest of the settled ones.
    const int min_age = recently_given_up ? static_cast<int>(std::ceil(config_.observer.alpha_ticks)) : 0;
    approach_.chosen = nearest_good_candidate(c, *best, q_cmd_, config_.posture_window_m, config_.pregrasp_distance_m,
                                              min_age);
    approach_.unusable_ticks = 0;
  } else if (phase_ != GraspPhase::PreGrasp && !recently_given_up && usable(*approach_.chosen)) {
    // About as good a grasp in a settled posture much nearer the arm (the arm was dragged away,
    // say): take it, rather than going round to the far posture.
    const double d = config_.pregrasp_distance_m;
    const int nearer = nearest_good_candidate(c, *best, q_cmd_, config_.posture_window_m, d);
    if (nearer != *approach_.chosen && at(nearer).age >= config_.observer.alpha_ticks &&
        way_to_candidate_rad(at(nearer), q_cmd_, d) <
            way_to_candidate_rad(at(*approach_.chosen), q_cmd_, d) - config_.switch_posture_rad) {
      approach_.chosen = nearer;
      approach_.unusable_ticks = 0;
    }
  }
  approach_.chosen_age = approach_.chosen ? at(*approach_.chosen).age : 0;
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
  // First the hand straight up from where it stalled (approach_.q_detour_start) until the TCP is
  // detour_clearance_m above the object's highest corner; then the stand-off pose raised as high,
  // and configurations on the vertical line down from there to the stand-off (each solved from the
  // one below): T then reaches the stand-off from straight above, over whatever blocked the direct line.
  Eigen::Isometry3d T = approach_.T_world_tcp_target;
  T.translation() -= config_.pregrasp_distance_m * approach_.T_world_tcp_target.linear().col(2);
  const Eigen::Matrix3d& R = object.T_world_box.linear();
  const double clear_z = object.T_world_box.translation().z() + 0.5 * (R.row(2).cwiseAbs().dot(object.size_m)) +
                         config_.detour_clearance_m;
  const double z_pre = T.translation().z();
  const double rise_m = std::max(0.0, clear_z - z_pre);
  const int n = std::max(1, config_.pregrasp_waypoints - 1);
  std::vector<Eigen::VectorXd> path(static_cast<std::size_t>(n) + 1);
  Eigen::VectorXd q = approach_.via.front();
  for (int i = n - 1; i >= 0; --i) {
    T.translation().z() = z_pre + rise_m * (n - i) / n;
    q = solve_tcp_pose(kin_, q, T, config_.ik).q;
    path[static_cast<std::size_t>(i) + 1] = q;
  }
  kin_.update(approach_.q_detour_start);
  Eigen::Isometry3d T_lift = kin_.tcp_pose();
  T_lift.translation().z() = std::max(T_lift.translation().z(), clear_z);
  path.front() = solve_tcp_pose(kin_, approach_.q_detour_start, T_lift, config_.ik).q;
  return path;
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

bool GraspController::carried_by_open_hand(const GraspInput& in, const Eigen::Isometry3d& T_world_tcp) {
  if (!in.object) {
    recent_in_hand_.clear();
    return false;
  }
  recent_in_hand_.push_back({in.t_s, T_world_tcp.inverse() * in.object->T_world_box.translation(), T_world_tcp.translation()});
  while (recent_in_hand_.front().t_s < in.t_s - config_.still_window_s) recent_in_hand_.pop_front();
  if (!(config_.carried_motion_m > 0.0)) return false;
  // A whole window of ticks (the deque keeps those within still_window_s of now)
  const InHand& now = recent_in_hand_.back();
  const InHand& first = recent_in_hand_.front();
  const double dt_s = 1.0 / config_.control_rate_hz;
  if (now.t_s - first.t_s < config_.still_window_s - 1.5 * dt_s) return false;
  if ((now.tcp_world - first.tcp_world).norm() < config_.carried_motion_m) return false;
  const bool steady = std::all_of(recent_in_hand_.begin(), recent_in_hand_.end(), [&](const InHand& h) {
    return (h.object_in_tcp - now.object_in_tcp).norm() < config_.retarget_m;
  });
  if (!steady) return false;
  // The TCP (between the fingertips) inside the box, grown by the grasp's position tolerance
  const Eigen::Vector3d tcp_in_box = in.object->T_world_box.inverse() * now.tcp_world;
  return (tcp_in_box.cwiseAbs().array() <= (0.5 * in.object->size_m).array() + config_.grasp_position_tolerance_m).all();
}

bool GraspController::object_was_still() const {
  if (recent_object_positions_.empty()) return false;
  const Eigen::Vector3d& last = recent_object_positions_.back().second;
  return std::all_of(recent_object_positions_.begin(), recent_object_positions_.end(),
                     [&](const auto& p) { return (p.second - last).norm() < config_.retarget_m; });
}

void GraspController::approach(const GraspInput& in, const GraspObserver& observer, double dt_s, GraspOutput& out) {
  const double t = in.t_s;
  gripper_cmd_m_ = config_.gripper_open_m;
  // Lost during the final approach while the object stood still: mostly the hand itself hides it
  // from the camera. The last few centimetres go on towards the held grasp, judged against the last
  // tracked box; verify then checks that the object came along.
  const bool blind = !in.object && phase_ == GraspPhase::PreGrasp && last_object_ &&
                     t - lost_since_s_ < config_.blind_final_approach_s && object_was_still();
  if (!in.object && !blind) {
    approach_.contact_since_s = -1.0;
    // Hold still until the tracker has the object again; if that takes long, the hand itself
    // may hide the object from the camera: back off slowly towards home.
    const double lost_s = t - lost_since_s_;
    if (lost_s > config_.lost_timeout_s) {
      // Lost this long: what was chosen is stale. Forget it (a retry, once per loss) and go home
      // at the arm's speed, where the hand hides nothing from the cameras, to wait until the tracker
      // has the object again (its re-detection may take seconds: a tipped-over can, a person's hand
      // beside it).
      if (lost_retried_s_ != lost_since_s_) {
        lost_retried_s_ = lost_since_s_;
        retry(GraspFailure::TrackingLost, t);
        if (phase_ == GraspPhase::Failed) return;
      }
      q_cmd_ = motion_.limited_step(q_cmd_, q_home_, dt_s);
    } else if (lost_s > config_.lost_backoff_s) {
      const Eigen::VectorXd q_next = motion_.limited_step(q_cmd_, q_home_, dt_s);
      q_cmd_ = config_.lost_backoff_speed_mps > 0.0 ? tcp_speed_limited(q_next, config_.lost_backoff_speed_mps, dt_s) : q_next;
    }
    return;
  }
  // The measured TCP (at the joint sensors' q), for the stuck-in-hand test and the close test below.
  kin_.update(in.q);
  const Eigen::Isometry3d T_world_tcp_measured = kin_.tcp_pose();
  // Stuck in the open hand and carried along by it (a push shoved the object between the fingers):
  // no candidate can be reached, each moves with the hand. Close on it where it is.
  if (carried_by_open_hand(in, T_world_tcp_measured)) {
    grip_.extent_m = in.object->size_m.minCoeff();
    gripper_cmd_m_ = config_.gripper_closed_m;
    grip_.stopped_since_s = -1.0;
    ++carried_closes_;
    enter(GraspPhase::Close, t);
    return;
  }
  // Follow the chosen one of the candidates the observer stepped towards `observed` this tick.
  const bool wait_at_standoff = waits_at_standoff(plan_, in);
  const TrackedCuboid& object = in.object ? *in.object : *last_object_;
  const TrackedCuboid& observed = observation_ ? *observation_ : object;
  choose_candidate(observer, t);
  if (!approach_.chosen) {
    if (approach_.no_grasp_since_s < 0.0) approach_.no_grasp_since_s = t;
    if (t - approach_.no_grasp_since_s > config_.no_grasp_timeout_s) {
      failure_ = GraspFailure::NoFeasibleGrasp;
      enter(GraspPhase::Failed, t);
    }
    return;
  }
  approach_.no_grasp_since_s = -1.0;
  const bool taken_up = approach_.chosen != approach_.last_chosen;
  if (taken_up) {
    approach_.blocked_approaches = 0;
    approach_.detour.clear();
    approach_.stall_gap_rad = std::numeric_limits<double>::infinity();
    approach_.stall_gap_m = std::numeric_limits<double>::infinity();
    approach_.stall_since_s = t;
    // T of the new candidate starts where the arm is (the paper: "a trajectory starting in the
    // current configuration q_t"): q0 -> q_t -> ... A T from q0 alone would first take an arm that
    // is far from home towards the line q0 -> q*, through postures that lift the hand high.
    approach_.anchor.clear();
    if ((q_cmd_ - q_home_).norm() > motion_.config().arrived_rad) approach_.anchor.push_back(q_cmd_);
  }
  approach_.last_chosen = approach_.chosen;
  const GraspCandidate& candidate = observer.candidates()[static_cast<std::size_t>(*approach_.chosen)];
  // The target follows the candidate; during pre-grasp it is held (a candidate still settling
  // in its null space would keep moving the end of T) unless the grasp pose itself moved.
  const bool target_moved =
      (candidate.T_world_tcp.translation() - approach_.T_world_tcp_target.translation()).norm() > config_.retarget_m ||
      Eigen::AngleAxisd(candidate.T_world_tcp.linear().transpose() * approach_.T_world_tcp_target.linear()).angle() >
          config_.retarget_rad;
  if (phase_ != GraspPhase::PreGrasp || target_moved || approach_.via.empty()) {
    approach_.q_star = candidate.q;
    approach_.T_world_tcp_target = candidate.T_world_tcp;
    approach_.via = pregrasp_path(candidate);
    if (!approach_.detour.empty()) approach_.detour = detour_above(observed);
  }
  approach_.q_pre = approach_.via.front();
  // T over the object from where the command is (a stall, or a way that collides).
  const auto start_detour = [&] {
    approach_.q_detour_start = q_cmd_;
    approach_.detour = detour_above(observed);
    ++approach_.detours;
  };
  // A candidate taken up while the hand is beside the object (after a push, a missed grasp) often
  // has the object in the straight way to its stand-off: then over the object at once, as a stall
  // would send it, instead of backstepping there until the stall is noticed.
  if (taken_up && approach_.detour.empty() &&
      way_collides(motion_, config_.way_check_step_rad, q_cmd_, approach_.q_pre, object, in.environment)) {
    start_detour();
  }

  // Move along T = q0 -> [anchor] -> [detour] -> q_pre -> (straight line of the TCP) -> q*, slower
  // after q_pre (pre-grasp).
  std::vector<Eigen::VectorXd> to_standoff = approach_.anchor;   // q0 -> [anchor] -> [detour] -> q_pre
  to_standoff.insert(to_standoff.end(), approach_.detour.begin(), approach_.detour.end());
  std::vector<Eigen::VectorXd> via = to_standoff;
  via.insert(via.end(), approach_.via.begin(), approach_.via.end());
  std::vector<Eigen::VectorXd> T = {q_home_};
  T.insert(T.end(), via.begin(), via.end());
  T.push_back(approach_.q_star);
  const PolylinePoint at = closest_on_polyline(T, q_cmd_);
  // Arc length of T up to q_pre: where the final segment starts.
  double s_pre = 0.0;
  for (std::size_t k = 0; k <= to_standoff.size(); ++k) s_pre += (T[k + 1] - T[k]).norm();
  const bool final_segment = at.s >= s_pre - motion_.config().tau_rad;
  const MotionStep m = wait_at_standoff
                           ? motion_.step(q_cmd_, approach_.q_pre, to_standoff, &object, in.environment, dt_s)   // T = q0 -> [anchor] -> [detour] -> q_pre
                           : motion_.step(q_cmd_, approach_.q_star, via, &object, in.environment, dt_s);
  approach_.path = std::move(T);
  // The final approach at the pre-grasp TCP speed (within the joint limits of the step).
  q_cmd_ = final_segment && !wait_at_standoff ? tcp_speed_limited(m.q_next, config_.pregrasp_speed_mps, dt_s) : m.q_next;
  out.backstep = m.backstep;
  out.blocking = m.blocking;
  // Stalled: backstepping at the same place, T blocked and q* not moving (the backstep limit
  // cycle). First send T over the object; stalled again, give the candidate up.
  // Nearer means both in joint space and for the TCP: a candidate drifting in its null space
  // brings q* nearer a command that does not move.
  const double gap_rad = (q_cmd_ - approach_.q_star).norm();
  kin_.update(q_cmd_);
  const double gap_m = (kin_.tcp_pose().translation() - approach_.T_world_tcp_target.translation()).norm();
  if (gap_rad < approach_.stall_gap_rad - config_.stall_progress_rad && gap_m < approach_.stall_gap_m - config_.stall_progress_m) {
    approach_.stall_gap_rad = gap_rad;
    approach_.stall_gap_m = gap_m;
    approach_.stall_since_s = t;
  } else if (m.backstep && t - approach_.stall_since_s > config_.stall_s) {
    if (approach_.detour.empty()) {
      start_detour();
    } else {
      give_up_candidate(out, t);
    }
    approach_.stall_gap_rad = gap_rad;
    approach_.stall_gap_m = gap_m;
    approach_.stall_since_s = t;
  }
  const GraspPhase now =
      final_segment && !m.backstep && !wait_at_standoff ? GraspPhase::PreGrasp : GraspPhase::Approach;
  // A final approach that keeps running into the object: that candidate cannot be executed.
  if (approach_.chosen && phase_ == GraspPhase::PreGrasp && now == GraspPhase::Approach && ++approach_.blocked_approaches >= config_.max_blocked_approaches) {
    give_up_candidate(out, t);
  }
  if (phase_ == GraspPhase::Failed) return;
  if (now != phase_) enter(now, t);

  // At the grasp configuration, with the measured TCP there too: close.
  const double tcp_error_m = (T_world_tcp_measured.translation() - approach_.T_world_tcp_target.translation()).norm();
  // A final approach the hand does not follow: a finger sits on the object's rim (the motion lets the
  // fingers 6 mm into the tracked box, the object itself does not), and the measured TCP gets no
  // nearer for stall_s. That candidate cannot be executed either.
  if (phase_ != GraspPhase::PreGrasp) {
    approach_.contact_since_s = -1.0;
  } else if (approach_.contact_since_s < 0.0 || tcp_error_m < approach_.contact_gap_m - config_.stall_progress_m) {
    approach_.contact_gap_m = tcp_error_m;
    approach_.contact_since_s = t;
  } else if (t - approach_.contact_since_s > config_.stall_s) {
    approach_.contact_since_s = -1.0;
    give_up_candidate(out, t);
    return;
  }
  const bool usable = candidate.usable();
  if (phase_ == GraspPhase::PreGrasp && usable && m.arrived && tcp_error_m < config_.grasp_position_tolerance_m) {
    grip_.extent_m = candidate.closing_extent_m;
    gripper_cmd_m_ = config_.gripper_closed_m;
    grip_.stopped_since_s = -1.0;
    enter(GraspPhase::Close, t);
  }
}

}  // namespace thorgrasp::grasp
