#pragma once
// The reactive grasp of one robot: it follows the grasp observer's candidates with the
// backstepping motion and runs the gripper logic in phases approach -> pre-grasp -> close ->
// verify -> lift -> hold. A slip, a drop or a disturbance during close or lift sends it back to
// approach. Inputs are what a real robot has: joint angles, the gripper width, the tracked cuboid
// (nullopt while the tracker is lost) and its hand-over partner's messages.
//
// The observer is a stage of its own beside the controller; one control tick of a robot is
//   wanted = controller.sense(input)            // measurements; what to observe, if anything
//   if (wanted) observer.update(wanted->q_t, wanted->object, input.environment)
//   out = controller.act(input, observer)       // follow the candidates
//   if (out.given_up) observer.reseed(...)      // a candidate whose way collides starts anew
// (grasp_tick() below, and the episode's observe and control stages in app/).

#include <Eigen/Geometry>
#include <future>
#include <optional>
#include <string>
#include <vector>

#include "grasp/backstepping.hpp"
#include "grasp/carry_plan.hpp"
#include "grasp/ik.hpp"
#include "grasp/observer.hpp"

namespace thorgrasp::grasp {

enum class GraspPhase {
  Wait,       ///< hand-over taker: waiting for the partner to present the object
  Approach,
  PreGrasp,
  Close,
  TakeOver,   ///< hand-over taker: closed on the object, waiting for the partner to let go
  Verify,
  Lift,
  Carry,      ///< moving the held object through the task's poses
  Present,    ///< hand-over giver: holding still at the hand-over pose until the partner holds it
  Hold,
  Release,    ///< hand-over giver: opening the gripper
  Retreat,    ///< hand-over giver: backing off and going home
  Done,       ///< hand-over giver: home, task finished
  Failed
};
const char* phase_name(GraspPhase phase);

/// Why a grasp did not succeed (the summary's fixed set of reasons).
/// OffGoal is judged by the app (held at the end, but not where the task wanted it).
enum class GraspFailure { None, TrackingLost, NoFeasibleGrasp, Collision, Missed, Dropped, Disturbed, OffGoal, Timeout };
const char* failure_name(GraspFailure failure);

/// Every setting of the grasp (defaults used in the experiments; docs/grasping.md explains them).
struct GraspConfig {
  ObserverConfig observer;
  BacksteppingConfig motion;
  PoseIkConfig ik;
  double control_rate_hz = 120.0;          ///< ticks of observer + controller per second
  double pregrasp_distance_m = 0.08;       ///< pre-grasp stand-off of the TCP back along the approach axis
  double pregrasp_speed_mps = 0.08;        ///< TCP speed limit for pre-grasp -> grasp (and the lost back-off)
  int pregrasp_waypoints = 4;              ///< configurations on the TCP's straight line from the stand-off to the grasp
  int max_blocked_approaches = 2;          ///< final approaches ending in a backstep before the candidate is re-seeded
  int max_blocked_candidates = 6;          ///< candidates given up because the way to them collides; more: failure collision
  double stall_s = 2.0;                    ///< backstepping without getting nearer q* for this long: stalled
  double stall_progress_rad = 0.05;        ///< ... nearer meaning by at least this (joint-space norm)
  double detour_clearance_m = 0.1;         ///< stalled: T goes through the stand-off raised to this far above the object's top
  double retarget_m = 0.01;                ///< during pre-grasp the target is held unless the grasp pose moves farther
  double retarget_rad = 0.1;               ///< ... or turns more
  double grasp_position_tolerance_m = 0.01;   ///< TCP this near the candidate's TCP: close
  double switch_improvement_m = 0.02;      ///< another candidate must be this much nearer the centre to take over
  double posture_window_m = 0.005;         ///< candidates this much farther from the grasp point than the best count as about as good
  double switch_posture_rad = 1.0;         ///< an about as good candidate this much nearer the command in joint space takes over
  int chosen_patience_ticks = 30;          ///< the followed candidate may be unusable this long before it is dropped
  double gripper_open_m = 0.08;            ///< width while approaching
  double gripper_closed_m = 0.0;           ///< commanded width when closing (the motor is force-limited)
  double close_min_s = 0.1;                ///< the fingers are given this long to start moving before "stopped" counts
  double close_settle_s = 0.3;             ///< fingers stopped this long: closed
  double finger_stopped_mps = 0.01;        ///< finger speed below this counts as stopped
  double min_grip_width_m = 0.008;         ///< closed narrower than this: nothing in the hand
  double grip_width_slack_m = 0.015;       ///< closed this much narrower than the tracked extent: missed it
  double verify_lift_m = 0.03;             ///< lifted this far to check that the object follows
  double verify_follow_fraction = 0.6;     ///< the tracked object must rise by this share of the hand's rise
  double lift_m = 0.12;                    ///< final lift above the grasp pose
  double lift_speed_mps = 0.08;            ///< TCP speed while lifting
  double lift_rise_fraction = 0.8;         ///< a verify or lift step is done once the measured TCP rose this share of it
  double slip_width_m = 0.01;              ///< fingers closing this much further after the grasp: slipped
  double drop_distance_m = 0.04;           ///< tracked object this far from the kinematic-map pose: dropped
  double disturbance_rad = 0.08;           ///< measured q this far from the command (any joint): the arm is being moved
  double lost_timeout_s = 4.0;             ///< tracking lost this long: failure tracking_lost
  double lost_backoff_s = 1.0;             ///< lost this long while approaching: back off towards home (the hand may be what hides the object)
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

/// What the robot does with the object after the lift, and with whom (a hand-over).
struct GraspPlan {
  std::vector<Eigen::Isometry3d> carry_to;  ///< object poses (world) to carry it through after the lift
  bool give = false;  ///< at the last carry_to pose, present the object and let go once the partner holds it
  bool take = false;  ///< wait until a partner presents the object; grasp it from the partner's hand
};

/// What a controller tells its hand-over partner every control tick (what two robots would
/// exchange over the network); the partner reads the latest one.
struct HandOverMessage {
  GraspPhase phase = GraspPhase::Approach;
  /// Giver: the object pose (world) at which it will present the object (its last carry_to pose).
  /// While the giver still brings the object there, the taker computes its candidates for the
  /// tracked cuboid placed at this pose, so its arm goes straight to the stand-off of the grasp it
  /// will make instead of following the moving object.
  std::optional<Eigen::Isometry3d> present_pose;
  bool presenting = false;  ///< giver: held still at the hand-over pose for present_settle_s
  bool released = false;    ///< giver: opened its gripper and backed off, so the object may move
};

/// One tick's input.
struct GraspInput {
  double t_s = 0.0;
  Eigen::VectorXd q;                        ///< measured arm configuration
  double gripper_width_m = 0.0;             ///< measured opening
  std::optional<TrackedCuboid> object;      ///< the tracked cuboid, nullopt while lost
  Environment environment;                  ///< table and other robots
  std::optional<HandOverMessage> giver;     ///< hand-over taker: the giver's latest message
  std::optional<HandOverMessage> taker;     ///< hand-over giver: the taker's latest message
};

/// What the controller asks the observer to observe this tick.
struct Observation {
  Eigen::VectorXd q_t;    ///< the arm's configuration: new and re-seeded candidates start here
  TrackedCuboid object;   ///< the cuboid to grasp (a hand-over taker: placed at the hand-over pose while it comes)
};

/// A candidate the controller gave up because the way to it collides: the observer re-seeds it at q.
struct GiveUp {
  int candidate = 0;
  Eigen::VectorXd q;
};

/// One tick's output: what the motors are told, and what happened.
struct GraspOutput {
  Eigen::VectorXd q_target;
  double gripper_width_m = 0.08;
  GraspPhase phase = GraspPhase::Approach;
  bool backstep = false;
  std::string blocking;   ///< what a backstep avoided ("<link> - object|table|robot")
  std::optional<GiveUp> given_up;   ///< a candidate given up this tick
};

/// The candidate to follow when the controller picks a new one: of the usable (feasible and
/// inside) candidates at most window_m farther from the grasp point than `best`, the one nearest q
/// in joint space. Another arm posture of about the same grasp can be radians away, and T from
/// home would send the arm round through home to reach it.
int nearest_good_candidate(const std::vector<GraspCandidate>& candidates, int best, const Eigen::VectorXd& q,
                           double window_m);

class GraspController;
/// One control tick of a robot with its observer beside its controller (the sequence above).
GraspOutput grasp_tick(GraspController& controller, GraspObserver& observer, const GraspInput& input, double dt_s);

class GraspController {
 public:
  GraspController(const RobotModel& model, const Eigen::Isometry3d& T_world_base, const Eigen::VectorXd& q_home,
                  GraspConfig config = {});

  /// Sets what to do after the lift (carrying, hand-over). Call before the first step.
  void set_plan(GraspPlan plan);
  const GraspPlan& plan() const { return plan_; }
  /// Whether the gripper holds the object now (closed on it and not released).
  bool holding() const;
  /// Hand-over giver: let go and backed off to the stand-off (or home), so the object may move.
  bool let_go() const { return phase_ == GraspPhase::Done || (phase_ == GraspPhase::Retreat && backed_off_); }

  /// First half of a control tick of dt_s: reads the measurements (complies with a person moving
  /// the arm, times tracking loss and the fingers' speed) and says what the observer is to observe
  /// this tick: nullopt while the controller is not looking for a grasp or the object is lost.
  std::optional<Observation> sense(const GraspInput& input, double dt_s);
  /// Second half: follows the observer's candidates (updated since sense()) through the phases.
  GraspOutput act(const GraspInput& input, const GraspObserver& observer, double dt_s);
  /// What it tells its hand-over partner now (after its last tick).
  HandOverMessage message() const;

  GraspPhase phase() const { return phase_; }
  GraspFailure failure() const { return failure_; }           ///< latched failure (Failed phase)
  GraspFailure last_retry_reason() const { return last_retry_reason_; }
  int retries() const { return retries_; }
  int backsteps() const { return motion_.backsteps(); }
  int detours() const { return detours_; }   ///< stalls that sent T over the object
  std::optional<double> time_lifted_s() const { return time_lifted_s_; }   ///< first time the lift completed
  const std::vector<double>& carry_plan_ms() const { return carry_plan_ms_; }   ///< wall time of each carry plan
  std::optional<int> chosen() const { return chosen_; }       ///< the candidate being followed
  const Kinematics& kinematics() const { return kin_; }
  const GraspConfig& config() const { return config_; }
  /// The kinematic map while the robot holds the object: T_world_tcp(q) * T_tcp_object (captured
  /// at the grasp); nullopt when not holding.
  std::optional<Eigen::Isometry3d> kinematic_map(const Eigen::VectorXd& q);

 private:
  void enter(GraspPhase phase, double t_s);
  void retry(GraspFailure reason, double t_s);
  void choose_candidate(const GraspObserver& observer, double t_s);
  std::vector<Eigen::VectorXd> pregrasp_path(const GraspCandidate& candidate);
  std::vector<Eigen::VectorXd> detour_above(const TrackedCuboid& object);
  Eigen::VectorXd lift_target(double height_m);
  /// The step from the command to q_next, shortened so that the TCP moves at most speed_mps * dt_s.
  Eigen::VectorXd tcp_speed_limited(const Eigen::VectorXd& q_next, double speed_mps, double dt_s);
  void carry(const GraspInput& in, double dt_s);
  void request_carry_plan(const Environment& environment, double t_s);
  void after_lift(const Environment& environment, double t_s);

  GraspConfig config_;
  BacksteppingController motion_;
  Kinematics kin_;
  Eigen::VectorXd q_home_, q_cmd_;
  double gripper_cmd_m_;
  GraspPhase phase_ = GraspPhase::Approach;
  GraspFailure failure_ = GraspFailure::None;
  GraspFailure last_retry_reason_ = GraspFailure::None;
  std::optional<int> chosen_;
  int unusable_ticks_ = 0;
  int chosen_age_ = 0;
  std::optional<int> last_chosen_;
  int blocked_approaches_ = 0;   // final approaches of the followed candidate that ended in a backstep
  // Stall detection: the nearest the command came to q* since stall_since_s_; a stall turns on the detour.
  double stall_gap_rad_ = 0.0;
  double stall_since_s_ = 0.0;
  std::vector<Eigen::VectorXd> detour_;   // T's extra configurations above the object, while stalled (else empty)
  Eigen::VectorXd q_detour_start_;        // where the detour started: the hand rises from there first
  int detours_ = 0;
  int blocked_candidates_ = 0;   // candidates given up because the way to them collided
  double given_up_s_ = -1e9;     // when the last one was given up
  void give_up_candidate(GraspOutput& out, double t_s);
  Eigen::VectorXd q_star_, q_pre_;
  std::vector<Eigen::VectorXd> via_;                                     // the pre-grasp path of the target
  Eigen::Isometry3d T_world_tcp_target_ = Eigen::Isometry3d::Identity();  // the grasp pose being approached
  std::optional<TrackedCuboid> last_object_;
  std::optional<Observation> observation_;   // what sense() asked the observer to observe this tick
  double finger_speed_mps_ = 0.0;            // measured by sense()
  double t_s_ = 0.0;                         // time of the last tick
  bool sensed_ = false;                      // sense() ran and act() has not yet
  double phase_start_s_ = 0.0;
  double lost_since_s_ = -1.0;
  double no_grasp_since_s_ = -1.0;
  double last_width_m_ = 0.0;
  double stopped_since_s_ = -1.0;
  double grasp_width_m_ = 0.0;
  double extent_m_ = 0.0;
  Eigen::Isometry3d T_world_tcp_grasp_ = Eigen::Isometry3d::Identity();
  double tcp_z_grasp_m_ = 0.0, object_z_grasp_m_ = 0.0;
  Eigen::Isometry3d T_tcp_grasp_object_ = Eigen::Isometry3d::Identity();
  std::optional<Eigen::Isometry3d> T_tcp_object_;
  Eigen::Vector3d held_size_m_ = Eigen::Vector3d::Zero();   // the tracked cuboid's size at the grasp
  bool started_ = false;
  GraspPlan plan_;
  std::size_t carry_index_ = 0;
  double carry_arrived_s_ = -1.0;   // when the carry command reached the current pose
  bool backed_off_ = false;  // hand-over giver: at the stand-off after letting go
  CarryPath carry_;        // the current carry segment's plan
  double carry_s_ = 0.0;   // the command's share of it
  std::future<CarryPath> carry_plan_;   // the next segment's plan while it is computed
  double carry_plan_due_s_ = 0.0;       // when it is taken up
  int carry_replans_ = 0;               // plans of the current pose after the first
  std::vector<double> carry_plan_ms_;   // how long each plan took to compute
  double lift_height_m_ = 0.0;
  int retries_ = 0;
  std::optional<double> time_lifted_s_;
};

}  // namespace thorgrasp::grasp
