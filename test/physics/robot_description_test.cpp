// The simulator's robot and the controller's robot are two implementations from one URDF:
// physics reads it itself and computes link poses and gravity torques with Bullet's multibody;
// grasp/ reads it with its own code and its own kinematics. Over random configurations and a
// tilted, offset base the two agree to 1e-9 m, 1e-9 rad and 1e-6 N m.
#include "physics/robot_description.hpp"

#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <random>

#include "grasp/robot_model.hpp"
#include "physics/world.hpp"

namespace thorgrasp::physics {
namespace {

const std::filesystem::path kPandaUrdf = std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/panda/panda.urdf";

// A world with one Panda on a base turned and tilted away from the world axes, and no objects.
WorldSpec tilted_panda() {
  WorldSpec spec;
  spec.file = "robot_description_test";
  RobotSpec robot;
  robot.name = "panda";
  robot.urdf_file = kPandaUrdf;
  robot.T_world_base = Eigen::Translation3d(0.2, -0.3, 0.05) * Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()) *
                       Eigen::AngleAxisd(0.2, Eigen::Vector3d(1.0, 1.0, 0.0).normalized());
  robot.q_home_rad = {0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785};
  spec.robots.push_back(robot);
  return spec;
}

TEST(RobotDescription, ReadsThePandaAsTheControllerDoes) {
  // Same links in the same order, the same arm and finger joints, limits and TCP.
  const RobotDescription sim = read_robot_description(kPandaUrdf);
  const grasp::RobotModel ctl = grasp::load_urdf(kPandaUrdf);
  ASSERT_EQ(sim.links.size(), ctl.links.size());
  for (std::size_t l = 0; l < sim.links.size(); ++l) {
    EXPECT_EQ(sim.links[l].name, ctl.links[l].name);
    EXPECT_EQ(sim.links[l].mass_kg, ctl.links[l].mass_kg);
    EXPECT_EQ(sim.links[l].collisions.size(), ctl.links[l].collisions.size());
    EXPECT_EQ(sim.links[l].visuals.size(), ctl.links[l].visuals.size());
  }
  ASSERT_EQ(sim.dof(), 7);
  ASSERT_EQ(sim.dof(), ctl.dof());
  for (int i = 0; i < sim.dof(); ++i) {
    const grasp::Joint& joint = ctl.joints[ctl.arm_joints[i]];
    EXPECT_EQ(sim.arm_links[i], joint.child_link);
    EXPECT_EQ(sim.links[sim.arm_links[i]].lower, joint.lower);
    EXPECT_EQ(sim.links[sim.arm_links[i]].upper, joint.upper);
  }
  ASSERT_EQ(sim.finger_links.size(), 2u);
  EXPECT_EQ(sim.links[sim.finger_links[1]].mimics, sim.finger_links[0]);
  EXPECT_EQ(sim.links[sim.tcp_link].name, "panda_hand_tcp");
  EXPECT_EQ(sim.tcp_link, ctl.tcp_link);
}

TEST(RobotDescription, BulletLinkPosesAndGravityTorquesEqualTheControllersOwn) {
  const WorldSpec spec = tilted_panda();
  World world(spec);
  const grasp::RobotModel ctl = grasp::load_urdf(kPandaUrdf);
  // The simulator gives massless URDF frames (link8, the TCP) a gram so that Bullet can integrate
  // them; the controller's gravity model of the same bodies does the same here.
  grasp::RobotModel ctl_masses = ctl;
  for (grasp::Link& link : ctl_masses.links) link.mass_kg = std::max(link.mass_kg, 1e-3);
  const Eigen::Isometry3d& T_world_base = spec.robots[0].T_world_base;
  const Eigen::Vector3d g_base = T_world_base.linear().transpose() * Eigen::Vector3d(0.0, 0.0, -9.81);

  std::mt19937_64 rng(7);
  double worst_m = 0.0, worst_rad = 0.0, worst_nm = 0.0, largest_nm = 0.0;
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd q(7);
    for (int i = 0; i < 7; ++i) {
      q[i] = std::uniform_real_distribution<double>(ctl.lower_limits()[i], ctl.upper_limits()[i])(rng);
    }
    const double finger_m = std::uniform_real_distribution<double>(0.0, 0.04)(rng);
    world.set_joint_positions(0, q, finger_m);
    ASSERT_TRUE(world.robot_state(0).q_rad.isApprox(q, 1e-12));

    // Link poses: Bullet's multibody frames against the controller's forward kinematics.
    const std::vector<Eigen::Isometry3d> sim = world.link_poses(0);
    const std::vector<Eigen::Isometry3d> fk = grasp::forward_kinematics(ctl, q, finger_m);
    ASSERT_EQ(sim.size(), fk.size());
    for (std::size_t l = 0; l < sim.size(); ++l) {
      const Eigen::Isometry3d T = T_world_base * fk[l];
      worst_m = std::max(worst_m, (sim[l].translation() - T.translation()).norm());
      worst_rad = std::max(worst_rad, Eigen::AngleAxisd(sim[l].linear().transpose() * T.linear()).angle());
    }

    // Gravity compensation: Bullet's masses and frames against the controller's model.
    const Eigen::VectorXd tau_sim = world.gravity_torques(0);
    const Eigen::VectorXd tau_ctl = grasp::gravity_torques(ctl_masses, q, g_base, finger_m);
    worst_nm = std::max(worst_nm, (tau_sim - tau_ctl).cwiseAbs().maxCoeff());
    largest_nm = std::max(largest_nm, tau_ctl.cwiseAbs().maxCoeff());
  }
  std::printf("largest disagreement over 50 configurations: %.2g m, %.2g rad, %.2g N m (largest torque %.1f N m)\n", worst_m,
              worst_rad, worst_nm, largest_nm);
  EXPECT_LT(worst_m, 1e-9);
  EXPECT_LT(worst_rad, 1e-9);
  EXPECT_LT(worst_nm, 1e-6);
  EXPECT_GT(largest_nm, 10.0);   // the configurations load the shoulder: the comparison is not of zeros
}

TEST(RobotDescription, AMissingMeshNamesTheUrdfAndTheMesh) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path() / "thorgrasp_robot_description_test";
  std::filesystem::create_directories(dir);
  const std::filesystem::path urdf = dir / "broken.urdf";
  std::ofstream(urdf) << R"(<robot name="r"><link name="base"><visual><geometry><mesh filename="package://nowhere/m.stl"/>
                            </geometry></visual></link><link name="l1"/><joint name="j1" type="revolute"><parent link="base"/>
                            <child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>)";
  try {
    read_robot_description(urdf);
    FAIL() << "expected an error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(urdf.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("package://nowhere/m.stl"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace thorgrasp::physics
