// The grasp configuration observer: the paper's weighting functions, the ranking, candidates that
// converge to feasible grasps, the grasp point, feasibility, symmetries and the task maps.
#include "grasp/observer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

#include "grasp/backstepping.hpp"
#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using namespace test_support;

TEST(Observer, WeightingFunctionsFollowThePaper) {
  const double alpha = 40.0;
  EXPECT_NEAR(f_inc(20.0, alpha), 0.5, 1e-15);
  EXPECT_NEAR(f_dec(20.0, alpha), 0.5, 1e-15);
  EXPECT_NEAR(f_inc(0.0, alpha), 1.0 / (1.0 + std::exp(20.0)), 1e-15);
  EXPECT_NEAR(f_dec(0.0, alpha), 1.0 / (1.0 + std::exp(-20.0)), 1e-15);
  for (double a : {0.0, 5.0, 19.0, 21.0, 60.0}) EXPECT_NEAR(f_inc(a, alpha) + f_dec(a, alpha), 1.0, 1e-12) << a;
  EXPECT_LT(f_inc(10.0, alpha), f_inc(11.0, alpha));
  EXPECT_GT(f_dec(10.0, alpha), f_dec(11.0, alpha));
}

TEST(Observer, RankingPutsInsideFirstThenCentreDistanceThenHoming) {
  GraspCandidate outside, far, near, near_low_home, near_high_home;
  outside.feasible = true, outside.inside = false, outside.centre_distance_m = 0.001;
  far.feasible = true, far.inside = true, far.centre_distance_m = 0.03;
  near.feasible = true, near.inside = true, near.centre_distance_m = 0.01, near.home_cost = 1.0;
  near_low_home = near, near_low_home.centre_distance_m = 0.0104, near_low_home.home_cost = 0.5;
  near_high_home = near, near_high_home.home_cost = 2.0;
  EXPECT_TRUE(ranks_before(far, outside));
  EXPECT_FALSE(ranks_before(outside, far));
  EXPECT_TRUE(ranks_before(near, far));
  // Within the 1 mm tie the homing cost decides, beyond it the distance.
  EXPECT_TRUE(ranks_before(near_low_home, near));
  EXPECT_TRUE(ranks_before(near, near_high_home));
  near_low_home.centre_distance_m = 0.0115;
  EXPECT_TRUE(ranks_before(near, near_low_home));
}


TEST(Observer, CandidatesConvergeToFeasibleGraspsOfAStandingBox) {
  const RobotModel model = load_urdf(kPandaUrdf);
  const ObserverConfig config;
  const TrackedCuboid box = standing_box(0.5, 0.05, 20.0 * M_PI / 180.0, {0.05, 0.05, 0.15});
  const GraspObserver observer = settled_observer(model, box, config);

  ASSERT_TRUE(observer.best().has_value());
  const GraspCandidate& best = observer.candidates()[static_cast<std::size_t>(*observer.best())];
  EXPECT_TRUE(best.feasible);
  EXPECT_TRUE(best.inside);
  EXPECT_LT(best.centre_distance_m, 0.03);
  // The closing direction lies along one of the box's 5 cm edges.
  const Eigen::Vector3d e_close = best.T_world_tcp.linear().col(1);
  const double along_x = std::abs(e_close.dot(box.T_world_box.linear().col(0)));
  const double along_y = std::abs(e_close.dot(box.T_world_box.linear().col(1)));
  EXPECT_GT(std::max(along_x, along_y), std::cos(3.0 * M_PI / 180.0));
  EXPECT_LE(best.closing_extent_m, 0.08);
  EXPECT_TRUE(best.clear);
  int feasible = 0;
  for (const GraspCandidate& c : observer.candidates()) feasible += c.feasible ? 1 : 0;
  EXPECT_GE(feasible, 3);
}

TEST(Observer, TheApproachRateMovesTheTcpAlongItsApproachAxisWithItsOrientationHeld) {
  // For every settled candidate: q + h * approach_dq_per_m moves the TCP h along its approach
  // axis and leaves its orientation (both to second order in h); and it is the least-norm motion,
  // orthogonal to the Jacobian's null space.
  const RobotModel model = load_urdf(kPandaUrdf);
  const ObserverConfig config;
  const TrackedCuboid box = standing_box(0.5, 0.05, 20.0 * M_PI / 180.0, {0.05, 0.05, 0.15});
  const GraspObserver observer = settled_observer(model, box, config);
  Kinematics kin(model, Eigen::Isometry3d::Identity());
  const double h = 1e-4;   // m
  for (const GraspCandidate& c : observer.candidates()) {
    ASSERT_EQ(c.approach_dq_per_m.size(), c.q.size());
    kin.update(c.q);
    const Eigen::Isometry3d T0 = kin.tcp_pose();
    const Eigen::MatrixXd J = kin.tcp_jacobian();
    kin.update(c.q + h * c.approach_dq_per_m);
    const Eigen::Isometry3d T1 = kin.tcp_pose();
    EXPECT_LT((T1.translation() - T0.translation() - h * T0.linear().col(2)).norm(), 1e-3 * h);
    EXPECT_LT(Eigen::AngleAxisd(T0.linear().transpose() * T1.linear()).angle(), 1e-2 * h);   // rad; held to first order
    // Least norm: J^+ v lies in the row space of J.
    const Eigen::MatrixXd P = J.transpose() * (J * J.transpose()).inverse() * J;
    EXPECT_LT((P * c.approach_dq_per_m - c.approach_dq_per_m).norm(), 1e-6 * c.approach_dq_per_m.norm());
  }
}

// A settled feasible candidate that is infeasible for a few ticks (the tracked box too wide to grasp
// for 3 ticks, as a noisy fit at a limit flickers) is kept through the lapse and feasible again after
// it; one infeasible for reseed_infeasible_ticks in a row is re-seeded. With 1 (re-seeding at the
// first infeasible tick) the same 3-tick lapse re-seeds every one of them.
TEST(Observer, ASettledCandidateIsKeptThroughAShortLapseAndReseededAfterALongOne) {
  const RobotModel model = load_urdf(kPandaUrdf);
  const TrackedCuboid box = standing_box(0.5, 0.05, 20.0 * M_PI / 180.0, {0.05, 0.05, 0.15});
  TrackedCuboid too_wide = box;
  too_wide.size_m = {0.2, 0.2, 0.15};
  const Environment env = table_environment();
  // The candidates feasible after settling, and their ages after a lapse of `ticks` and one more tick.
  const auto lapse = [&](const ObserverConfig& config, int ticks, GraspObserver& observer) {
    observer = GraspObserver(model, Eigen::Isometry3d::Identity(), home(), config, BacksteppingConfig{});
    for (int tick = 0; tick < 800; ++tick) observer.update(home(), box, env);
    std::vector<int> settled, settled_ages;  // feasible and old enough to be re-seeded
    for (int i = 0; i < static_cast<int>(observer.candidates().size()); ++i) {
      const GraspCandidate& c = observer.candidates()[static_cast<std::size_t>(i)];
      if (c.feasible && c.age >= config.reseed_age_ticks) settled.push_back(i), settled_ages.push_back(c.age);
    }
    EXPECT_GE(settled.size(), 3u);
    for (int tick = 0; tick < ticks; ++tick) {
      observer.update(home(), too_wide, env);
      for (const GraspCandidate& c : observer.candidates()) EXPECT_FALSE(c.feasible);  // the lapse is real
    }
    observer.update(home(), box, env);
    // Each one's age minus its age before the lapse: ticks + 1 if kept.
    std::vector<int> grown;
    for (std::size_t k = 0; k < settled.size(); ++k) {
      grown.push_back(observer.candidates()[static_cast<std::size_t>(settled[k])].age - settled_ages[k]);
    }
    return std::make_pair(grown, settled_ages);
  };
  const ObserverConfig config;
  ASSERT_EQ(config.reseed_infeasible_ticks, 30);
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config, BacksteppingConfig{});
  // Kept: each aged by the lapse's 3 ticks and one more, and a kept one is the best again soon after.
  const auto [kept, ages_before] = lapse(config, 3, observer);
  for (const int grown : kept) EXPECT_EQ(grown, 4);
  for (int tick = 0; tick < 60; ++tick) observer.update(home(), box, env);
  ASSERT_TRUE(observer.best().has_value());
  EXPECT_GE(observer.candidates()[static_cast<std::size_t>(*observer.best())].age,
            *std::min_element(ages_before.begin(), ages_before.end()));
  // A lapse as long as the patience: they start again at the measured joints (age 1 after the tick).
  const auto [long_lapse, before_long] = lapse(config, config.reseed_infeasible_ticks, observer);
  for (std::size_t k = 0; k < long_lapse.size(); ++k) EXPECT_EQ(long_lapse[k] + before_long[k], 1);
  // Re-seeding at the first infeasible tick: the 3-tick lapse already starts them again (age 3).
  ObserverConfig at_once;
  at_once.reseed_infeasible_ticks = 1;
  const auto [eager, before_eager] = lapse(at_once, 3, observer);
  for (std::size_t k = 0; k < eager.size(); ++k) EXPECT_EQ(eager[k] + before_eager[k], 3);
}

TEST(Observer, GraspPointMovesAlongTheAxisNearestVerticalTowardsTheTop) {
  TrackedCuboid bar = standing_box(0.5, 0.1, 0.3, {0.04, 0.04, 0.2});
  EXPECT_LT((grasp_point(bar, 0.0) - bar.T_world_box.translation()).norm(), 1e-12);
  EXPECT_LT((grasp_point(bar, 0.25) - (bar.T_world_box.translation() + Eigen::Vector3d(0, 0, 0.05))).norm(), 1e-12);
  EXPECT_LT((grasp_point(bar, -0.5) - Eigen::Vector3d(0.5, 0.1, 0.0)).norm(), 1e-12);
  // Upside down (its z axis points down), +0.25 is still above the centre.
  bar.T_world_box.linear() = bar.T_world_box.linear() * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitX()).toRotationMatrix();
  EXPECT_LT((grasp_point(bar, 0.25) - (bar.T_world_box.translation() + Eigen::Vector3d(0, 0, 0.05))).norm(), 1e-12);
  // Lying on its side, tilted by 10 degrees: the long axis is no longer the vertical one.
  TrackedCuboid lying = standing_box(0.5, 0.0, 0.0, {0.2, 0.06, 0.04});
  lying.T_world_box.linear() = Eigen::AngleAxisd(10.0 * M_PI / 180.0, Eigen::Vector3d::UnitY()).toRotationMatrix();
  const Eigen::Vector3d up = grasp_point(lying, 0.5) - lying.T_world_box.translation();
  EXPECT_NEAR(up.norm(), 0.02, 1e-12);
  EXPECT_GT(up.z(), 0.0);
  EXPECT_NEAR(std::abs(up.normalized().dot(lying.T_world_box.linear().col(2))), 1.0, 1e-12);
}

TEST(Observer, AnOffCentreHandIsInfeasibleWhenOneFingerWouldHitTheObject) {
  // A 7 cm wide bar in an 8 cm gripper (+6 mm tolerance): the TCP may sit up to 8 mm off the centre
  // along the closing axis before the extent plus twice the offset exceeds the opening.
  const RobotModel model = load_urdf(kPandaUrdf);
  const TrackedCuboid bar = standing_box(0.5, 0.0, 0.3, {0.07, 0.07, 0.2});
  GraspObserver observer = settled_observer(model, bar);
  ASSERT_TRUE(observer.best().has_value());
  GraspCandidate c = observer.candidates()[static_cast<std::size_t>(*observer.best())];
  ASSERT_TRUE(c.feasible);
  const Eigen::Vector3d e_close = c.T_world_tcp.linear().col(1);
  const Environment env = table_environment();
  for (const auto& [offset_m, feasible] : std::vector<std::pair<double, bool>>{{0.004, true}, {0.012, false}}) {
    // The same configuration against the bar moved along the closing axis: the hand is off-centre.
    TrackedCuboid moved = bar;
    moved.T_world_box.translation() += offset_m * e_close;
    GraspCandidate off = c;
    observer.evaluate(off, moved, env);
    EXPECT_TRUE(off.inside) << offset_m;
    // Both the fingers' distance to the bar and the extent plus twice the offset say so.
    EXPECT_EQ(off.clear, feasible) << offset_m;
    EXPECT_EQ(off.feasible, feasible) << offset_m;
  }
}

TEST(Observer, CuboidSymmetriesAreTheRotationsMappingTheBoxOntoItself) {
  // A generic box has 4 (identity and the half turns), a square bar 8, a cube 24; each is a
  // rotation that maps the set of the box's corners onto itself, and no two are the same.
  const auto corners = [](const Eigen::Vector3d& size) {
    std::vector<Eigen::Vector3d> out;
    for (int i = 0; i < 8; ++i) {
      out.emplace_back((i & 1 ? 0.5 : -0.5) * size.x(), (i & 2 ? 0.5 : -0.5) * size.y(), (i & 4 ? 0.5 : -0.5) * size.z());
    }
    return out;
  };
  const std::vector<std::pair<Eigen::Vector3d, std::size_t>> rows = {{{0.05, 0.08, 0.2}, 4},
                                                                       {{0.04, 0.04, 0.2}, 8},
                                                                       {{0.041, 0.2, 0.04}, 8},
                                                                       {{0.06, 0.06, 0.06}, 24}};
  for (const auto& [size, count] : rows) {
    const std::vector<Eigen::Matrix3d> symmetries = cuboid_symmetries(size, 0.002);
    ASSERT_EQ(symmetries.size(), count) << size.transpose();
    EXPECT_TRUE(symmetries.front().isIdentity());
    for (std::size_t a = 0; a < symmetries.size(); ++a) {
      const Eigen::Matrix3d& S = symmetries[a];
      EXPECT_NEAR(S.determinant(), 1.0, 1e-12);
      EXPECT_TRUE((S * S.transpose()).isIdentity(1e-12));
      for (const Eigen::Vector3d& c : corners(size)) {
        double nearest_m = 1e9;
        for (const Eigen::Vector3d& d : corners(size)) nearest_m = std::min(nearest_m, (S * c - d).norm());
        EXPECT_LT(nearest_m, 0.002 + 1e-12) << size.transpose();
      }
      for (std::size_t b = 0; b < a; ++b) EXPECT_FALSE(S.isApprox(symmetries[b])) << a << " " << b;
    }
  }
  // Outside the tolerance the near-square bar is a generic box.
  EXPECT_EQ(cuboid_symmetries({0.041, 0.2, 0.04}, 0.0005).size(), 4u);
}

TEST(Observer, CandidatesGraspTheUpperQuarterOfABarWhenAsked) {
  const RobotModel model = load_urdf(kPandaUrdf);
  ObserverConfig config;
  config.grasp_height_fraction = 0.25;
  const TrackedCuboid bar = standing_box(0.5, 0.05, 0.0, {0.04, 0.04, 0.2});
  const GraspObserver observer = settled_observer(model, bar, config);
  ASSERT_TRUE(observer.best().has_value());
  const GraspCandidate& best = observer.candidates()[static_cast<std::size_t>(*observer.best())];
  EXPECT_TRUE(best.feasible);
  // Within 1.5 cm of the point 5 cm above the centre, so clearly in the upper half.
  EXPECT_LT((best.T_world_tcp.translation() - grasp_point(bar, 0.25)).norm(), 0.015);
  EXPECT_NEAR(best.centre_distance_m, (best.T_world_tcp.translation() - grasp_point(bar, 0.25)).norm(), 1e-12);
  EXPECT_GT(best.T_world_tcp.translation().z(), bar.T_world_box.translation().z() + 0.035);
}

TEST(Observer, APreferredApproachDirectionKeepsEveryFeasibleCandidateOnItsSide) {
  // A hand-over giver approaching towards a partner standing at -y: its hand stays on the +y side.
  const RobotModel model = load_urdf(kPandaUrdf);
  ObserverConfig config;
  config.approach_direction = Eigen::Vector3d(0.0, -1.0, 0.0);
  config.min_approach_alignment = 0.3;
  const TrackedCuboid box = standing_box(0.5, 0.0, 0.0, {0.05, 0.05, 0.15});
  const GraspObserver observer = settled_observer(model, box, config);
  ASSERT_TRUE(observer.best().has_value());
  int feasible = 0;
  for (const GraspCandidate& c : observer.candidates()) {
    if (!c.feasible) continue;
    ++feasible;
    EXPECT_GE(c.T_world_tcp.linear().col(2).dot(config.approach_direction), config.min_approach_alignment);
  }
  EXPECT_GE(feasible, 1);
  // Without the preference the same seed has feasible candidates approaching from elsewhere.
  const GraspObserver free_observer = settled_observer(model, box);
  int elsewhere = 0;
  for (const GraspCandidate& c : free_observer.candidates()) {
    elsewhere += c.feasible && c.T_world_tcp.linear().col(2).dot(config.approach_direction) < config.min_approach_alignment;
  }
  EXPECT_GE(elsewhere, 1);
}

TEST(Observer, DifferentRandomBasesEndAtDifferentApproachAxes) {
  const RobotModel model = load_urdf(kPandaUrdf);
  const TrackedCuboid box = standing_box(0.5, 0.0, 0.0, {0.06, 0.06, 0.06});
  const GraspObserver observer = settled_observer(model, box);
  std::vector<Eigen::Vector3d> approaches;
  for (const GraspCandidate& c : observer.candidates()) {
    if (c.feasible) approaches.push_back(c.T_world_tcp.linear().col(2));
  }
  ASSERT_GE(approaches.size(), 2u);
  double widest_rad = 0.0;
  for (std::size_t i = 0; i < approaches.size(); ++i) {
    for (std::size_t j = i + 1; j < approaches.size(); ++j) {
      widest_rad = std::max(widest_rad, std::acos(std::clamp(approaches[i].dot(approaches[j]), -1.0, 1.0)));
    }
  }
  EXPECT_GT(widest_rad, 30.0 * M_PI / 180.0);
}

TEST(Observer, PositionAndAlignmentMapsReachASmallCube) {
  // A 4 cm cube floating in free space (no table, no collision with the palm possible at the centre):
  // the TCP reaches its centre and the closing axis one of its axes.
  const RobotModel model = load_urdf(kPandaUrdf);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> x(0.35, 0.6), y(-0.25, 0.25), z(0.15, 0.45), yaw(-M_PI, M_PI);
  int converged = 0;
  for (int trial = 0; trial < 10; ++trial) {
    ObserverConfig config;
    config.seed = 100 + trial;
    GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config, BacksteppingConfig{});
    TrackedCuboid cube = standing_box(x(rng), y(rng), yaw(rng), {0.04, 0.04, 0.04});
    cube.T_world_box.translation().z() = z(rng);
    for (int tick = 0; tick < 300; ++tick) observer.update(home(), cube, Environment{});
    ASSERT_TRUE(observer.best().has_value()) << trial;
    const GraspCandidate& best = observer.candidates()[static_cast<std::size_t>(*observer.best())];
    const Eigen::Vector3d e_close = best.T_world_tcp.linear().col(1);
    double aligned = 0.0;
    for (int k = 0; k < 3; ++k) aligned = std::max(aligned, std::abs(e_close.dot(cube.T_world_box.linear().col(k))));
    if (best.centre_distance_m < 0.005 && aligned > std::cos(2.0 * M_PI / 180.0)) ++converged;
  }
  EXPECT_GE(converged, 9);
}

TEST(Observer, AWideObjectHasNoFeasibleGrasp) {
  // 0.12 m along every axis: no closing direction spans it.
  const RobotModel model = load_urdf(kPandaUrdf);
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), ObserverConfig{}, BacksteppingConfig{});
  const TrackedCuboid box = standing_box(0.5, 0.0, 0.0, {0.12, 0.12, 0.12});
  for (int tick = 0; tick < 200; ++tick) observer.update(home(), box, table_environment());
  EXPECT_FALSE(observer.best().has_value());
  for (const GraspCandidate& c : observer.candidates()) EXPECT_FALSE(c.feasible);
}

// An obstacle standing beside the box on one side of its narrow axis: the candidates close across
// the free axis and keep every link the observer's margin away from the obstacle.
TEST(Observer, CandidatesKeepTheirMarginFromAnObstacleBesideTheBox) {
  const RobotModel model = load_urdf(kPandaUrdf);
  const ObserverConfig config;
  const TrackedCuboid box = standing_box(0.5, 0.0, 0.0, {0.05, 0.05, 0.12});
  Environment env = table_environment();
  // A bottle-sized box 9 cm beside the target (towards +y), taller than it.
  Cuboid obstacle;
  obstacle.T_world_box.translation() = Eigen::Vector3d(0.5, 0.09, 0.09);
  obstacle.half_extents_m = Eigen::Vector3d(0.03, 0.03, 0.09);
  env.obstacles.push_back(obstacle);
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config, BacksteppingConfig{});
  for (int tick = 0; tick < 300; ++tick) observer.update(home(), box, env);

  ASSERT_TRUE(observer.best().has_value());
  const GraspCandidate& best = observer.candidates()[static_cast<std::size_t>(*observer.best())];
  EXPECT_TRUE(best.usable());
  // The best candidate's links against the obstacle: nearer than the margin only by the hinge's give.
  Kinematics kin(model);
  kin.update(best.q);
  double nearest_m = std::numeric_limits<double>::infinity();
  for (const Distance& d : observer.collision_model().distances(kin, obstacle, {0})) nearest_m = std::min(nearest_m, d.distance_m);
  EXPECT_GT(nearest_m, 0.0) << "a link touches the obstacle";
  EXPECT_GT(nearest_m, config.margin_obstacle_m - 0.005);
  // The fingers do not close towards the obstacle: the closing axis is world x, the free one.
  EXPECT_GT(std::abs(best.T_world_tcp.linear().col(1).x()), std::cos(15.0 * M_PI / 180.0));
}

// A feasible candidate is one the backstepping motion will take the arm to: at every usable
// candidate's q, no distance to the object (fingers included), the table or an obstacle is below
// the motion's margin for that pair. Targets of random size and yaw among 2-4 random neighbours.
// With a negative slack (the observer letting through what the motion blocks) some would be blocked.
int blocked_usable_candidates(double slack_m, int* usable_count) {
  const RobotModel model = load_urdf(kPandaUrdf);
  const BacksteppingConfig motion;
  BacksteppingController controller(model, Eigen::Isometry3d::Identity(), home(), motion);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> width(0.045, 0.07), height(0.1, 0.16), yaw(-M_PI, M_PI), unit(0.0, 1.0);
  int blocked = 0;
  *usable_count = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const TrackedCuboid box = standing_box(0.5, 0.0, yaw(rng), {width(rng), width(rng), height(rng)});
    Environment env = table_environment();
    const int neighbours = 2 + static_cast<int>(unit(rng) * 3.0);
    for (int k = 0; k < neighbours; ++k) {
      const double angle = 2.0 * M_PI * (k + 0.3 * unit(rng)) / neighbours, r = 0.1 + 0.04 * unit(rng);
      Cuboid obstacle;
      obstacle.half_extents_m = Eigen::Vector3d(0.02 + 0.015 * unit(rng), 0.02 + 0.015 * unit(rng), 0.04 + 0.06 * unit(rng));
      obstacle.T_world_box.translation() =
          Eigen::Vector3d(0.5 + r * std::cos(angle), r * std::sin(angle), obstacle.half_extents_m.z());
      obstacle.T_world_box.linear() = Eigen::AngleAxisd(yaw(rng), Eigen::Vector3d::UnitZ()).toRotationMatrix();
      env.obstacles.push_back(obstacle);
    }
    ObserverConfig config;
    config.seed = 40 + trial;
    config.feasible_slack_m = slack_m;
    GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config, motion);
    for (int tick = 0; tick < 300; ++tick) {
      observer.update(home(), box, env);
      if (tick % 20 != 19) continue;
      for (const GraspCandidate& c : observer.candidates()) {
        if (!c.usable()) continue;
        ++*usable_count;
        blocked += controller.collides(c.q, &box, env) ? 1 : 0;
      }
    }
  }
  return blocked;
}

TEST(Observer, EveryUsableCandidateIsOneTheBacksteppingMotionDoesNotBlock) {
  int usable = 0;
  EXPECT_EQ(blocked_usable_candidates(ObserverConfig{}.feasible_slack_m, &usable), 0);
  EXPECT_GT(usable, 100);
  EXPECT_GT(blocked_usable_candidates(-0.01, &usable), 0) << "the check would not notice";
}

}  // namespace
}  // namespace thorgrasp::grasp
