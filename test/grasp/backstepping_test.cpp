// Backstepping along T: the closest point on a polyline, and the step back from an obstacle.
#include "grasp/backstepping.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using namespace test_support;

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

// The environment's obstacles block a step like the object does: a configuration whose hand is
// inside an obstacle collides and names it, the same configuration without the obstacle does not.
TEST(Backstepping, AnObstacleOfTheEnvironmentBlocksTheConfigurationsThatReachIt) {
  const RobotModel model = load_urdf(kPandaUrdf);
  BacksteppingController controller(model, Eigen::Isometry3d::Identity(), home());
  Kinematics kin(model);
  Eigen::VectorXd q(7);
  q << 0.3, 0.3, 0.0, -2.0, 0.0, 2.3, 1.1;
  kin.update(q);
  Environment env;
  Cuboid obstacle;
  obstacle.T_world_box.translation() = kin.link_pose(model.link_index("panda_hand")).translation();
  obstacle.half_extents_m = Eigen::Vector3d(0.03, 0.03, 0.03);
  EXPECT_FALSE(controller.collides(q, nullptr, env));
  env.obstacles.push_back(obstacle);
  EXPECT_TRUE(controller.collides(q, nullptr, env));
  // Home is far from it; the way out points away from it.
  EXPECT_FALSE(controller.collides(home(), nullptr, env));
  const Eigen::VectorXd away = controller.clearance_gradient(q, nullptr, env);
  ASSERT_GT(away.norm(), 0.0);
  const CollisionModel collision(model);
  const auto nearest_m = [&](const Eigen::VectorXd& at) {
    kin.update(at);
    double d_min = 1e9;
    for (const Distance& d : collision.distances(kin, obstacle, {0})) d_min = std::min(d_min, d.distance_m);
    return d_min;
  };
  EXPECT_GT(nearest_m(q + 1e-3 * away.normalized()), nearest_m(q));
}

}  // namespace
}  // namespace thorgrasp::grasp
