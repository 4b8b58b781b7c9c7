#include "grasp/grasp_controller.hpp"

#include <algorithm>

// Close, verify, lift and hold: the force-limited close judged by the width, the short verify lift,
// the lift, and the slip and drop checks while the object is held (docs/grasping.md, "Phases").
namespace thorgrasp::grasp {

void GraspController::close(const GraspInput& in) {
  const double t = in.t_s;
  // Close force-limited until the fingers stop, then judge the width.
  gripper_cmd_m_ = config_.gripper_closed_m;
  if (finger_speed_mps_ > config_.finger_stopped_mps || t - phase_start_s_ < config_.close_min_s) {
    grip_.stopped_since_s = -1.0;
    return;
  }
  if (grip_.stopped_since_s < 0.0) grip_.stopped_since_s = t;
  if (t - grip_.stopped_since_s < config_.close_settle_s) return;
  if (in.gripper_width_m < config_.min_grip_width_m ||
      in.gripper_width_m < grip_.extent_m - config_.grip_width_slack_m) {
    retry(GraspFailure::Missed, t);
    return;
  }
  grip_.width_m = in.gripper_width_m;
  kin_.update(q_cmd_);
  grip_.T_world_tcp = kin_.tcp_pose();
  kin_.update(in.q);
  grip_.tcp_z_m = kin_.tcp_pose().translation().z();
  grip_.object_z_m = last_object_ ? last_object_->T_world_box.translation().z() : 0.0;
  if (last_object_) {
    grip_.T_tcp_object_at_grasp = kin_.tcp_pose().inverse() * last_object_->T_world_box;
    grip_.held_size_m = last_object_->size_m;
  }
  // The kinematic map starts with the grasp: verify then judges the tracker's pose, registered
  // from the map's guess. A hand-over taker's map guides the tracker once the giver lets go.
  grip_.T_tcp_object = grip_.T_tcp_object_at_grasp;
  grip_.lift_height_m = 0.0;
  enter(plan_.take && !partner_signals(in).released ? GraspPhase::TakeOver : GraspPhase::Verify, t);
}

void GraspController::hold_object(const GraspInput& in, double dt_s) {
  const double t = in.t_s;
  gripper_cmd_m_ = config_.gripper_closed_m;
  // Slip: the fingers close further than at the grasp.
  if (in.gripper_width_m < grip_.width_m - config_.slip_width_m) {
    retry(GraspFailure::Dropped, t);
    return;
  }
  // Drop: the tracked object left the hand (compared with the kinematic map while lifted).
  if (phase_ != GraspPhase::Verify && in.object) {
    const std::optional<Eigen::Isometry3d> expected = kinematic_map(in.q);
    if (expected && (expected->translation() - in.object->T_world_box.translation()).norm() >
                        config_.drop_distance_m) {
      retry(GraspFailure::Dropped, t);
      return;
    }
  }
  if (phase_ == GraspPhase::Carry) {
    carry(in, dt_s);
    return;
  }
  if (phase_ == GraspPhase::Present) {
    present(in);
    return;
  }
  if (phase_ == GraspPhase::Hold) return;
  const double goal_m = raise_goal_m();
  if (phase_ != GraspPhase::Hold) {
    grip_.lift_height_m = std::min(goal_m, grip_.lift_height_m + config_.lift_speed_mps * dt_s);
    q_cmd_ = lift_target(grip_.lift_height_m);
  }
  kin_.update(in.q);
  const double tcp_rise_m = kin_.tcp_pose().translation().z() - grip_.tcp_z_m;
  if (grip_.lift_height_m < goal_m || tcp_rise_m < config_.lift_rise_fraction * goal_m) return;
  if (phase_ == GraspPhase::Verify) {
    // The object must have come along: the tracked pose rose with the hand. With the object lost
    // (the closed hand hides much of it), the fingers held their width through the lift (the slip
    // check above, every tick): something of the object's extent is between them.
    if (in.object) {
      const double object_rise_m = in.object->T_world_box.translation().z() - grip_.object_z_m;
      if (object_rise_m < config_.verify_follow_fraction * tcp_rise_m) {
        retry(GraspFailure::Missed, t);
        return;
      }
    } else if (!config_.verify_by_grip_when_lost) {
      retry(GraspFailure::Missed, t);
      return;
    }
    enter(GraspPhase::Lift, t);
  } else if (phase_ == GraspPhase::Lift) {
    if (!time_lifted_s_) time_lifted_s_ = t;
    after_lift(in.environment, t);
  }
}

double GraspController::raise_goal_m() const {
  return phase_ == GraspPhase::Verify ? config_.verify_lift_m : config_.lift_m;
}

Eigen::VectorXd GraspController::lift_target(double height_m) {
  Eigen::Isometry3d T = grip_.T_world_tcp;
  T.translation().z() += height_m;
  return solve_tcp_pose(kin_, q_cmd_, T, config_.ik).q;
}

}  // namespace thorgrasp::grasp
