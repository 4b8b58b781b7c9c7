#include "grasp/carry_plan.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "grasp/observer.hpp"

namespace thorgrasp::grasp {

namespace {

struct Planner {
  CarryRequest& r;
  Environment environment;

  bool reaches(const PoseIkResult& ik) const {
    return ik.position_error_m <= 0.5 * r.tolerance_m && ik.rotation_error_rad <= r.turn_tolerance_rad;
  }

  // A straight line from where the start holds the object to the goal pose, orientation slerped,
  // at steps of at most 1 cm and 0.05 rad, of the object's centre (object_line; the TCP follows as
  // T_world_object(s) * T_tcp_object^-1) or of the TCP; each step solved from the previous
  // configuration. The path ends before the first step that misses its pose (a joint limit, out
  // of reach) or runs the arm into the table or another robot.
  CarryPath straight(const Eigen::Isometry3d& T_world_goal, bool object_line) {
    CarryPath path;
    r.kinematics.update(r.q_start);
    const Eigen::Isometry3d T_object_tcp = object_line ? r.T_tcp_object.inverse() : Eigen::Isometry3d::Identity();
    const Eigen::Isometry3d T_start = r.kinematics.tcp_pose() * T_object_tcp.inverse();
    const Eigen::Isometry3d T_goal = object_line ? T_world_goal : T_world_goal * r.T_tcp_object.inverse();
    path.distance_m = (T_goal.translation() - T_start.translation()).norm();
    const Eigen::Quaterniond q_start(T_start.linear()), q_goal(T_goal.linear());
    path.turn_rad = q_start.angularDistance(q_goal);
    path.steps = std::clamp(static_cast<int>(std::ceil(std::max(path.distance_m / 0.01, path.turn_rad / 0.05))), 1, 200);
    path.q.push_back(r.q_start);
    for (int i = 1; i <= path.steps; ++i) {
      const double s = static_cast<double>(i) / path.steps;
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.translation() = T_start.translation() + s * (T_goal.translation() - T_start.translation());
      T.linear() = q_start.slerp(s, q_goal).toRotationMatrix();
      const PoseIkResult ik = solve_tcp_pose(r.kinematics, path.q.back(), T * T_object_tcp, r.ik);
      if (!reaches(ik) || r.motion.collides(ik.q, nullptr, environment)) break;
      path.joint_rad += (ik.q - path.q.back()).norm();
      path.q.push_back(ik.q);
    }
    return path;
  }

  // The joint-space line from the start to an IK solution of the goal (solved from the start,
  // else from home), at steps of at most 0.02 rad, as far as it is collision free.
  CarryPath joint_line(const Eigen::Isometry3d& T_world_goal) {
    CarryPath path;
    r.kinematics.update(r.q_start);
    const Eigen::Isometry3d T_start = r.kinematics.tcp_pose() * r.T_tcp_object;
    path.distance_m = (T_world_goal.translation() - T_start.translation()).norm();
    path.turn_rad = Eigen::Quaterniond(T_start.linear()).angularDistance(Eigen::Quaterniond(T_world_goal.linear()));
    path.q.push_back(r.q_start);
    PoseIkConfig ik = r.ik;
    ik.iterations = 100;
    std::optional<Eigen::VectorXd> q_goal;
    for (const Eigen::VectorXd* start : {&r.q_start, &r.q_home}) {
      const PoseIkResult result = solve_tcp_pose(r.kinematics, *start, T_world_goal * r.T_tcp_object.inverse(), ik);
      if (reaches(result)) {
        q_goal = result.q;
        break;
      }
    }
    if (!q_goal) return path;
    path.steps = std::clamp(static_cast<int>(std::ceil((*q_goal - r.q_start).norm() / 0.02)), 1, 400);
    for (int i = 1; i <= path.steps; ++i) {
      const Eigen::VectorXd q = r.q_start + (static_cast<double>(i) / path.steps) * (*q_goal - r.q_start);
      if (r.motion.collides(q, nullptr, environment)) break;
      path.joint_rad += (q - path.q.back()).norm();
      path.q.push_back(q);
    }
    return path;
  }
};

}  // namespace

CarryPath plan_carry(CarryRequest request) {
  const auto start = std::chrono::steady_clock::now();
  Planner planner{request, {request.table, {}, request.obstacles}};
  for (std::size_t i = 0; i < request.robot_collision.size(); ++i) {
    planner.environment.robots.push_back({&request.robot_collision[i], &request.robot_kinematics[i]});
  }
  std::vector<Eigen::Isometry3d> goals;
  for (const Eigen::Matrix3d& S : cuboid_symmetries(request.held_size_m, request.symmetry_tolerance_m)) {
    Eigen::Isometry3d G = request.T_world_goal;
    G.linear() = G.linear() * S;
    goals.push_back(G);
  }
  std::optional<CarryPath> best;
  for (const Eigen::Isometry3d& G : goals) {
    for (const bool object_line : {true, false}) {
      CarryPath path = planner.straight(G, object_line);
      const bool better = !best || (path.complete() && (!best->complete() || path.joint_rad < best->joint_rad)) ||
                          (!path.complete() && !best->complete() && path.q.size() > best->q.size());
      if (better) best = std::move(path);
    }
  }
  // No straight line gets there: the joint-space line to an IK solution of the goal (the object
  // then moves on an arc).
  for (const Eigen::Isometry3d& G : goals) {
    if (best->complete()) break;
    CarryPath path = planner.joint_line(G);
    if (path.complete()) best = std::move(path);
  }
  best->plan_ms = 1e3 * std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return std::move(*best);
}

}  // namespace thorgrasp::grasp
