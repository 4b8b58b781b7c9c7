#include "grasp/robot_model.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <fstream>
#include <random>

#include "grasp/convex_hull.hpp"
#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using test_support::kPandaUrdf;
using test_support::random_q;

// The Panda's modified (Craig) DH chain, written independently of the URDF.
Eigen::Isometry3d dh_flange(const Eigen::VectorXd& q) {
  const double a[7] = {0, 0, 0, 0.0825, -0.0825, 0, 0.088};
  const double d[7] = {0.333, 0, 0.316, 0, 0.384, 0, 0};
  const double alpha[7] = {0, -M_PI / 2, M_PI / 2, M_PI / 2, -M_PI / 2, M_PI / 2, M_PI / 2};
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int i = 0; i < 7; ++i) {
    T = T * Eigen::AngleAxisd(alpha[i], Eigen::Vector3d::UnitX()) * Eigen::Translation3d(a[i], 0, 0) *
        Eigen::AngleAxisd(q[i], Eigen::Vector3d::UnitZ()) * Eigen::Translation3d(0, 0, d[i]);
  }
  return T * Eigen::Translation3d(0, 0, 0.107);
}

TEST(RobotModel, PandaHasSevenArmJointsWithDatasheetLimits) {
  const RobotModel m = load_urdf(kPandaUrdf);
  ASSERT_EQ(m.dof(), 7);
  ASSERT_EQ(m.finger_joints.size(), 2u);
  EXPECT_NEAR(m.upper_limits()[3], -0.0698, 1e-12);
  EXPECT_NEAR(m.lower_limits()[5], -0.0175, 1e-12);
  EXPECT_NEAR(m.velocity_limits()[6], 2.61, 1e-12);
  EXPECT_NEAR(m.effort_limits()[0], 87.0, 1e-12);
  EXPECT_NEAR(m.effort_limits()[4], 12.0, 1e-12);
  EXPECT_EQ(m.links[m.tcp_link].name, "panda_hand_tcp");
  EXPECT_GE(m.joints[m.finger_joints[1]].mimic_of, 0);
}

TEST(RobotModel, ForwardKinematicsEqualsDhChainAtRandomConfigurations) {
  const RobotModel m = load_urdf(kPandaUrdf);
  const int flange = m.link_index("panda_link8");
  const int hand = m.link_index("panda_hand");
  ASSERT_GE(flange, 0);
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const Eigen::VectorXd q = random_q(m, rng);
    const auto T = forward_kinematics(m, q);
    const Eigen::Isometry3d T_dh = dh_flange(q);
    EXPECT_LT((T[flange].translation() - T_dh.translation()).norm(), 1e-9);
    EXPECT_LT((T[flange].linear() - T_dh.linear()).norm(), 1e-9);
    // TCP: hand turned -45 deg about the flange z, 0.1034 m along the hand z.
    const Eigen::Isometry3d T_tcp = T_dh * Eigen::AngleAxisd(-M_PI / 4, Eigen::Vector3d::UnitZ()) *
                                    Eigen::Translation3d(0, 0, 0.1034);
    EXPECT_LT((T[m.tcp_link].translation() - T_tcp.translation()).norm(), 1e-9);
    EXPECT_LT((T[hand].linear() - T_tcp.linear()).norm(), 1e-9);
  }
}

TEST(RobotModel, FingersOpenSymmetricallyAlongTheHandY) {
  const RobotModel m = load_urdf(kPandaUrdf);
  const Eigen::VectorXd q = Eigen::VectorXd::Zero(7);
  const auto T = forward_kinematics(m, q, 0.03);
  const Eigen::Isometry3d T_hand_left = T[m.link_index("panda_hand")].inverse() * T[m.link_index("panda_leftfinger")];
  const Eigen::Isometry3d T_hand_right = T[m.link_index("panda_hand")].inverse() * T[m.link_index("panda_rightfinger")];
  EXPECT_NEAR(T_hand_left.translation().y(), 0.03, 1e-12);
  EXPECT_NEAR(T_hand_right.translation().y(), -0.03, 1e-12);
  EXPECT_NEAR(T_hand_left.translation().z(), 0.0584, 1e-12);
}

// Gravity torques are the gradient of the potential energy: tau_hold = dV/dq.
TEST(RobotModel, GravityTorquesEqualPotentialEnergyGradient) {
  const RobotModel m = load_urdf(kPandaUrdf);
  const Eigen::Vector3d g(0, 0, -9.81);
  auto potential = [&](const Eigen::VectorXd& q) {
    const auto T = forward_kinematics(m, q);
    double V = 0.0;
    for (std::size_t l = 0; l < m.links.size(); ++l) V -= m.links[l].mass_kg * g.dot(T[l] * m.links[l].com_m);
    return V;
  };
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = random_q(m, rng);
    const Eigen::VectorXd tau = gravity_torques(m, q, g);
    for (int i = 0; i < 7; ++i) {
      const double h = 1e-6;
      Eigen::VectorXd qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      EXPECT_NEAR(tau[i], (potential(qp) - potential(qm)) / (2 * h), 1e-5) << "joint " << i;
    }
  }
}

// A 2 x 4 x 6 cm box as an ASCII STL, corners at +-(1, 2, 3) cm.
void write_box_stl(const std::filesystem::path& file) {
  std::ofstream out(file);
  out << "solid box\n";
  const double h[3] = {0.01, 0.02, 0.03};
  for (int axis = 0; axis < 3; ++axis) {
    for (int sign : {-1, 1}) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      double quad[4][3];
      const int su[4] = {-1, 1, 1, -1}, sv[4] = {-1, -1, 1, 1};
      for (int k = 0; k < 4; ++k) {
        quad[k][axis] = sign * h[axis];
        quad[k][u] = su[k] * h[u];
        quad[k][v] = sv[k] * h[v];
      }
      for (const auto& tri : {std::array<int, 3>{0, 1, 2}, std::array<int, 3>{0, 2, 3}}) {
        out << "facet normal 0 0 0\nouter loop\n";
        for (int k : tri) out << "vertex " << quad[k][0] << " " << quad[k][1] << " " << quad[k][2] << "\n";
        out << "endloop\nendfacet\n";
      }
    }
  }
  out << "endsolid box\n";
}

std::string one_joint_urdf(const std::string& collision_mesh, const std::string& tip = "tip") {
  return R"(<?xml version="1.0"?>
<robot name="r">
  <link name="base"><visual><geometry><mesh filename="package://my_description/meshes/link.stl" scale="0.001 0.001 0.001"/></geometry></visual>
    <collision><geometry><mesh filename=")" + collision_mesh + R"(" scale="1 2 1"/></geometry></collision></link>
  <link name=")" + tip + R"("/>
  <joint name="j" type="revolute"><parent link="base"/><child link=")" + tip + R"("/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
</robot>)";
}

TEST(RobotModel, AcceptsMeshGeometryWithPackageUrlsAndHullsItsCollisionMeshes) {
  const auto dir = std::filesystem::temp_directory_path() / "thorgrasp_urdf_mesh_test";
  std::filesystem::create_directories(dir / "my_description/meshes");
  write_box_stl(dir / "my_description/meshes/link.stl");
  std::ofstream(dir / "my_description/robot.urdf") << one_joint_urdf("meshes/link.stl");
  UrdfOptions options;
  options.tcp_link = "tip";
  const RobotModel m = load_urdf(dir / "my_description/robot.urdf", options);
  ASSERT_EQ(m.links[0].visuals.size(), 1u);
  EXPECT_EQ(m.links[0].visuals[0].kind, Geometry::Kind::Mesh);
  EXPECT_TRUE(std::filesystem::equivalent(m.links[0].visuals[0].mesh_file, dir / "my_description/meshes/link.stl"));
  EXPECT_NEAR(m.links[0].visuals[0].mesh_scale.x(), 0.001, 1e-15);
  EXPECT_TRUE(m.links[0].visuals[0].hulls.empty()) << "visual meshes need no hull";
  // The collision mesh: one part, the box scaled 2x along y: its eight corners and six faces.
  const Geometry& collision = m.links[0].collisions[0];
  ASSERT_EQ(collision.kind, Geometry::Kind::Mesh);
  ASSERT_EQ(collision.hulls.size(), 1u);
  const ConvexHull& hull = *collision.hulls[0];
  EXPECT_EQ(hull.vertices.size(), 8u);
  EXPECT_EQ(hull.face_normals.size(), 6u);
  EXPECT_DOUBLE_EQ(hull.outside_m, 0.0);
  for (const Eigen::Vector3d& v : hull.vertices) {
    EXPECT_NEAR(std::abs(v.x()), 0.01, 1e-7);
    EXPECT_NEAR(std::abs(v.y()), 0.04, 1e-7);
    EXPECT_NEAR(std::abs(v.z()), 0.03, 1e-7);
  }
  EXPECT_EQ(m.links[m.tcp_link].name, "tip");
}

TEST(RobotModel, PackagePathsAreSearchedBeforeTheUrdfsFolder) {
  const auto dir = std::filesystem::temp_directory_path() / "thorgrasp_urdf_package_path_test";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir / "robot");
  std::filesystem::create_directories(dir / "elsewhere/my_description/meshes");
  write_box_stl(dir / "elsewhere/my_description/meshes/link.stl");
  std::ofstream(dir / "robot/robot.urdf") << one_joint_urdf("package://my_description/meshes/link.stl");
  UrdfOptions options;
  options.tcp_link = "tip";
  EXPECT_THROW(load_urdf(dir / "robot/robot.urdf", options), RobotModelError) << "not found without the package path";
  options.package_paths = {dir / "elsewhere"};
  const RobotModel m = load_urdf(dir / "robot/robot.urdf", options);
  EXPECT_TRUE(std::filesystem::equivalent(m.links[0].collisions[0].mesh_file, dir / "elsewhere/my_description/meshes/link.stl"));
  options.package_paths = {dir / "elsewhere/my_description"};  // a folder that is the package itself
  EXPECT_NO_THROW(load_urdf(dir / "robot/robot.urdf", options));
}

TEST(RobotModel, TheTcpIsTheNamedLinkOrAUsualNameElseRefused) {
  const auto dir = std::filesystem::temp_directory_path() / "thorgrasp_urdf_tcp_test";
  std::filesystem::create_directories(dir / "my_description/meshes");
  write_box_stl(dir / "my_description/meshes/link.stl");
  std::ofstream(dir / "my_description/grasptarget.urdf") << one_joint_urdf("meshes/link.stl", "panda_grasptarget");
  EXPECT_EQ(load_urdf(dir / "my_description/grasptarget.urdf").links[1].name, "panda_grasptarget");
  EXPECT_EQ(load_urdf(dir / "my_description/grasptarget.urdf").tcp_link, 1);
  std::ofstream(dir / "my_description/tip.urdf") << one_joint_urdf("meshes/link.stl", "tip");
  try {
    load_urdf(dir / "my_description/tip.urdf");
    FAIL() << "expected RobotModelError";
  } catch (const RobotModelError& e) {
    EXPECT_NE(std::string(e.what()).find("tcp_link"), std::string::npos) << e.what();
  }
  UrdfOptions options;
  options.tcp_link = "no_such_link";
  try {
    load_urdf(dir / "my_description/tip.urdf", options);
    FAIL() << "expected RobotModelError";
  } catch (const RobotModelError& e) {
    EXPECT_NE(std::string(e.what()).find("no_such_link"), std::string::npos) << e.what();
  }
}

TEST(RobotModel, ATcpOffsetIsAFixedFrameOnTheTcpLink) {
  UrdfOptions options;
  options.T_link_tcp = Eigen::Translation3d(0.01, -0.02, 0.05) * Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ());
  const RobotModel plain = load_urdf(kPandaUrdf);
  const RobotModel offset = load_urdf(kPandaUrdf, options);
  EXPECT_EQ(offset.links.size(), plain.links.size() + 1);
  EXPECT_EQ(offset.links[offset.tcp_link].name, "panda_hand_tcp_offset");
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd q = random_q(plain, rng);
    const Eigen::Isometry3d expected = forward_kinematics(plain, q)[plain.tcp_link] * options.T_link_tcp;
    EXPECT_LT((forward_kinematics(offset, q)[offset.tcp_link].matrix() - expected.matrix()).norm(), 1e-12);
  }
}

TEST(RobotModel, TheOpeningIsTheSumOfTheFingerJointLimits) {
  // The Panda: finger_joint1 up to 0.04 m, finger_joint2 mimics it one to one.
  const RobotModel m = load_urdf(kPandaUrdf);
  ASSERT_EQ(m.finger_joints.size(), 2u);
  EXPECT_DOUBLE_EQ(m.max_opening_m, 0.08);
}

TEST(RobotModel, MissingMeshNamesTheFile) {
  const auto dir = std::filesystem::temp_directory_path() / "thorgrasp_urdf_missing_mesh";
  std::filesystem::create_directories(dir);
  std::ofstream(dir / "robot.urdf") << R"(<?xml version="1.0"?>
<robot name="r"><link name="base"><visual><geometry><mesh filename="nothere.obj"/></geometry></visual></link></robot>)";
  try {
    load_urdf(dir / "robot.urdf");
    FAIL() << "expected RobotModelError";
  } catch (const RobotModelError& e) {
    EXPECT_NE(std::string(e.what()).find("nothere.obj"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace thorgrasp::grasp
