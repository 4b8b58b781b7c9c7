// The carry plan: straight lines of the held object to its goal, stopping above a table in the way.
#include "grasp/carry_plan.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "grasp/backstepping.hpp"
#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using namespace test_support;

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
  for (const Eigen::VectorXd& q : path.q) EXPECT_FALSE(motion.collides(q, nullptr, Environment{table, {}, {}}));
  kin.update(path.q.back());
  // It got within 3 cm of the table with the TCP (the fingertips reach 1 cm below it).
  EXPECT_LT(kin.tcp_pose().translation().z(), top_z + 0.03);
}

}  // namespace
}  // namespace thorgrasp::grasp
