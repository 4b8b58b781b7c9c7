#include "grasp/observer.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "grasp/backstepping.hpp"
#include "grasp/carry_plan.hpp"
#include "grasp/grasp_controller.hpp"
#include "grasp/ik.hpp"

#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using test_support::kPandaUrdf;

Eigen::VectorXd home() {
  Eigen::VectorXd q(7);
  q << 0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785;
  return q;
}

// The table of the shipped scenes: top face at z = 0.
Environment table_environment() {
  Environment env;
  Cuboid table;
  table.T_world_box.translation() = Eigen::Vector3d(0.45, 0.0, -0.025);
  table.half_extents_m = Eigen::Vector3d(0.6, 0.8, 0.025);
  env.table = table;
  return env;
}

// A box standing on the table at (x, y) turned by yaw about z.
TrackedCuboid standing_box(double x, double y, double yaw_rad, const Eigen::Vector3d& size_m) {
  TrackedCuboid box;
  box.T_world_box.translation() = Eigen::Vector3d(x, y, 0.5 * size_m.z());
  box.T_world_box.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  box.size_m = size_m;
  return box;
}

// An observer of the Panda at home after 300 ticks (2.5 s at 120 Hz) on `box` on the table.
GraspObserver settled_observer(const RobotModel& model, const TrackedCuboid& box, const ObserverConfig& config = {}) {
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config);
  const Environment env = table_environment();
  for (int tick = 0; tick < 300; ++tick) observer.update(home(), box, env);
  return observer;
}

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
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.02), 1);
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.03), 2);
  // No window: the best, even where a posture of the same quality is nearer.
  c[1].centre_distance_m = 0.0015;
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.0), 0);
  // The best itself when it is the nearest.
  c[0].q = Eigen::Vector2d(0.01, 0.0);
  EXPECT_EQ(nearest_good_candidate(c, 0, q, 0.03), 0);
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
  EXPECT_GE(best.min_distance_m, -config.max_penetration_m);
  int feasible = 0;
  for (const GraspCandidate& c : observer.candidates()) feasible += c.feasible ? 1 : 0;
  EXPECT_GE(feasible, 3);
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
    EXPECT_GE(off.min_distance_m, -observer.config().max_penetration_m) << offset_m;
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
    GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), config);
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
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home());
  const TrackedCuboid box = standing_box(0.5, 0.0, 0.0, {0.12, 0.12, 0.12});
  for (int tick = 0; tick < 200; ++tick) observer.update(home(), box, table_environment());
  EXPECT_FALSE(observer.best().has_value());
  for (const GraspCandidate& c : observer.candidates()) EXPECT_FALSE(c.feasible);
}

TEST(PoseIk, ReachesPosesOfNearbyConfigurations) {
  const RobotModel model = load_urdf(kPandaUrdf);
  Kinematics kin(model);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-0.4, 0.4);
  int reached = 0;
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd q_goal = home();
    for (int j = 0; j < 7; ++j) q_goal[j] += u(rng);
    q_goal = q_goal.cwiseMax(model.lower_limits()).cwiseMin(model.upper_limits());
    kin.update(q_goal);
    const Eigen::Isometry3d T_goal = kin.tcp_pose();
    PoseIkConfig config;
    config.iterations = 50;
    const PoseIkResult r = solve_tcp_pose(kin, home(), T_goal, config);
    if (r.position_error_m < 1e-4 && r.rotation_error_rad < 1e-3) ++reached;
  }
  EXPECT_GE(reached, 48);
}

TEST(Backstepping, PolylineClosestPointAndArcLength) {
  std::vector<Eigen::VectorXd> T = {Eigen::Vector2d(0, 0), Eigen::Vector2d(1, 0), Eigen::Vector2d(1, 1)};
  const PolylinePoint p = closest_on_polyline(T, Eigen::Vector2d(0.4, -0.3));
  EXPECT_NEAR(p.s, 0.4, 1e-12);
  EXPECT_NEAR(p.length, 2.0, 1e-12);
  EXPECT_NEAR(closest_on_polyline(T, Eigen::Vector2d(1.5, 0.7)).s, 1.7, 1e-12);
  EXPECT_TRUE(polyline_at(T, 1.25).isApprox(Eigen::Vector2d(1, 0.25)));
  EXPECT_TRUE(polyline_at(T, 5.0).isApprox(Eigen::Vector2d(1, 1)));
}

TEST(Backstepping, StepsBackFromAnObstacleOnTheStraightLineThenReachesTheGoal) {
  // The arm was dragged aside (q_start); the straight step from there towards the target
  // trajectory T = q0 -> q* passes through a box (the paper's figure): it must back off towards
  // q0, then reach q* along T without ever ending a tick in collision.
  const RobotModel model = load_urdf(kPandaUrdf);
  const Eigen::VectorXd q0 = home();
  Kinematics kin(model);
  Eigen::VectorXd q_star(7), q_start(7);
  q_star << 0.3, 0.3, 0.0, -2.0, 0.0, 2.3, 1.1;
  q_start << -0.9, 0.45, 0.0, -1.8, 0.0, 2.25, 1.1;
  const std::vector<Eigen::VectorXd> T = {q0, q_star};
  const Eigen::VectorXd q_towards = polyline_at(T, closest_on_polyline(T, q_start).s + 0.05);
  // The obstacle: a box at the hand of a configuration a third of the way from q_start towards T.
  kin.update(q_start + 0.35 * (q_towards - q_start));
  TrackedCuboid obstacle;
  obstacle.T_world_box.translation() = kin.link_pose(model.link_index("panda_hand")).translation();
  obstacle.size_m = Eigen::Vector3d(0.06, 0.06, 0.06);

  BacksteppingController controller(model, Eigen::Isometry3d::Identity(), q0);
  ASSERT_FALSE(controller.collides(q_start, &obstacle, Environment{}));
  ASSERT_TRUE(controller.collides(q_start + 0.35 * (q_towards - q_start), &obstacle, Environment{}));
  for (int i = 0; i <= 50; ++i) ASSERT_FALSE(controller.collides(q0 + i / 50.0 * (q_star - q0), &obstacle, Environment{})) << i;

  Eigen::VectorXd q = q_start;
  const double dt = 1.0 / 120.0;
  bool arrived = false;
  int collisions = 0;
  for (int tick = 0; tick < 4000 && !arrived; ++tick) {
    const MotionStep m = controller.step(q, q_star, {}, &obstacle, Environment{}, dt);
    // Never faster than the joint velocity limits allow.
    ASSERT_TRUE(((m.q_next - q).cwiseAbs().array() <= model.velocity_limits().array() * dt + 1e-12).all());
    q = m.q_next;
    arrived = m.arrived;
    collisions += controller.collides(q, &obstacle, Environment{}) ? 1 : 0;
  }
  EXPECT_TRUE(arrived);
  EXPECT_GT(controller.backsteps(), 0);
  EXPECT_EQ(collisions, 0);
}


// A carry request for the Panda at home holding a 4 x 6 x 10 cm box 5 cm beyond its TCP.
CarryRequest carry_request(const RobotModel& model, const Eigen::Vector3d& move_m) {
  const Eigen::VectorXd q0 = home();
  CarryRequest r{Kinematics(model),
                 BacksteppingController(model, Eigen::Isometry3d::Identity(), q0),
                 q0,
                 q0,
                 Eigen::Isometry3d::Identity(),
                 Eigen::Vector3d(0.04, 0.06, 0.10),
                 Eigen::Isometry3d::Identity(),
                 std::nullopt,
                 {},
                 {},
                 PoseIkConfig{},
                 0.01,
                 0.05,
                 0.005};
  r.T_tcp_object.translation() = Eigen::Vector3d(0.0, 0.0, 0.05);
  r.kinematics.update(q0);
  r.T_world_goal = r.kinematics.tcp_pose() * r.T_tcp_object;
  r.T_world_goal.translation() += move_m;
  return r;
}

TEST(CarryPlan, CarriesTheObjectOnAStraightLineToItsGoal) {
  // 20 cm up and sideways, orientation kept: the plan gets there, the object (or the TCP, whose
  // line is parallel) moving on the straight line in steps of at most 1 cm.
  const RobotModel model = load_urdf(kPandaUrdf);
  const Eigen::Vector3d move_m(0.05, 0.15, 0.12);
  CarryRequest request = carry_request(model, move_m);
  Kinematics kin(model);
  kin.update(request.q_start);
  const Eigen::Vector3d p_start = (kin.tcp_pose() * request.T_tcp_object).translation();
  const Eigen::Isometry3d T_goal = request.T_world_goal;
  const CarryPath path = plan_carry(std::move(request));
  ASSERT_TRUE(path.complete());
  EXPECT_NEAR(path.distance_m, move_m.norm(), 1e-9);
  EXPECT_GE(path.steps, static_cast<int>(std::ceil(move_m.norm() / 0.01)));
  const Eigen::Isometry3d T_tcp_object = carry_request(model, move_m).T_tcp_object;
  for (std::size_t k = 0; k < path.q.size(); ++k) {
    kin.update(path.q[k]);
    const Eigen::Isometry3d T_object = kin.tcp_pose() * T_tcp_object;
    const double s = static_cast<double>(k) / path.steps;
    EXPECT_LT((T_object.translation() - (p_start + s * move_m)).norm(), 0.005) << "step " << k;
  }
  kin.update(path.q.back());
  const Eigen::Isometry3d T_end = kin.tcp_pose() * T_tcp_object;
  EXPECT_LT((T_end.translation() - T_goal.translation()).norm(), 0.005);
  EXPECT_LT(Eigen::AngleAxisd(T_end.linear().transpose() * T_goal.linear()).angle(), 0.05);
}

TEST(CarryPlan, EndsAboveATableInTheWay) {
  // The goal lies 10 cm below a table top: the plan goes down until a link would touch the
  // table, and none of its configurations does.
  const RobotModel model = load_urdf(kPandaUrdf);
  CarryRequest request = carry_request(model, Eigen::Vector3d(0.0, 0.0, -0.3));
  const double top_z = request.T_world_goal.translation().z() + 0.1;
  Cuboid table;
  table.T_world_box.translation() = Eigen::Vector3d(0.6, 0.0, top_z - 0.05);   // clear of the base
  table.half_extents_m = Eigen::Vector3d(0.4, 0.5, 0.05);
  request.table = table;
  BacksteppingController motion(model, Eigen::Isometry3d::Identity(), home());
  const CarryPath path = plan_carry(std::move(request));
  ASSERT_FALSE(path.complete());
  ASSERT_GT(path.q.size(), 1u);
  Kinematics kin(model);
  for (const Eigen::VectorXd& q : path.q) EXPECT_FALSE(motion.collides(q, nullptr, Environment{table, {}}));
  kin.update(path.q.back());
  // It got within 3 cm of the table with the TCP (the fingertips reach 1 cm below it).
  EXPECT_LT(kin.tcp_pose().translation().z(), top_z + 0.03);
}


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
  const RobotModel model = load_urdf(kPandaUrdf);
  GraspController controller(model, Eigen::Isometry3d::Identity(), home());
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), controller.config().observer);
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

TEST(GraspController, AHandOverTakerHeadsForTheStandOffAtTheHandOverPose) {
  // The giver still lifts the bar from the table, 0.3 m from where it will present it upright.
  // The taker's grasp is one of the bar at the hand-over pose, and its arm waits at that grasp's
  // stand-off, 8 cm back along the approach axis, without starting the final approach.
  const RobotModel model = load_urdf(kPandaUrdf);
  GraspController controller(model, Eigen::Isometry3d::Identity(), home());
  GraspObserver observer(model, Eigen::Isometry3d::Identity(), home(), controller.config().observer);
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
