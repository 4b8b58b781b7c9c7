// The grasp controller with its observer beside it: the candidate choice, the final approach at the
// pre-grasp speed, a hand-over taker waiting at the stand-off of the grasp at the hand-over pose.
#include "grasp/grasp_controller.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <optional>
#include <random>
#include <vector>

#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using namespace test_support;

TEST(GraspChoice, ANewChoiceIsTheNearestPostureOfAboutTheBestGrasp) {
  // Hand-made candidates in a 2-joint space; the command is at the origin.
  const auto candidate = [](double centre_m, double q0, bool feasible = true, bool inside = true) {
    GraspCandidate c;
    c.q = Eigen::Vector2d(q0, 0.0);
    c.centre_distance_m = centre_m, c.feasible = feasible, c.inside = inside;
    return c;
  };
  const Eigen::VectorXd q = Eigen::Vector2d::Zero();
  std::vector<GraspCandidate> c = {candidate(0.001, 3.0),           // the best, the far posture
                                   candidate(0.015, 0.5),           // within the 2 cm window, nearer
                                   candidate(0.025, 0.1),           // nearest, but 2.4 cm worse
                                   candidate(0.002, 0.05, false),   // nearest, infeasible
                                   candidate(0.002, 0.05, true, false)};   // nearest, TCP outside
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.02, 0.08), 1);
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.03, 0.08), 2);
  // No window: the best, even where a posture of the same quality is nearer.
  c[1].centre_distance_m = 0.0015;
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.0, 0.08), 0);
  // The best itself when it is the nearest.
  c[0].q = Eigen::Vector2d(0.01, 0.0);
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.03, 0.08), 0);
}

TEST(GraspChoice, TheWayToACandidateCountsItsFinalApproach) {
  // Two grasps as good: one 1 rad from the command whose final approach is well conditioned
  // (2 rad/m), one 0.6 rad away where 8 cm of approach take 20 rad/m x 0.08 m = 1.6 rad.
  const auto candidate = [](double q0, double rad_per_m) {
    GraspCandidate c;
    c.q = Eigen::Vector2d(q0, 0.0);
    c.approach_dq_per_m = Eigen::Vector2d(0.0, rad_per_m);   // the approach turns the other joint
    c.centre_distance_m = 0.001, c.feasible = true, c.inside = true;
    return c;
  };
  const Eigen::VectorXd q = Eigen::Vector2d::Zero();
  const std::vector<GraspCandidate> c = {candidate(0.6, 20.0), candidate(1.0, 2.0)};
  // To the stand-off (q0, -0.08 r): hypot(q0, 0.08 r), then 0.08 r back.
  EXPECT_NEAR(way_to_candidate_rad(c[0], q, 0.08), std::hypot(0.6, 1.6) + 1.6, 1e-12);
  EXPECT_NEAR(way_to_candidate_rad(c[1], q, 0.08), std::hypot(1.0, 0.16) + 0.16, 1e-12);
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.005, 0.08), 1);
  // Without a final approach the nearer posture is the shorter way.
  EXPECT_EQ(nearest_good_candidate(c, 1, q, 0.005, 0.0), 0);
}

TEST(GraspChoice, AMinimumAgeLeavesOutTheYoungCandidates) {
  // Just after a give-up the re-seeded candidate next to the arm is young: the nearest of the
  // settled ones is chosen, and the best when none is settled.
  const auto candidate = [](double q0, int age) {
    GraspCandidate c;
    c.q = Eigen::Vector2d(q0, 0.0);
    c.age = age, c.centre_distance_m = 0.001, c.feasible = true, c.inside = true;
    return c;
  };
  const Eigen::VectorXd q = Eigen::Vector2d::Zero();
  std::vector<GraspCandidate> c = {candidate(3.0, 300), candidate(0.1, 5), candidate(1.0, 300)};
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.005, 0.08), 1);
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.005, 0.08, 40), 2);
  c[2].age = 10;
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.005, 0.08, 40), 0);
  c[0].age = 10;   // the best is the fallback even when it is young itself
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.005, 0.08, 40), 0);
}


// The Panda at home with its controller and the observer beside it, at their default settings.
struct Rig {
  explicit Rig(const GraspConfig& config = {}) : controller(model, Eigen::Isometry3d::Identity(), home(), config) {}
  RobotModel model = load_urdf(kPandaUrdf);
  GraspController controller;
  GraspObserver observer{model, Eigen::Isometry3d::Identity(), home(), controller.config().observer,
                         controller.config().motion};
};

// Ticks of a controller and its observer whose arm follows its command exactly, the gripper open,
// until `each` returns false or `ticks` have passed; `each` sees every tick's output.
template <typename Each>
void run_controller(GraspController& controller, GraspObserver& observer, const GraspInput& input_template, int ticks,
                    Each each) {
  const double dt = 1.0 / controller.config().control_rate_hz;
  GraspInput in = input_template;
  in.q = home();
  in.gripper_width_m = 0.08;
  for (int tick = 0; tick < ticks; ++tick) {
    in.t_s = tick * dt;
    const GraspOutput out = grasp_tick(controller, observer, in, dt);
    if (!each(out)) return;
    in.q = out.q_target;
  }
}

TEST(GraspController, TheFinalApproachMovesTheTcpAtThePreGraspSpeed) {
  // Approach a standing box: in pre-grasp the TCP never moves faster than pregrasp_speed_mps,
  // while before it the arm, at its joint speed, moves the TCP faster than that.
  Rig rig;
  const RobotModel& model = rig.model;
  GraspController& controller = rig.controller;
  GraspObserver& observer = rig.observer;
  GraspInput input;
  input.object = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  input.environment = table_environment();
  Kinematics kin(model);
  kin.update(home());
  Eigen::Vector3d p_last = kin.tcp_pose().translation();
  const double dt = 1.0 / controller.config().control_rate_hz;
  double approach_max_mps = 0.0, pregrasp_max_mps = 0.0;
  int pregrasp_ticks = 0;
  bool closed = false;
  run_controller(controller, observer, input, 2000, [&](const GraspOutput& out) {
    kin.update(out.q_target);
    const double v = (kin.tcp_pose().translation() - p_last).norm() / dt;
    p_last = kin.tcp_pose().translation();
    if (out.phase == GraspPhase::Approach) approach_max_mps = std::max(approach_max_mps, v);
    if (out.phase == GraspPhase::PreGrasp) pregrasp_max_mps = std::max(pregrasp_max_mps, v), ++pregrasp_ticks;
    closed = out.phase == GraspPhase::Close;
    return !closed;
  });
  ASSERT_TRUE(closed);
  // The 8 cm stand-off at 8 cm/s: about a second of pre-grasp.
  EXPECT_GE(pregrasp_ticks, static_cast<int>(0.9 * controller.config().control_rate_hz));
  // The step is scaled by the TCP's displacement, which is linear in it up to second order.
  EXPECT_LE(pregrasp_max_mps, 1.001 * controller.config().pregrasp_speed_mps);
  EXPECT_GT(approach_max_mps, 1.5 * controller.config().pregrasp_speed_mps);
}

TEST(GraspController, ANewCandidateTakenUpAwayFromHomeIsApproachedFromWhereTheArmIs) {
  // The arm follows a grasp of a standing box and is halfway there when that candidate is
  // re-seeded (as when the controller gives one up): the next one's T runs q0 -> the arm's
  // command at that tick -> ... -> q*, and the arm heads from there for the new stand-off,
  // without first going back towards the line from home.
  Rig rig;
  GraspInput box_on_table;
  box_on_table.environment = table_environment();
  box_on_table.object = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  const double dt = 1.0 / rig.controller.config().control_rate_hz;
  std::optional<int> first, second;   // the first choice; the one taken up after it was re-seeded
  bool reseeded = false;
  Eigen::VectorXd q_switch, q_pre, q_last;
  double travelled_rad = 0.0;
  bool reached_standoff = false;
  run_controller(rig.controller, rig.observer, box_on_table, 2000, [&](const GraspOutput& out) {
    if (reseeded) travelled_rad += (out.q_target - q_last).norm();
    q_last = out.q_target;
    if (!first) {
      first = rig.controller.chosen();
      return true;
    }
    if (!reseeded) {
      // Halfway through the approach to the first choice: drop it.
      const GraspCandidate& c = rig.observer.candidates()[static_cast<std::size_t>(*first)];
      if ((out.q_target - home()).norm() > 0.5 * (c.q - home()).norm()) {
        rig.observer.reseed(*first, out.q_target);
        q_switch = out.q_target;
        reseeded = true;
      }
      return true;
    }
    if (!second) {
      if (!rig.controller.chosen()) return true;
      second = rig.controller.chosen();
      const std::vector<Eigen::VectorXd>& T = rig.controller.approach_path();
      EXPECT_GE(T.size(), 3U);
      EXPECT_LT((T.front() - home()).norm(), 1e-12);
      // The command the new choice was made at, one tick after the re-seed: within a tick's step.
      EXPECT_LT((T[1] - q_switch).norm(), rig.controller.config().motion.speed_radps * dt + 1e-9);
      q_pre = T[T.size() - 1 - static_cast<std::size_t>(rig.controller.config().pregrasp_waypoints)];
      return true;
    }
    if (out.phase == GraspPhase::PreGrasp) {
      reached_standoff = true;
      return false;
    }
    return true;
  });
  ASSERT_TRUE(second.has_value());
  ASSERT_TRUE(reached_standoff);
  // The way from the switch to the stand-off is about the straight joint-space line to the
  // stand-off of that tick (the candidate settles on the way); via home's line it is longer.
  EXPECT_LT(travelled_rad, 1.15 * (q_pre - q_switch).norm() + rig.controller.config().motion.tau_rad);
}

// A settled observer on a standing box and a controller whose arm starts with the hand low beside
// the box's +y side (as after a push carried the box past the hand): the first candidate taken up
// approaches from its -y side, so the straight joint-space way to its stand-off runs through the
// box. What the controller does with it, with the way check at `way_check_step_rad`.
struct FarSideStart {
  int detours_at_take_up = -1;         // the controller's detours on the tick the first candidate is taken up
  std::vector<Eigen::VectorXd> path;   // T on that tick
  Eigen::VectorXd q_start;
  int ticks_to_pregrasp = -1;
  int backsteps = 0;
};
FarSideStart start_beside_the_far_side(double way_check_step_rad) {
  const RobotModel model = load_urdf(kPandaUrdf);
  GraspConfig config;
  config.way_check_step_rad = way_check_step_rad;
  GraspController controller(model, Eigen::Isometry3d::Identity(), home(), config);
  const TrackedCuboid box = standing_box(0.5, 0.05, 0.0, {0.05, 0.05, 0.15});
  GraspObserver observer = settled_observer(model, box, controller.config().observer);
  Kinematics kin(model);
  kin.update(home());
  Eigen::Isometry3d T_start = kin.tcp_pose();          // pointing down, as at home
  T_start.translation() = Eigen::Vector3d(0.50, 0.15, 0.07);
  FarSideStart run;
  run.q_start = solve_tcp_pose(kin, home(), T_start, controller.config().ik).q;
  GraspInput in;
  in.object = box;
  in.environment = table_environment();
  in.q = run.q_start;
  in.gripper_width_m = 0.08;
  const double dt = 1.0 / controller.config().control_rate_hz;
  for (int tick = 0; tick < 1800; ++tick) {
    in.t_s = tick * dt;
    const GraspOutput out = grasp_tick(controller, observer, in, dt);
    if (run.detours_at_take_up < 0 && controller.chosen()) {
      run.detours_at_take_up = controller.detours();
      run.path = controller.approach_path();
    }
    run.backsteps += out.backstep ? 1 : 0;
    if (out.phase == GraspPhase::PreGrasp) {
      run.ticks_to_pregrasp = tick;
      break;
    }
    in.q = out.q_target;
  }
  return run;
}

TEST(GraspController, ACandidateWhoseWayRunsThroughTheObjectIsApproachedOverItAtOnce) {
  const FarSideStart unchecked = start_beside_the_far_side(0.0);
  const FarSideStart checked = start_beside_the_far_side(GraspConfig{}.way_check_step_rad);

  // Without the check, T = q0 -> the arm -> q_pre -> ... -> q*: the straight way from the arm to
  // the stand-off collides (checked here with the motion's own margins, every 0.01 rad).
  ASSERT_EQ(unchecked.detours_at_take_up, 0);
  ASSERT_GE(unchecked.path.size(), 3U);
  const RobotModel model = load_urdf(kPandaUrdf);
  BacksteppingController motion(model, Eigen::Isometry3d::Identity(), home(), GraspConfig{}.motion);
  const TrackedCuboid box = standing_box(0.5, 0.05, 0.0, {0.05, 0.05, 0.15});
  const Eigen::VectorXd& q_pre = unchecked.path[2];
  bool collides = false;
  const int n = static_cast<int>(std::ceil((q_pre - unchecked.q_start).norm() / 0.01));
  for (int i = 1; i <= n && !collides; ++i) {
    collides = motion.collides(unchecked.q_start + (static_cast<double>(i) / n) * (q_pre - unchecked.q_start), &box,
                               table_environment());
  }
  ASSERT_TRUE(collides) << "the scenario must put the box in the way";

  // With it, the detour is in T from the take-up on: its first point lifts the hand straight up
  // to the detour's clearance above the box's top.
  EXPECT_EQ(checked.detours_at_take_up, 1);
  ASSERT_GE(checked.path.size(), 4U);
  Kinematics kin(model);
  kin.update(checked.path[2]);  // q0, the arm, the lifted hand, ...
  const double clear_z = box.size_m.z() + GraspConfig{}.detour_clearance_m;
  EXPECT_GT(kin.tcp_pose().translation().z(), clear_z - 0.01);
  kin.update(checked.q_start);
  const Eigen::Vector3d p_start = kin.tcp_pose().translation();
  kin.update(checked.path[2]);
  EXPECT_LT((kin.tcp_pose().translation() - p_start).head<2>().norm(), 0.02) << "straight up";

  // Both reach the stand-off; the checked one without waiting for a stall (stall_s of backsteps).
  ASSERT_GE(unchecked.ticks_to_pregrasp, 0);
  ASSERT_GE(checked.ticks_to_pregrasp, 0);
  std::printf("ticks to pre-grasp: %d checked (%d backsteps), %d unchecked (%d backsteps)\n", checked.ticks_to_pregrasp,
              checked.backsteps, unchecked.ticks_to_pregrasp, unchecked.backsteps);
  EXPECT_LT(checked.ticks_to_pregrasp, unchecked.ticks_to_pregrasp);
}

// Approach a standing box; halfway through the final approach (0.5 s of pre-grasp) the tracker loses
// it, after the box was moved by `moved_m` along x over the 0.25 s before. Whether the fingers close
// while it is lost, and how far the TCP moved and ended from the box centre while lost.
struct BlindApproach {
  bool closed = false;
  double lost_s = 0.0;           // lost this long when it closed (or when the run stopped)
  double moved_while_lost_m = 0.0;
  double tcp_to_centre_m = 0.0;  // at the end
};
BlindApproach lose_it_during_the_final_approach(const GraspConfig& config, double moved_m) {
  const RobotModel model = load_urdf(kPandaUrdf);
  GraspController controller(model, Eigen::Isometry3d::Identity(), home(), config);
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), controller.config().observer,
                         controller.config().motion);
  Kinematics kin(model);
  const double dt = 1.0 / controller.config().control_rate_hz;
  const int half = static_cast<int>(0.5 * controller.config().control_rate_hz);
  GraspInput in;
  in.object = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  const TrackedCuboid box = *in.object;
  in.environment = table_environment();
  in.q = home();
  in.gripper_width_m = 0.08;
  BlindApproach run;
  int pregrasp_ticks = 0, lost_at = -1;
  Eigen::Vector3d p_lost = Eigen::Vector3d::Zero();
  for (int tick = 0; tick < 4000; ++tick) {
    in.t_s = tick * dt;
    if (lost_at < 0 && controller.phase() == GraspPhase::PreGrasp) ++pregrasp_ticks;
    if (lost_at < 0 && pregrasp_ticks > half - half / 2) {
      in.object->T_world_box.translation().x() += moved_m / (half / 2);
    }
    if (lost_at < 0 && pregrasp_ticks == half) {
      lost_at = tick;
      in.object.reset();
      kin.update(in.q);
      p_lost = kin.tcp_pose().translation();
    }
    const GraspOutput out = grasp_tick(controller, observer, in, dt);
    in.q = out.q_target;
    if (lost_at < 0) continue;
    run.lost_s = (tick - lost_at) * dt;
    kin.update(in.q);
    run.moved_while_lost_m = (kin.tcp_pose().translation() - p_lost).norm();
    run.tcp_to_centre_m = (kin.tcp_pose().translation() - box.T_world_box.translation()).norm();
    run.closed = out.phase == GraspPhase::Close;
    if (run.closed || run.lost_s + 1.5 * dt > controller.config().lost_backoff_s) break;  // before any backing off
  }
  EXPECT_GE(lost_at, 0) << "never half way through a final approach";
  return run;
}

TEST(GraspController, AnObjectLostBehindTheHandDuringTheFinalApproachIsGraspedWhereItStood) {
  const GraspConfig config;
  // The box stood still: the last 4 cm go on, and the fingers close at the box within the blind time.
  const BlindApproach blind = lose_it_during_the_final_approach(config, 0.0);
  EXPECT_TRUE(blind.closed);
  EXPECT_LT(blind.lost_s, config.blind_final_approach_s);
  EXPECT_GT(blind.moved_while_lost_m, 0.02);
  EXPECT_LT(blind.tcp_to_centre_m, config.grasp_position_tolerance_m);
  // Without the blind approach the arm stands still until it backs off.
  GraspConfig freeze = config;
  freeze.blind_final_approach_s = 0.0;
  const BlindApproach frozen = lose_it_during_the_final_approach(freeze, 0.0);
  EXPECT_FALSE(frozen.closed);
  EXPECT_LT(frozen.moved_while_lost_m, 1e-9);
  // A box that was moving (2 cm in the quarter second before the loss) is not grasped blind.
  const BlindApproach moving = lose_it_during_the_final_approach(config, 0.02);
  EXPECT_FALSE(moving.closed);
  EXPECT_LT(moving.moved_while_lost_m, 1e-9);
}

// The box is lost on the way to it for longer than lost_timeout_s (tipped over out of the
// tracker's sight, say), and found again 3 s later, moved. The controller does not give the grasp
// up: at the timeout it forgets its candidate (a retry, reason tracking_lost), backs off towards
// home while it waits, and once the box is tracked again it approaches and closes on it.
TEST(GraspController, AnObjectLostLongerThanTheTimeoutIsWaitedForAndGraspedWhenFoundAgain) {
  Rig rig;
  GraspController& controller = rig.controller;
  const GraspConfig& config = controller.config();
  const double dt = 1.0 / config.control_rate_hz;
  GraspInput in;
  in.environment = table_environment();
  in.q = home();
  in.gripper_width_m = 0.08;
  const TrackedCuboid before = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  const TrackedCuboid after = standing_box(0.45, -0.12, -0.4, {0.05, 0.05, 0.15});
  const double lost_from_s = 2.0, found_at_s = lost_from_s + config.lost_timeout_s + 3.0;
  double home_distance_at_timeout = -1.0, home_distance_when_found = -1.0;
  bool waited = false, closed = false;
  for (int tick = 0; tick < static_cast<int>((found_at_s + 8.0) / dt) && !closed; ++tick) {
    in.t_s = tick * dt;
    in.object = in.t_s < lost_from_s ? std::optional<TrackedCuboid>(before)
                : in.t_s < found_at_s ? std::nullopt : std::optional<TrackedCuboid>(after);
    const GraspOutput out = grasp_tick(controller, rig.observer, in, dt);
    ASSERT_NE(out.phase, GraspPhase::Failed) << "at " << in.t_s << " s";
    in.q = out.q_target;
    const double to_home = (out.q_target - home()).norm();
    if (in.t_s < found_at_s && controller.waiting_for_lost_object()) {
      if (!waited) home_distance_at_timeout = to_home;
      waited = true;
      home_distance_when_found = to_home;
    }
    if (in.t_s > lost_from_s + config.lost_timeout_s + dt && in.t_s < found_at_s) {
      EXPECT_TRUE(controller.waiting_for_lost_object());
    }
    if (in.t_s >= found_at_s + config.lost_regain_s + dt) {   // the loss ends once tracked lost_regain_s in a row
      EXPECT_FALSE(controller.waiting_for_lost_object());
    }
    closed = out.phase == GraspPhase::Close;
  }
  EXPECT_TRUE(waited);
  EXPECT_EQ(controller.retries(), 1);
  EXPECT_EQ(controller.last_retry_reason(), GraspFailure::TrackingLost);
  EXPECT_LT(home_distance_when_found, home_distance_at_timeout - 0.1) << "the arm did not back off towards home: " << home_distance_at_timeout << " rad from it at the timeout, " << home_distance_when_found << " rad when found";
  ASSERT_TRUE(closed) << "no grasp of the box found again";
  Kinematics kin(rig.model);
  kin.update(in.q);
  // The fingers closed about the box found again: the TCP inside it (1 cm slack across).
  const Eigen::Vector3d tcp_in_box = after.T_world_box.inverse() * kin.tcp_pose().translation();
  EXPECT_LT(tcp_in_box.head<2>().cwiseAbs().maxCoeff(), 0.025 + 0.01) << tcp_in_box.transpose();
  EXPECT_LT(std::abs(tcp_in_box.z()), 0.075) << tcp_in_box.transpose();
}

// From lost_from_s on the tracker keeps finding the box and losing it again: lost 1.3 s, tracked
// 0.2 s, for 8 s (the hand hiding the box from the camera, a fit on something else that does not
// hold). How the controller counts that, with `lost_regain_s` as given.
struct FlickeringLoss {
  int retries = 0;
  GraspFailure last_retry_reason = GraspFailure::None;
  bool waiting_at_the_end = false;
  double home_distance_at_loss_rad = 0.0, home_distance_at_the_end_rad = 0.0;
};
FlickeringLoss keep_finding_and_losing(double lost_regain_s) {
  GraspConfig config;
  config.lost_regain_s = lost_regain_s;
  Rig rig(config);
  GraspController& controller = rig.controller;
  const double dt = 1.0 / config.control_rate_hz;
  GraspInput in;
  in.environment = table_environment();
  in.q = home();
  in.gripper_width_m = 0.08;
  const TrackedCuboid box = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  const double lost_from_s = 2.0, flicker_s = 8.0;
  FlickeringLoss run;
  for (int tick = 0; tick < static_cast<int>((lost_from_s + flicker_s) / dt); ++tick) {
    in.t_s = tick * dt;
    const double into_s = std::fmod(in.t_s - lost_from_s, 1.5);
    const bool tracked = in.t_s < lost_from_s || into_s >= 1.3;
    in.object = tracked ? std::optional<TrackedCuboid>(box) : std::nullopt;
    if (tick == static_cast<int>(lost_from_s / dt)) run.home_distance_at_loss_rad = (in.q - home()).norm();
    const GraspOutput out = grasp_tick(controller, rig.observer, in, dt);
    in.q = out.q_target;
    EXPECT_NE(out.phase, GraspPhase::Failed);
  }
  run.retries = controller.retries();
  run.last_retry_reason = controller.last_retry_reason();
  run.waiting_at_the_end = controller.waiting_for_lost_object();
  run.home_distance_at_the_end_rad = (in.q - home()).norm();
  return run;
}

TEST(GraspController, ATrackerThatKeepsFindingAndLosingTheObjectCountsAsLost) {
  // Regains of 0.2 s do not end the loss (lost_regain_s 0.5 s): the arm backs off from 1 s into it
  // on, and 4 s into it the approach is retried `tracking_lost` and the arm waits at home.
  const FlickeringLoss counted = keep_finding_and_losing(GraspConfig{}.lost_regain_s);
  EXPECT_EQ(counted.retries, 1);
  EXPECT_EQ(counted.last_retry_reason, GraspFailure::TrackingLost);
  EXPECT_TRUE(counted.waiting_at_the_end);
  EXPECT_LT(counted.home_distance_at_the_end_rad, 0.05) << "at home";
  // Every regain ending the loss (lost_regain_s 0): each loss is 1.3 s, short of the timeout; the arm
  // holds still for 1 s of each, backs off 0.3 s and goes for the box again, and stays out there.
  const FlickeringLoss reset = keep_finding_and_losing(0.0);
  EXPECT_EQ(reset.retries, 0);
  EXPECT_FALSE(reset.waiting_at_the_end);
  EXPECT_GT(reset.home_distance_at_the_end_rad, 0.5 * reset.home_distance_at_loss_rad)
      << "at the loss " << reset.home_distance_at_loss_rad << " rad from home";
  std::printf("from home at the loss %.2f rad; at the end %.2f rad (regain 0.5 s), %.2f rad (every regain ends the loss)\n",
              counted.home_distance_at_loss_rad, counted.home_distance_at_the_end_rad, reset.home_distance_at_the_end_rad);
}

// Lost 2 s into the approach; the fastest TCP speed over the back-off before the timeout (from
// lost_backoff_s into the loss to lost_timeout_s), with `lost_backoff_speed_mps` as given.
double fastest_backoff_mps(double lost_backoff_speed_mps) {
  GraspConfig config;
  config.lost_backoff_speed_mps = lost_backoff_speed_mps;
  Rig rig(config);
  Kinematics kin(rig.model);
  const double dt = 1.0 / config.control_rate_hz, lost_from_s = 2.0;
  GraspInput in;
  in.environment = table_environment();
  in.q = home();
  in.gripper_width_m = 0.08;
  const TrackedCuboid box = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  double fastest = 0.0;
  for (int tick = 0; tick < static_cast<int>((lost_from_s + config.lost_timeout_s) / dt); ++tick) {
    in.t_s = tick * dt;
    in.object = in.t_s < lost_from_s ? std::optional<TrackedCuboid>(box) : std::nullopt;
    kin.update(in.q);
    const Eigen::Vector3d before = kin.tcp_pose().translation();
    const GraspOutput out = grasp_tick(rig.controller, rig.observer, in, dt);
    in.q = out.q_target;
    kin.update(in.q);
    if (in.t_s > lost_from_s + config.lost_backoff_s + dt) fastest = std::max(fastest, (kin.tcp_pose().translation() - before).norm() / dt);
  }
  return fastest;
}

TEST(GraspController, TheLostBackOffKeepsItsTcpSpeed) {
  const double limited = fastest_backoff_mps(GraspConfig{}.lost_backoff_speed_mps);
  const double own = fastest_backoff_mps(0.0);
  EXPECT_GT(limited, 0.5 * GraspConfig{}.lost_backoff_speed_mps) << "it backs off";
  // The limit scales the joint step by the TCP's displacement over it: exact to first order in the step.
  EXPECT_LT(limited, 1.01 * GraspConfig{}.lost_backoff_speed_mps);
  EXPECT_GT(own, 1.5 * GraspConfig{}.lost_backoff_speed_mps) << "0: the arm's own speed";
  std::printf("fastest back-off: %.3f m/s limited, %.3f m/s at the arm's speed\n", limited, own);
}

// A standing 5 x 5 x 15 cm box on the table in front of the arm at home, the gripper open.
GraspInput box_on_the_table() {
  GraspInput in;
  in.environment = table_environment();
  in.object = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  in.q = home();
  in.gripper_width_m = 0.08;
  return in;
}

// A person shoves the arm while the fingers close on a box or lift it: the base joint turned
// 0.2 rad in one tick (halfway through the close, or halfway up), the box moving with the hand.
struct ShoveOutcome {
  bool shoved = false, held = false;
  int retries = 0;
  bool fingers_closed_throughout = true;  // the gripper commanded closed from the shove on
  double grasp_z_m = 0.0;                 // the TCP's height when the close ended
  Eigen::Vector3d shoved_tcp = Eigen::Vector3d::Zero(), final_tcp = Eigen::Vector3d::Zero();
};

ShoveOutcome shove_during(GraspPhase when) {
  Rig rig;
  GraspController& controller = rig.controller;
  const GraspConfig& config = controller.config();
  const double dt = 1.0 / config.control_rate_hz;
  Kinematics kin(rig.model);
  GraspInput in = box_on_the_table();
  std::optional<Eigen::Isometry3d> T_tcp_box;  // the box in the hand, from the shove or the end of the close on
  ShoveOutcome run;
  bool verified = false;
  for (int tick = 0; tick < static_cast<int>(20.0 / dt) && !run.held; ++tick) {
    in.t_s = tick * dt;
    if (T_tcp_box) {
      kin.update(in.q);
      in.object->T_world_box = kin.tcp_pose() * *T_tcp_box;
    }
    const GraspOutput out = grasp_tick(controller, rig.observer, in, dt);
    if (out.phase == GraspPhase::Close) {  // force-limited fingers stop on the box's 5 cm
      in.gripper_width_m = std::max(0.05, in.gripper_width_m - 0.1 * dt);
    }
    if (!verified && out.phase == GraspPhase::Verify) {
      verified = true;
      kin.update(in.q);
      if (!T_tcp_box) T_tcp_box = kin.tcp_pose().inverse() * in.object->T_world_box;
      run.grasp_z_m = kin.tcp_pose().translation().z();
    }
    if (run.shoved) run.fingers_closed_throughout = run.fingers_closed_throughout && out.gripper_width_m == config.gripper_closed_m;
    in.q = out.q_target;
    kin.update(in.q);
    const bool halfway = when == GraspPhase::Close ? in.gripper_width_m < 0.065
                                                   : kin.tcp_pose().translation().z() > run.grasp_z_m + 0.5 * config.lift_m;
    if (!run.shoved && out.phase == when && halfway) {
      run.shoved = true;
      if (!T_tcp_box) T_tcp_box = kin.tcp_pose().inverse() * in.object->T_world_box;
      in.q[0] += 0.2;
      kin.update(in.q);
      run.shoved_tcp = kin.tcp_pose().translation();
    }
    run.held = out.phase == GraspPhase::Hold;
  }
  run.retries = controller.retries();
  kin.update(in.q);
  run.final_tcp = kin.tcp_pose().translation();
  return run;
}

// The controller complies and keeps the grip: no retry, the fingers stay commanded closed, and the
// box is lifted where the shove left the hand, to lift_m above the grasp's height.
void expect_the_grip_kept(GraspPhase when) {
  const GraspConfig config;
  const ShoveOutcome run = shove_during(when);
  ASSERT_TRUE(run.shoved);
  ASSERT_TRUE(run.held);
  EXPECT_EQ(run.retries, 0);
  EXPECT_TRUE(run.fingers_closed_throughout);
  EXPECT_NEAR(run.final_tcp.z(), run.grasp_z_m + config.lift_m, 0.01);
  EXPECT_LT((run.final_tcp - run.shoved_tcp).head<2>().norm(), 0.01) << "the hand did not stay where the shove left it";
}

TEST(GraspController, AShoveDuringTheLiftKeepsTheGripAndTheLiftGoesOnFromWhereTheHandWasLeft) {
  expect_the_grip_kept(GraspPhase::Lift);
}

// Shoved while closing with the box in the hand: the close goes on, verify finds the box risen
// with the hand, and it is lifted there.
TEST(GraspController, AShoveDuringTheCloseKeepsClosingAndTheBoxIsLiftedWhereTheHandWasLeft) {
  expect_the_grip_kept(GraspPhase::Close);
}

// A standing box grasped, then lost by the tracker from the end of the close on (the closed hand
// hides it from the camera), the box in the hand. `slips`: from halfway up the verify lift the
// fingers close on (the box slid out of them). Ends at hold, at the first retry, or after 20 s.
struct LostInTheHand {
  GraspPhase reached = GraspPhase::Approach;   // the furthest phase of the grasp reached
  int retries = 0;
  GraspFailure reason = GraspFailure::None;
};

LostInTheHand lose_the_box_in_the_hand(bool verify_by_grip_when_lost, bool slips) {
  GraspConfig config;
  config.verify_by_grip_when_lost = verify_by_grip_when_lost;
  Rig rig(config);
  GraspController& controller = rig.controller;
  const double dt = 1.0 / config.control_rate_hz;
  Kinematics kin(rig.model);
  GraspInput in = box_on_the_table();
  double grasp_z_m = 0.0;
  LostInTheHand run;
  for (int tick = 0; tick < static_cast<int>(20.0 / dt); ++tick) {
    in.t_s = tick * dt;
    const GraspOutput out = grasp_tick(controller, rig.observer, in, dt);
    if (controller.retries() > 0) break;
    if (out.phase == GraspPhase::Close) in.gripper_width_m = std::max(0.05, in.gripper_width_m - 0.1 * dt);
    if (out.phase == GraspPhase::Verify && run.reached != GraspPhase::Verify) {
      kin.update(in.q);
      grasp_z_m = kin.tcp_pose().translation().z();
      in.object.reset();   // lost from here on
    }
    if (out.phase == GraspPhase::Verify || out.phase == GraspPhase::Lift || out.phase == GraspPhase::Hold) run.reached = out.phase;
    in.q = out.q_target;
    kin.update(in.q);
    if (slips && out.phase == GraspPhase::Verify && kin.tcp_pose().translation().z() > grasp_z_m + 0.5 * config.verify_lift_m) {
      in.gripper_width_m = std::max(0.0, in.gripper_width_m - 0.1 * dt);
    }
    if (out.phase == GraspPhase::Hold) break;
  }
  run.retries = controller.retries();
  run.reason = controller.last_retry_reason();
  return run;
}

// Verify ends with the box lost in the closed hand: the fingers held their width through the lift,
// so it is lifted; with the setting off it is missed; fingers that closed on during the lift are a
// slip whatever the tracker says.
TEST(GraspController, ABoxLostInTheClosedHandIsLiftedWhileTheFingersHoldItsWidth) {
  const LostInTheHand held = lose_the_box_in_the_hand(true, false);
  EXPECT_EQ(held.reached, GraspPhase::Hold);
  EXPECT_EQ(held.retries, 0);
  const LostInTheHand tracker_only = lose_the_box_in_the_hand(false, false);
  EXPECT_EQ(tracker_only.reached, GraspPhase::Verify);
  EXPECT_EQ(tracker_only.retries, 1);
  EXPECT_EQ(tracker_only.reason, GraspFailure::Missed);
  const LostInTheHand slipped = lose_the_box_in_the_hand(true, true);
  EXPECT_EQ(slipped.reached, GraspPhase::Verify);
  EXPECT_EQ(slipped.retries, 1);
  EXPECT_EQ(slipped.reason, GraspFailure::Dropped);
}

// A push shoves the box into the open hand, where it sticks tilted 30 degrees, 4 cm along its long
// axis from its centre: from 1 s on it moves with the hand. Every candidate's grasp moves with the
// hand too, so the arm chases them. Returns when the controller closed (its time), or nullopt after
// `seconds`.
std::optional<double> close_on_a_box_stuck_in_the_hand(double carried_motion_m, double seconds) {
  GraspConfig config;
  config.carried_motion_m = carried_motion_m;
  Rig rig(config);
  GraspController& controller = rig.controller;
  const double dt = 1.0 / config.control_rate_hz;
  Kinematics kin(rig.model);
  GraspInput in = box_on_the_table();
  Eigen::Isometry3d T_tcp_box = Eigen::Isometry3d::Identity();
  T_tcp_box.linear() = Eigen::AngleAxisd(30.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T_tcp_box.translation() = T_tcp_box.linear() * Eigen::Vector3d(0.0, 0.0, -0.04);   // the TCP 4 cm off-centre
  for (int tick = 0; tick < static_cast<int>(seconds / dt); ++tick) {
    in.t_s = tick * dt;
    if (in.t_s >= 1.0) {
      kin.update(in.q);
      in.object->T_world_box = kin.tcp_pose() * T_tcp_box;
    }
    const GraspOutput out = grasp_tick(controller, rig.observer, in, dt);
    if (out.phase == GraspPhase::Close) return in.t_s;
    in.q = out.q_target;
  }
  return std::nullopt;
}

// The controller closes on the stuck box once it has moved with the hand for still_window_s (0.5 s)
// and the TCP travelled carried_motion_m (3 cm); with the rule off it chases the moving grasps.
TEST(GraspController, ABoxStuckInTheOpenHandIsClosedOnWhereItIs) {
  const std::optional<double> closed = close_on_a_box_stuck_in_the_hand(GraspConfig{}.carried_motion_m, 6.0);
  ASSERT_TRUE(closed.has_value());
  EXPECT_GE(*closed, 1.0 + GraspConfig{}.still_window_s);
  EXPECT_LT(*closed, 3.0);
  EXPECT_FALSE(close_on_a_box_stuck_in_the_hand(0.0, 6.0).has_value()) << "0: never";
  std::printf("closed on the stuck box at %.2f s\n", *closed);
}

// The final approach of a standing box, the arm held up 4 cm short of the grasp (a finger on the
// object's rim: the measured joints stop following the command). The controller gives that candidate
// up once the measured TCP has got no nearer for stall_s, and never closes on it.
TEST(GraspController, AFinalApproachTheHandDoesNotFollowIsGivenUp) {
  Rig rig;
  GraspController& controller = rig.controller;
  GraspInput in;
  in.object = standing_box(0.5, 0.05, 0.3, {0.05, 0.05, 0.15});
  in.environment = table_environment();
  in.q = home();
  in.gripper_width_m = 0.08;
  Kinematics kin(rig.model);
  const double dt = 1.0 / controller.config().control_rate_hz;
  std::optional<double> held_at_s, given_up_s;
  bool closed = false;
  for (int tick = 0; tick < 3000 && !given_up_s; ++tick) {
    in.t_s = tick * dt;
    const GraspOutput out = grasp_tick(controller, rig.observer, in, dt);
    closed = closed || out.phase == GraspPhase::Close;
    if (out.given_up && held_at_s) given_up_s = in.t_s;
    kin.update(out.q_target);
    const double to_centre_m = (kin.tcp_pose().translation() - in.object->T_world_box.translation()).norm();
    if (!held_at_s && out.phase == GraspPhase::PreGrasp && to_centre_m < 0.04) held_at_s = in.t_s;
    if (!held_at_s) in.q = out.q_target;  // from then on the arm stays where it was held up
  }
  ASSERT_TRUE(held_at_s.has_value());
  ASSERT_TRUE(given_up_s.has_value());
  EXPECT_FALSE(closed);
  EXPECT_GT(*given_up_s - *held_at_s, controller.config().stall_s - 0.1);
  EXPECT_LT(*given_up_s - *held_at_s, controller.config().stall_s + 0.5);
}

TEST(GraspController, AHandOverTakerHeadsForTheStandOffAtTheHandOverPose) {
  // The giver still lifts the bar from the table, 0.3 m from where it will present it upright.
  // The taker's grasp is one of the bar at the hand-over pose, and its arm waits at that grasp's
  // stand-off, 8 cm back along the approach axis, without starting the final approach.
  Rig rig;
  const RobotModel& model = rig.model;
  GraspController& controller = rig.controller;
  GraspObserver& observer = rig.observer;
  Eigen::Isometry3d meet = Eigen::Isometry3d::Identity();
  meet.translation() = Eigen::Vector3d(0.5, 0.0, 0.35);
  controller.set_plan({{}, false, true});
  GraspInput input;
  TrackedCuboid bar = standing_box(0.45, 0.25, 0.0, {0.04, 0.04, 0.2});
  bar.T_world_box.linear() = Eigen::AngleAxisd(M_PI / 2.0, Eigen::Vector3d::UnitX()).toRotationMatrix();   // lying
  bar.T_world_box.translation().z() = 0.02;
  input.object = bar;
  input.environment = table_environment();
  // The giver's message: lifting the bar, to be presented at `meet`.
  input.giver = HandOverMessage{GraspPhase::Lift, meet, false, false};
  GraspOutput last;
  run_controller(controller, observer, input, 600, [&](const GraspOutput& out) {
    EXPECT_NE(out.phase, GraspPhase::PreGrasp);
    last = out;
    return true;
  });
  ASSERT_TRUE(controller.chosen().has_value());
  const GraspCandidate& c = observer.candidates()[static_cast<std::size_t>(*controller.chosen())];
  EXPECT_TRUE(c.usable());
  const Eigen::Vector3d grasp_m = c.T_world_tcp.translation();
  EXPECT_LT((grasp_m - meet.translation()).head<2>().norm(), 0.02);   // on the upright bar's axis
  EXPECT_LT(std::abs(grasp_m.z() - meet.translation().z()), 0.1);
  Kinematics kin(model);
  kin.update(last.q_target);
  const Eigen::Vector3d standoff_m = grasp_m - controller.config().pregrasp_distance_m * c.T_world_tcp.linear().col(2);
  EXPECT_LT((kin.tcp_pose().translation() - standoff_m).norm(), 0.01);
}

}  // namespace
}  // namespace thorgrasp::grasp
