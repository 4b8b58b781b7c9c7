// The pose IK: it reaches poses of nearby configurations; a vertical rise goes only as high as it reaches.
#include "grasp/ik.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>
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

// Whether the TCP of q holds T: within 1 mm and 0.01 rad.
::testing::AssertionResult holds(Kinematics& kin, const Eigen::VectorXd& q, const Eigen::Isometry3d& T) {
  kin.update(q);
  const double d = (kin.tcp_pose().translation() - T.translation()).norm();
  const double a = Eigen::AngleAxisd(kin.tcp_pose().linear().transpose() * T.linear()).angle();
  if (d < 1e-3 && a < 1e-2) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << d * 1000 << " mm and " << a << " rad from the pose";
}

TEST(VerticalRise, AHandAboveTheTableRisesAllTheWayInEvenSteps) {
  const RobotModel model = load_urdf(kPandaUrdf);
  Kinematics kin(model);
  kin.update(home());
  Eigen::Isometry3d T_from = kin.tcp_pose();   // pointing down
  T_from.translation() = Eigen::Vector3d(0.38, 0.0, 0.09);
  PoseIkConfig settle;
  settle.iterations = 100;
  const Eigen::VectorXd q_from = solve_tcp_pose(kin, home(), T_from, settle).q;
  ASSERT_TRUE(holds(kin, q_from, T_from));

  const std::vector<Eigen::VectorXd> rise = solve_vertical_rise(kin, q_from, T_from, 0.2, 0.02, 0.005, 0.05);
  ASSERT_EQ(rise.size(), 11U);   // q_from and ten steps of 2 cm
  EXPECT_EQ(rise.front(), q_from);
  for (std::size_t k = 0; k < rise.size(); ++k) {
    Eigen::Isometry3d T = T_from;
    T.translation().z() += 0.02 * static_cast<double>(k);
    EXPECT_TRUE(holds(kin, rise[k], T)) << "step " << k;
  }
  // No rise: q_from alone.
  EXPECT_EQ(solve_vertical_rise(kin, q_from, T_from, 0.0, 0.02, 0.005, 0.05).size(), 1U);
}

TEST(VerticalRise, TheRiseEndsBelowThePoseTheArmCannotHold) {
  // A side grasp's stand-off 38 cm in front of the base, 9 cm above the table, the hand level and
  // pointing away from the base. Raised, the wrist nears the shoulder: the elbow would have to fold
  // past its limit.
  const RobotModel model = load_urdf(kPandaUrdf);
  Kinematics kin(model);
  Eigen::Isometry3d T_from = Eigen::Isometry3d::Identity();
  T_from.linear().col(0) = -Eigen::Vector3d::UnitZ();
  T_from.linear().col(1) = Eigen::Vector3d::UnitY();
  T_from.linear().col(2) = Eigen::Vector3d::UnitX();   // the approach axis
  T_from.translation() = Eigen::Vector3d(0.38, 0.0, 0.09);
  Eigen::VectorXd q_folded(7);
  q_folded << 0.6, 0.5, 0.15, -3.0, -1.8, 1.1, 1.2;   // elbow folded, the hand low in front of the base
  PoseIkConfig settle;
  settle.iterations = 200;
  const Eigen::VectorXd q_from = solve_tcp_pose(kin, q_folded, T_from, settle).q;
  ASSERT_TRUE(holds(kin, q_from, T_from));
  Eigen::Isometry3d T_top = T_from;
  T_top.translation().z() += 0.22;
  const PoseIkResult direct = solve_tcp_pose(kin, q_from, T_top, settle);
  ASSERT_GT(direct.position_error_m + direct.rotation_error_rad, 0.01) << "the scenario must put the top out of reach";

  const std::vector<Eigen::VectorXd> rise = solve_vertical_rise(kin, q_from, T_from, 0.22, 0.02, 0.005, 0.05);
  ASSERT_GE(rise.size(), 2U) << "the first steps are in reach";
  EXPECT_LT(rise.size(), 12U) << "the rise stops short of the top";
  // Every configuration it gives holds its step's pose (tolerance 5 mm and 0.05 rad; the IK itself
  // converges far closer where it reaches).
  for (std::size_t k = 0; k < rise.size(); ++k) {
    Eigen::Isometry3d T = T_from;
    T.translation().z() += 0.02 * static_cast<double>(k);
    kin.update(rise[k]);
    EXPECT_LT((kin.tcp_pose().translation() - T.translation()).norm(), 0.005) << "step " << k;
    EXPECT_LT(Eigen::AngleAxisd(kin.tcp_pose().linear().transpose() * T.linear()).angle(), 0.05) << "step " << k;
  }
  std::printf("rose %.0f cm of 22 cm; the top's best IK: %.1f cm, %.2f rad off\n", 2.0 * (rise.size() - 1),
              100.0 * direct.position_error_m, direct.rotation_error_rad);
}

}  // namespace
}  // namespace thorgrasp::grasp
