#include "grasp/kinematics.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>

#include "grasp_test_support.hpp"

namespace thorgrasp::grasp {
namespace {

using test_support::kPandaUrdf;
using test_support::random_q;
using test_support::random_pose;

// Rotation vector of R (axis * angle), the log map of SO(3).
Eigen::Vector3d log_so3(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.angle() * aa.axis();
}

TEST(Kinematics, LinkPosesEqualForwardKinematicsMovedToTheBase) {
  const RobotModel m = load_urdf(kPandaUrdf);
  std::mt19937_64 rng(11);
  const Eigen::Isometry3d T_world_base = random_pose(rng, 1.5);
  Kinematics kin(m, T_world_base);
  std::uniform_real_distribution<double> finger(0.0, 0.04);
  for (int trial = 0; trial < 50; ++trial) {
    const Eigen::VectorXd q = random_q(m, rng);
    const double finger_m = finger(rng);
    kin.update(q, finger_m);
    const auto T_base_link = forward_kinematics(m, q, finger_m);
    for (std::size_t l = 0; l < m.links.size(); ++l) {
      const Eigen::Isometry3d expected = T_world_base * T_base_link[l];
      const Eigen::Isometry3d& got = kin.link_pose(static_cast<int>(l));
      EXPECT_LT((got.translation() - expected.translation()).norm(), 1e-12) << m.links[l].name;
      EXPECT_LT((got.linear() - expected.linear()).norm(), 1e-12) << m.links[l].name;
    }
    EXPECT_LT((kin.tcp_pose().matrix() - (T_world_base * T_base_link[m.tcp_link]).matrix()).norm(), 1e-12);
    EXPECT_LT((kin.q() - q).norm(), 1e-15);
  }
}

// Each column of the Jacobian is the derivative of the point's position and of the link's
// orientation (as a world-frame rotation vector) with respect to one arm joint.
TEST(Kinematics, JacobianEqualsCentralFiniteDifferences) {
  const RobotModel m = load_urdf(kPandaUrdf);
  std::mt19937_64 rng(5);
  Kinematics kin(m, random_pose(rng, 1.0));
  Kinematics kin_h(m, kin.base());
  const std::vector<int> links = {m.tcp_link, m.link_index("panda_link2"), m.link_index("panda_link4"),
                                  m.link_index("panda_link7"), m.link_index("panda_hand"),
                                  m.link_index("panda_leftfinger")};
  const double h = 1e-6;
  double worst = 0.0;
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::VectorXd q = random_q(m, rng);
    kin.update(q);
    for (int link : links) {
      ASSERT_GE(link, 0);
      // A point rigidly attached to the link (its origin for the TCP).
      const Eigen::Vector3d p_link =
          link == m.tcp_link ? Eigen::Vector3d::Zero().eval() : random_pose(rng, 0.1).translation().eval();
      const Eigen::Vector3d p_world = kin.link_pose(link) * p_link;
      const Eigen::Matrix<double, 6, Eigen::Dynamic> J =
          link == m.tcp_link ? kin.tcp_jacobian() : kin.jacobian(link, p_world);
      ASSERT_EQ(J.cols(), m.dof());
      for (int i = 0; i < m.dof(); ++i) {
        Eigen::VectorXd qp = q, qm = q;
        qp[i] += h;
        qm[i] -= h;
        kin_h.update(qp);
        const Eigen::Isometry3d Tp = kin_h.link_pose(link);
        kin_h.update(qm);
        const Eigen::Isometry3d Tm = kin_h.link_pose(link);
        const Eigen::Vector3d v_fd = (Tp * p_link - Tm * p_link) / (2 * h);
        const Eigen::Vector3d w_fd = log_so3(Tp.linear() * Tm.linear().transpose()) / (2 * h);
        const double err = std::max((J.col(i).head<3>() - v_fd).norm(), (J.col(i).tail<3>() - w_fd).norm());
        worst = std::max(worst, err);
        EXPECT_LT(err, 1e-6) << m.links[link].name << " joint " << i;
      }
    }
  }
  RecordProperty("worst_column_error", std::to_string(worst));
}

// Joint i moves panda_link(k) exactly when i < k; later joints leave its pose unchanged and give
// zero Jacobian columns.
TEST(Kinematics, JointsAfterALinkDoNotMoveIt) {
  const RobotModel m = load_urdf(kPandaUrdf);
  std::mt19937_64 rng(9);
  Kinematics kin(m, random_pose(rng, 1.0));
  Kinematics kin_moved(m, kin.base());
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd q = random_q(m, rng);
    kin.update(q);
    for (int k = 0; k <= 7; ++k) {
      const int link = m.link_index("panda_link" + std::to_string(k));
      ASSERT_GE(link, 0);
      const Eigen::Vector3d p_world = kin.link_pose(link) * Eigen::Vector3d(0.05, -0.03, 0.02);
      const auto J = kin.jacobian(link, p_world);
      for (int i = 0; i < m.dof(); ++i) {
        EXPECT_EQ(kin.moves(i, link), i < k) << "joint " << i << " link " << k;
        if (i < k) {
          EXPECT_GT(J.col(i).tail<3>().norm(), 0.999) << "joint " << i << " link " << k;  // unit axis
          continue;
        }
        EXPECT_EQ(J.col(i).norm(), 0.0) << "joint " << i << " link " << k;
        Eigen::VectorXd q_moved = q;
        q_moved[i] += 0.3;
        kin_moved.update(q_moved);
        EXPECT_LT((kin_moved.link_pose(link).matrix() - kin.link_pose(link).matrix()).norm(), 1e-14);
      }
    }
    // Every arm joint moves the fingers; the fingers' prismatic joints are not in q.
    for (int i = 0; i < m.dof(); ++i) EXPECT_TRUE(kin.moves(i, m.link_index("panda_rightfinger")));
  }
}

// The projected linear Jacobian used for distance gradients equals n^T J_linear.
TEST(Kinematics, LinearProjectionEqualsNormalTimesLinearJacobian) {
  const RobotModel m = load_urdf(kPandaUrdf);
  std::mt19937_64 rng(21);
  Kinematics kin(m, random_pose(rng, 1.0));
  Eigen::MatrixXd rows = Eigen::MatrixXd::Zero(3, m.dof());  // written one row at a time, as a stacked Jacobian
  for (int trial = 0; trial < 50; ++trial) {
    kin.update(random_q(m, rng));
    const int link = std::uniform_int_distribution<int>(1, static_cast<int>(m.links.size()) - 1)(rng);
    const Eigen::Vector3d p_world = kin.link_pose(link) * random_pose(rng, 0.1).translation();
    const Eigen::Vector3d n_world = random_pose(rng, 1.0).linear().col(0);
    kin.linear_projection(link, p_world, n_world, rows.row(1));
    const Eigen::RowVectorXd expected = n_world.transpose() * kin.jacobian(link, p_world).topRows<3>();
    EXPECT_LT((rows.row(1) - expected).norm(), 1e-13) << m.links[link].name;
    EXPECT_EQ(rows.row(0).norm() + rows.row(2).norm(), 0.0);
  }
}

TEST(Kinematics, RejectsAConfigurationOfTheWrongSize) {
  const RobotModel m = load_urdf(kPandaUrdf);
  Kinematics kin(m);
  EXPECT_THROW(kin.update(Eigen::VectorXd::Zero(6)), std::invalid_argument);
}

}  // namespace
}  // namespace thorgrasp::grasp
