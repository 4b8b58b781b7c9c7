// The pose IK: it reaches poses of nearby configurations.
#include "grasp/ik.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using namespace test_support;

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

}  // namespace
}  // namespace thorgrasp::grasp
