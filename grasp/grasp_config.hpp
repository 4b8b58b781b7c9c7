#pragma once
// Every setting of the grasp: the observer's, the backstepping motion's, the pose IK's and the
// controller's phases, with their defaults and units (docs/grasping.md explains them). Eigen only,
// so that the experiment's description (app/scene.hpp) carries it without the algorithms.

#include <Eigen/Core>
#include <algorithm>
#include <cstdint>
#include <limits>

namespace thorgrasp::grasp {

/// What a robot link is to the margins: a finger, the rest of the hand (palm, TCP frame), or the arm.
enum class LinkKind { Arm, Hand, Finger };

/// Every setting of the observer (defaults used in the experiments; docs/grasping.md explains them).
struct ObserverConfig {
  int candidates = 10;                 ///< N
  double alpha_ticks = 40.0;           ///< threshold alpha of f_inc / f_dec (candidate age in ticks)
  double step_regularization = 0.05;   ///< W = w I: the ||dq||_W^2 term of each Gauss-Newton step
  double lambda_position = 1000.0;      ///< phi_pos: TCP to the cuboid centre (m)
  double lambda_alignment = 2000.0;     ///< phi_align: closing axis along one of the cuboid's axes
  double lambda_collision = 1.0e5;     ///< phi_coll: hinge (d - m)[d < m] (m)
  double lambda_limits = 1000.0;       ///< phi_limit: hinge beyond the joint limits (rad)
  double lambda_home = 0.02;           ///< phi_home: q - q_home (rad)
  double lambda_random = 10.0;         ///< phi_rand: end-effector axes along the candidate's random basis
  double margin_arm_m = 0.03;          ///< m of the arm links (link0..link7) against the object
  double margin_hand_m = 0.004;        ///< m of the hand (palm) against the object; the fingers are left out:
                                       ///< a TCP inside the cuboid with a closing extent that fits puts them beside it
  double margin_table_m = 0.01;        ///< m of every link against the table
  double margin_robot_m = 0.05;        ///< m between robots
  double margin_obstacle_m = 0.02;     ///< m of the arm links against an obstacle (another object on the table)
  double margin_obstacle_hand_m = 0.005;  ///< m of the hand and the fingers against an obstacle: the open fingers
                                          ///< pass a neighbour standing a few cm beside the object
  double limit_margin_rad = 0.05;      ///< phi_limit starts this far inside the limits
  double max_step_rad = 0.2;           ///< cap of one Gauss-Newton step per joint
  double min_damping = 1e-4;           ///< Levenberg-Marquardt damping mu added to W: its range
  double max_damping = 1e3;
  double damping_decrease = 0.5;       ///< mu times this after a step that lowered the objective
  double damping_increase = 4.0;       ///< mu times this after a rejected step
  double closing_axis_window_deg = 15.0;  ///< the closing direction counts as along a cuboid axis within this angle
  double ranking_tie_m = 1e-3;         ///< centre distances this close rank as a tie (the homing cost decides)
  /// The gripper's largest opening; NaN (the default): RobotModel::max_opening_m, from the URDF's finger joint limits.
  double max_opening_m = std::numeric_limits<double>::quiet_NaN();
  double opening_tolerance_m = 0.006;  ///< tracked extents this much above the opening still fit (measurement noise)
  double feasible_slack_m = 0.0;       ///< feasible: every distance clears the backstepping motion's margin by this
  int reseed_age_ticks = 240;          ///< an infeasible candidate this old is re-seeded...
  int reseed_infeasible_ticks = 30;    ///< ...once it has been infeasible this many ticks in a row (a lapse is kept)
  double min_approach_down = 0.0;      ///< random bases: approach axis . (-z_world) >= this (no approach from below)
  double grasp_height_fraction = 0.0;  ///< the grasp point: see grasp_point()
  Eigen::Vector3d approach_direction = Eigen::Vector3d::Zero();  ///< preferred approach axis (world, unit); zero: none
  double min_approach_alignment = 0.0; ///< with a preferred direction: approach axis . it >= this (random bases, feasibility)
  std::uint64_t seed = 1;

  /// The hinge's margin between a link of this kind and the target object (the fingers have none).
  double object_margin(LinkKind kind) const { return kind == LinkKind::Arm ? margin_arm_m : margin_hand_m; }
  /// The same against an obstacle.
  double obstacle_margin(LinkKind kind) const { return kind == LinkKind::Arm ? margin_obstacle_m : margin_obstacle_hand_m; }
  /// The largest of object_margin() and of obstacle_margin() over the link kinds.
  double largest_object_margin() const { return std::max(margin_arm_m, margin_hand_m); }
  double largest_obstacle_margin() const { return std::max(margin_obstacle_m, margin_obstacle_hand_m); }
};

/// Every setting of the backstepping motion.
struct BacksteppingConfig {
  double tau_rad = 0.05;            ///< step of T and of the collision look-ahead (joint-space norm)
  double speed_radps = 0.7;         ///< largest joint-space speed (norm of dq)
  double velocity_fraction = 0.5;   ///< per-joint cap: this share of each joint's velocity limit
  double margin_arm_m = 0.01;       ///< a step ending nearer than this (arm links to the object) collides
  double margin_hand_m = -0.002;    ///< hand (palm) to the object (negative: tolerated overlap with the tracked box)
  double margin_finger_m = -0.006;  ///< fingers to the object: the box of a round object is wider than the object
  double margin_table_m = -0.002;   ///< any link to the table
  double margin_robot_m = 0.02;     ///< between robots
  double margin_obstacle_m = 0.005; ///< arm links to an obstacle (another object on the table)
  double margin_obstacle_hand_m = 0.003;  ///< hand and fingers to an obstacle
  double arrived_rad = 0.01;        ///< |q_t - q*| below this: arrived

  /// The margin a step must keep between a link of this kind and the target object. The observer
  /// holds its candidates to the same margins, so that a feasible candidate is one the motion
  /// takes the arm to.
  double object_margin(LinkKind kind) const {
    return kind == LinkKind::Finger ? margin_finger_m : (kind == LinkKind::Hand ? margin_hand_m : margin_arm_m);
  }
  /// The same against an obstacle (the hand and the fingers alike).
  double obstacle_margin(LinkKind kind) const { return kind == LinkKind::Arm ? margin_obstacle_m : margin_obstacle_hand_m; }
  /// The largest of object_margin() and of obstacle_margin() over the link kinds.
  double largest_object_margin() const { return std::max({margin_arm_m, margin_hand_m, margin_finger_m}); }
  double largest_obstacle_margin() const { return std::max(margin_obstacle_m, margin_obstacle_hand_m); }
};

/// Every setting of the pose IK (solve_tcp_pose).
struct PoseIkConfig {
  int iterations = 8;                 ///< Gauss-Newton iterations per call
  double damping = 1e-3;              ///< Levenberg-Marquardt damping (added to J J^T)
  double orientation_weight_m = 0.2;  ///< metres of position error one radian of orientation error weighs
  double max_step_rad = 0.2;          ///< cap of one iteration per joint
  double tolerance_m = 1e-5;          ///< stop when the weighted error is below
};

/// Every setting of the grasp (defaults used in the experiments; docs/grasping.md explains them).
struct GraspConfig {
  ObserverConfig observer;
  BacksteppingConfig motion;
  PoseIkConfig ik;
  double control_rate_hz = 120.0;          ///< ticks of observer + controller per second
  double pregrasp_distance_m = 0.08;       ///< pre-grasp stand-off of the TCP back along the approach axis
  double pregrasp_speed_mps = 0.08;        ///< TCP speed limit for pre-grasp -> grasp
  int pregrasp_waypoints = 4;              ///< configurations on the TCP's straight line from the stand-off to the grasp
  int max_blocked_approaches = 2;          ///< final approaches ending in a backstep before the candidate is re-seeded
  int max_blocked_candidates = 6;          ///< candidates given up because the way to them collides; more: failure collision
  double stall_s = 2.0;                    ///< backstepping without getting nearer q* for this long: stalled
  double stall_progress_rad = 0.05;        ///< ... nearer meaning by at least this (joint-space norm)
  double stall_progress_m = 0.01;          ///< ... and the TCP nearer its target by at least this
  double detour_clearance_m = 0.1;         ///< stalled: T goes through the stand-off raised to this far above the object's top
  double way_check_step_rad = 0.05;        ///< a newly followed candidate whose straight way from the arm to its stand-off
                                           ///< collides (checked at this joint-space spacing) is approached over the
                                           ///< object at once, as after a stall; 0: not checked
  double retarget_m = 0.01;                ///< during pre-grasp the target is held unless the grasp pose moves farther
  double retarget_rad = 0.1;               ///< ... or turns more
  double grasp_position_tolerance_m = 0.01;   ///< TCP this near the candidate's TCP: close
  double switch_improvement_m = 0.02;      ///< another candidate must be this much nearer the centre to take over
  double posture_window_m = 0.005;         ///< candidates this much farther from the grasp point than the best count as about as good
  double switch_posture_rad = 1.0;         ///< an about as good candidate this much nearer the command in joint space takes over
  int chosen_patience_ticks = 30;          ///< the followed candidate may be unusable this long before it is dropped
  /// Width while approaching; NaN (the default): RobotModel::max_opening_m, the gripper fully open.
  double gripper_open_m = std::numeric_limits<double>::quiet_NaN();
  double gripper_closed_m = 0.0;           ///< commanded width when closing (the motor is force-limited)
  double close_min_s = 0.1;                ///< the fingers are given this long to start moving before "stopped" counts
  double close_settle_s = 0.3;             ///< fingers stopped this long: closed
  double finger_stopped_mps = 0.01;        ///< finger speed below this counts as stopped
  double min_grip_width_m = 0.008;         ///< closed narrower than this: nothing in the hand
  double grip_width_slack_m = 0.015;       ///< closed this much narrower than the tracked extent: missed it
  double verify_lift_m = 0.03;             ///< lifted this far to check that the object follows
  double verify_follow_fraction = 0.6;     ///< the tracked object must rise by this share of the hand's rise
  /// Verify ending with the object lost (the closed hand hides much of it from the camera): the
  /// fingers' width decides. They stayed where they closed on it through the verify lift (a slip
  /// narrows them: `slip_width_m`), so the object came along: lift. false: lost at the end = missed.
  bool verify_by_grip_when_lost = true;
  double lift_m = 0.12;                    ///< final lift above the grasp pose
  double lift_speed_mps = 0.08;            ///< TCP speed while lifting
  double lift_rise_fraction = 0.8;         ///< a verify or lift step is done once the measured TCP rose this share of it
  double slip_width_m = 0.01;              ///< fingers closing this much further after the grasp: slipped
  double drop_distance_m = 0.04;           ///< tracked object this far from the kinematic-map pose: dropped
  double disturbance_rad = 0.08;           ///< measured q this far from the command (any joint): the arm is being moved
  double lost_timeout_s = 4.0;             ///< lost this long while approaching: a retry (tracking_lost), the arm waits at home for the object
  double lost_backoff_s = 1.0;             ///< lost this long while approaching: back off towards home (the hand may be what hides the object)
  double lost_backoff_speed_mps = 0.08;    ///< TCP speed limit of that back-off; 0: the arm's own (joint speed limits)
  double lost_regain_s = 0.5;              ///< a loss ends once the object has been tracked this long in a row (shorter regains count as lost)
  double blind_final_approach_s = 1.0;     ///< lost during pre-grasp, the object still before: the final approach goes on this long; 0: freeze
  double still_window_s = 0.5;             ///< the object counts as still when it moved less than retarget_m over this long
  /// Approaching, the tracked object stayed put in the TCP frame (within retarget_m) over still_window_s
  /// while the TCP moved this far, the TCP inside its box: it is stuck in the open hand (a push shoved it
  /// between the fingers) and moves with it. Close on it there. 0: never.
  double carried_motion_m = 0.03;
  double no_grasp_timeout_s = 8.0;         ///< no feasible candidate this long: failure no_feasible_grasp
  double carry_speed_mps = 0.15;           ///< the object's speed while carried through the plan's poses
  double carry_turn_rate_rad_s = 1.0;      ///< the object's turn rate while carried
  double carry_tolerance_m = 0.01;         ///< a carry pose counts as reached within this distance
  double carry_turn_tolerance_rad = 0.05;  ///< a planned carry path must end this near the pose's orientation
  double symmetry_tolerance_m = 0.005;     ///< edges of the held cuboid this near in length are interchangeable at a carry pose
  double carry_settle_s = 1.0;             ///< ... or this long after the command got there (the arm cannot get nearer)
  int carry_replans = 2;                   ///< a carry plan that ends short of its pose is planned again this many times, carry_settle_s apart
  double carry_plan_s = 0.05;              ///< a carry segment's plan is taken up this long after the segment starts (the arm holds still)
  double present_settle_s = 0.5;           ///< hand-over: held still this long before the partner may take it
  double release_s = 0.8;                  ///< hand-over: the most time given to the opening fingers
  double release_gap_m = 0.01;             ///< ... they are open once each finger is this far off the held width
  int max_retries = 8;                     ///< more retries: failure (the last reason)
};

struct RobotModel;

/// `config` with its gripper widths left at NaN (the defaults) set from the robot's finger joint
/// limits (RobotModel::max_opening_m).
ObserverConfig with_gripper_of(const RobotModel& model, ObserverConfig config);
GraspConfig with_gripper_of(const RobotModel& model, GraspConfig config);

}  // namespace thorgrasp::grasp
