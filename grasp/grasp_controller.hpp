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
