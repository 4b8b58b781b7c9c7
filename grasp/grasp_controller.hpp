#pragma once
// The reactive grasp of one robot: it follows the grasp observer's candidates with the
// backstepping motion and runs the gripper logic in phases approach -> pre-grasp -> close ->
// verify -> lift -> hold. A slip, a drop or a disturbance during close or lift sends it back to
// approach. Inputs are what a real robot has: joint angles, the gripper width, the tracked cuboid
// (nullopt while the tracker is lost) and its hand-over partner's messages.
//
// The observer is a stage of its own beside the controller; one control tick of a robot is
//   wanted = controller.sense(input)            // measurements; what to observe, if anything
//   if (wanted) observer.update(input.q, *wanted, input.environment)   // from the measured q_t
//   out = controller.act(input, observer)       // follow the candidates
//   if (out.given_up) observer.reseed(...)      // a candidate whose way collides starts anew
// (grasp_tick() below, and the episode's observe and control stages in app/).

#include <Eigen/Geometry>
#include <deque>
#include <future>
#include <optional>
#include <string>
#include <vector>

#include "grasp/backstepping.hpp"
#include "grasp/carry_plan.hpp"
#include "grasp/grasp_config.hpp"
#include "grasp/grasp_phase.hpp"
#include "grasp/ik.hpp"
#include "grasp/observer.hpp"

namespace thorgrasp::grasp {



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

/// The joint-space length of the way from q to the candidate: to its stand-off approach_m back
/// along the approach axis, then the final approach, both from the linearization at the candidate
/// (GraspCandidate::approach_dq_per_m). Where the arm is badly conditioned at the grasp the final
/// approach alone can take radians. A candidate without that linearization (never evaluated) counts
/// its joint-space distance alone.
double way_to_candidate_rad(const GraspCandidate& candidate, const Eigen::VectorXd& q, double approach_m);

/// The candidate to follow when the controller picks a new one: of the usable (feasible and
/// inside) candidates at least `min_age` ticks old and at most window_m farther from the grasp
/// point than `best`, the one with the shortest way from q (way_to_candidate_rad); `best` when
/// none is. Another arm posture of about the same grasp can be radians away, and T from home would
/// send the arm round through home to reach it.
int nearest_good_candidate(const std::vector<GraspCandidate>& candidates, int best, const Eigen::VectorXd& q,
                           double window_m, double approach_m, int min_age = 0);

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
  bool let_go() const { return phase_ == GraspPhase::Done || (phase_ == GraspPhase::Retreat && hand_over_.backed_off); }

  /// First half of a control tick of dt_s: reads the measurements (complies with a person moving
  /// the arm, times tracking loss and the fingers' speed) and says which cuboid the observer is to
  /// step its candidates towards this tick, from the measured q (a hand-over taker's is placed at
  /// the hand-over pose while the object comes): nullopt while the controller is not looking for a
  /// grasp or the object is lost.
  std::optional<TrackedCuboid> sense(const GraspInput& input, double dt_s);
  /// Second half: follows the observer's candidates (updated since sense()) through the phases.
  GraspOutput act(const GraspInput& input, const GraspObserver& observer, double dt_s);
  /// What it tells its hand-over partner now (after its last tick).
  HandOverMessage message() const;

  GraspPhase phase() const { return phase_; }
  GraspFailure failure() const { return failure_; }           ///< latched failure (Failed phase)
  GraspFailure last_retry_reason() const { return last_retry_reason_; }
  /// Approaching with the object lost for longer than `lost_timeout_s` at the last tick: the arm
  /// backs off towards home and waits for the tracker to find the object again. An episode that
  /// ends so failed `tracking_lost`.
  bool waiting_for_lost_object() const {
    return (phase_ == GraspPhase::Approach || phase_ == GraspPhase::PreGrasp) && lost_since_s_ >= 0.0 &&
           t_s_ - lost_since_s_ > config_.lost_timeout_s;
  }
  /// The failure as the episode stands now: the latched one, else `tracking_lost` while waiting
  /// for a lost object, else none.
  GraspFailure standing_failure() const {
    if (failure_ == GraspFailure::None && waiting_for_lost_object()) return GraspFailure::TrackingLost;
    return failure_;
  }
  int retries() const { return retries_; }
  int backsteps() const { return motion_.backsteps(); }
  int detours() const { return approach_.detours; }   ///< stalls and way checks that sent T over the object
  int carried_closes() const { return carried_closes_; }   ///< closes on an object stuck in the open hand (carried_motion_m)
  std::optional<double> time_lifted_s() const { return time_lifted_s_; }   ///< first time the lift completed
  const std::vector<double>& carry_plan_ms() const { return carry_.plan_ms; }   ///< wall time of each carry plan
  std::optional<int> chosen() const { return approach_.chosen; }       ///< the candidate being followed
  /// The joint-space path T (q0 -> via... -> q*) the backstepping controller followed on the last
  /// approach or pre-grasp tick (stale in the other phases).
  const std::vector<Eigen::VectorXd>& approach_path() const { return approach_.path; }
  const Kinematics& kinematics() const { return kin_; }
  const GraspConfig& config() const { return config_; }
  /// The kinematic map while the robot holds the object: T_world_tcp(q) * T_tcp_object (captured
  /// at the grasp); nullopt when not holding.
  std::optional<Eigen::Isometry3d> kinematic_map(const Eigen::VectorXd& q);

 private:
  void enter(GraspPhase phase, double t_s);
  void retry(GraspFailure reason, double t_s);
  // One function per phase, each in the file of its concern.
  void approach(const GraspInput& in, const GraspObserver& observer, double dt_s, GraspOutput& out);  // grasp_approach.cpp
  void close(const GraspInput& in);                                   // grasp_close.cpp
  void hold_object(const GraspInput& in, double dt_s);                // verify, lift, carry, present, hold
  void wait(const GraspInput& in);                                    // grasp_hand_over.cpp
  void take_over(const GraspInput& in);
  void present(const GraspInput& in);
  void release(const GraspInput& in);
  void retreat(const GraspInput& in, double dt_s);
  /// What the partners' messages say this tick.
  struct PartnerSignals {
    bool coming = false;      ///< taker: the giver lifts, carries or presents the object
    bool presenting = false;  ///< taker: the giver holds it still at the hand-over pose
    bool released = false;    ///< taker: the giver has let go and backed off
    bool holding = false;     ///< giver: the taker has closed on the object
  };
  static PartnerSignals partner_signals(const GraspInput& in);
  /// Approach: records the tracked object in the frame of the measured TCP `T_world_tcp`; whether
  /// it is stuck in the open hand (carried_motion_m).
  bool carried_by_open_hand(const GraspInput& in, const Eigen::Isometry3d& T_world_tcp);
  /// Hand-over taker while the giver still moves the object: only as far as the stand-off.
  static bool waits_at_standoff(const GraspPlan& plan, const GraspInput& in);
  void choose_candidate(const GraspObserver& observer, double t_s);
  void give_up_candidate(GraspOutput& out, double t_s);
  std::vector<Eigen::VectorXd> pregrasp_path(const GraspCandidate& candidate);
  std::vector<Eigen::VectorXd> detour_above(const TrackedCuboid& object);
  Eigen::VectorXd lift_target(double height_m);
  double raise_goal_m() const;   // the height above the grasp that verify or the lift raises the hand to
  /// The step from the command to q_next, shortened so that the TCP moves at most speed_mps * dt_s.
  Eigen::VectorXd tcp_speed_limited(const Eigen::VectorXd& q_next, double speed_mps, double dt_s);
  // The tracked object moved less than retarget_m over the last still_window_s it was seen.
  bool object_was_still() const;
  void carry(const GraspInput& in, double dt_s);
  void request_carry_plan(const Environment& environment, double t_s);
  void after_lift(const Environment& environment, double t_s);

  GraspConfig config_;
  BacksteppingController motion_;
  Kinematics kin_;
  GraspPlan plan_;
  Eigen::VectorXd q_home_, q_cmd_;
  double gripper_cmd_m_;
  GraspPhase phase_ = GraspPhase::Approach;
  double phase_start_s_ = 0.0;
  GraspFailure failure_ = GraspFailure::None;
  GraspFailure last_retry_reason_ = GraspFailure::None;
  int retries_ = 0;
  int carried_closes_ = 0;
  std::optional<double> time_lifted_s_;

  // What sense() measured this tick.
  bool started_ = false;
  bool sensed_ = false;                      // sense() ran and act() has not yet
  double t_s_ = 0.0;                         // time of the last tick
  std::optional<TrackedCuboid> last_object_;
  std::deque<std::pair<double, Eigen::Vector3d>> recent_object_positions_;  // (t, position) over still_window_s
  struct InHand {
    double t_s;
    Eigen::Vector3d object_in_tcp;   // the tracked box's centre in the measured TCP frame
    Eigen::Vector3d tcp_world;       // the measured TCP
  };
  std::deque<InHand> recent_in_hand_;   // approach and pre-grasp ticks with the object tracked, over still_window_s
  std::optional<TrackedCuboid> observation_;   // what sense() asked the observer to observe this tick
  double lost_since_s_ = -1.0;               // the loss under way began (-1: none); see sense()
  double tracked_since_s_ = -1.0;             // the object has been tracked in every tick since (-1: lost now)
  double lost_retried_s_ = -1.0;              // lost_since_s_ of the loss that was last retried for its length
  double last_width_m_ = 0.0;
  double finger_speed_mps_ = 0.0;

  /// Approach and pre-grasp (grasp/grasp_approach.cpp): the followed candidate, T, stalls and detours.
  struct ApproachState {
    std::optional<int> chosen;             // the candidate being followed
    int unusable_ticks = 0;
    int chosen_age = 0;
    std::optional<int> last_chosen;
    int blocked_approaches = 0;            // final approaches of the followed candidate that ended in a backstep
    // Stall detection: the nearest the command came to q* since stall_since_s; a stall turns on the detour.
    double stall_gap_rad = 0.0;
    double stall_gap_m = 0.0;   ///< the same for the TCP and its target
    double stall_since_s = 0.0;
    // Pre-grasp progress of the measured TCP (a hand held up by contact): its nearest since contact_since_s.
    double contact_gap_m = 0.0;
    double contact_since_s = -1.0;
    std::vector<Eigen::VectorXd> detour;   // T's extra configurations above the object, while stalled (else empty)
    Eigen::VectorXd q_detour_start;        // where the detour started: the hand rises from there first
    int detours = 0;
    int blocked_candidates = 0;            // candidates given up because the way to them collided
    double given_up_s = -1e9;              // when the last one was given up
    Eigen::VectorXd q_star, q_pre;
    std::vector<Eigen::VectorXd> anchor;   // where the arm was when it took up the followed candidate (empty: at home)
    std::vector<Eigen::VectorXd> via;                                     // the pre-grasp path of the target
    std::vector<Eigen::VectorXd> path;                                    // T of the last approach tick: q0 -> [anchor] -> via... -> q*
    Eigen::Isometry3d T_world_tcp_target = Eigen::Isometry3d::Identity();  // the grasp pose being approached
    double no_grasp_since_s = -1.0;
  } approach_;

  /// Close, verify and lift (grasp/grasp_close.cpp): the grasp as it closed, the kinematic map.
  struct GripState {
    double stopped_since_s = -1.0;         // fingers stopped since
    double extent_m = 0.0;                 // the candidate's closing extent
    double width_m = 0.0;                  // the width it closed at
    Eigen::Isometry3d T_world_tcp = Eigen::Isometry3d::Identity();   // the commanded TCP at the grasp
    double tcp_z_m = 0.0, object_z_m = 0.0;                          // measured TCP and tracked object heights then
    Eigen::Isometry3d T_tcp_object_at_grasp = Eigen::Isometry3d::Identity();
    std::optional<Eigen::Isometry3d> T_tcp_object;                   // the kinematic map while holding
    Eigen::Vector3d held_size_m = Eigen::Vector3d::Zero();           // the tracked cuboid's size at the grasp
    double lift_height_m = 0.0;
  } grip_;

  /// Carrying through the plan's poses (grasp/grasp_carry.cpp).
  struct CarryState {
    std::size_t index = 0;                 // the pose being carried to
    double arrived_s = -1.0;               // when the carry command reached the current pose
    CarryPath path;                        // the current segment's plan
    double s = 0.0;                        // the command's share of it
    std::future<CarryPath> next_plan;      // the next segment's plan while it is computed
    double plan_due_s = 0.0;               // when it is taken up
    int replans = 0;                       // plans of the current pose after the first
    std::vector<double> plan_ms;           // how long each plan took to compute
  } carry_;

  /// Hand-over giver after letting go (grasp/grasp_hand_over.cpp).
  struct HandOverState {
    Eigen::VectorXd q_backoff;             // the stand-off it backs off to before going home
    bool backed_off = false;
  } hand_over_;
};

}  // namespace thorgrasp::grasp
