// Physics of the simulated world: motors, perturbation actors, triggers, ground truth.
#include "physics/world.hpp"

#include <gtest/gtest.h>

#include <array>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "app/scene.hpp"
#include "physics/perturbation.hpp"
#include "physics/renderer.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::physics {
namespace {

const std::filesystem::path kPandaUrdf = std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/panda/panda.urdf";
const std::vector<double> kHome = {0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785};

WorldSpec scene_with_panda() {
  WorldSpec scene;
  scene.file = "inline-test-scene.json";
  RobotSpec robot;
  robot.name = "panda";
  robot.urdf_file = kPandaUrdf;
  robot.q_home_rad = kHome;
  robot.motor_max_torque_nm = {12, 12, 12, 12, 4, 4, 4};
  scene.robots.push_back(robot);
  return scene;
}

ObjectSpec pringles_can(const Eigen::Vector3d& position) {
  ObjectSpec can;
  can.name = "can";
  can.shape.kind = ShapeSpec::Kind::Cylinder;
  can.shape.radius_m = 0.037;
  can.shape.height_m = 0.23;
  can.mass_kg = 0.2;
  can.T_world_object = Eigen::Translation3d(position) * Eigen::Isometry3d::Identity();
  return can;
}

void run_for(World& world, double seconds) {
  const auto steps = static_cast<int>(std::lround(seconds / world.dt_s()));
  for (int i = 0; i < steps; ++i) world.step();
}

TEST(MinJerk, BoundaryValuesAndSymmetry) {
  EXPECT_DOUBLE_EQ(min_jerk(0.0), 0.0);
  EXPECT_DOUBLE_EQ(min_jerk(1.0), 1.0);
  EXPECT_DOUBLE_EQ(min_jerk(0.5), 0.5);
  EXPECT_NEAR(min_jerk(0.3) + min_jerk(0.7), 1.0, 1e-12);
  // Zero velocity at both ends (finite difference), peak velocity 1.875 at the middle.
  EXPECT_NEAR((min_jerk(1e-6) - min_jerk(0.0)) / 1e-6, 0.0, 1e-6);
  EXPECT_NEAR((min_jerk(0.5 + 1e-6) - min_jerk(0.5 - 1e-6)) / 2e-6, 1.875, 1e-6);
}

TEST(World, MotorsHoldHomeConfigurationUnderGravity) {
  World world(scene_with_panda());
  const RobotState start = world.robot_state(0);
  run_for(world, 3.0);
  const RobotState end = world.robot_state(0);
  EXPECT_LT((end.q_rad - start.q_rad).cwiseAbs().maxCoeff(), 2e-3);
  EXPECT_LT((end.T_world_tcp.translation() - start.T_world_tcp.translation()).norm(), 2e-3);
  EXPECT_LT(end.dq_radps.cwiseAbs().maxCoeff(), 1e-2);
}

TEST(World, RobotTracksCommandedJointTargetsWithinVelocityLimits) {
  World world(scene_with_panda());
  Eigen::VectorXd target = Eigen::Map<const Eigen::VectorXd>(kHome.data(), 7);
  target[0] += 0.5;
  target[3] += 0.3;
  world.command(0, RobotCommand{target, 0.08});
  double max_speed = 0.0;
  for (int i = 0; i < 480; ++i) {
    world.step();
    max_speed = std::max(max_speed, world.robot_state(0).dq_radps.cwiseAbs().maxCoeff());
  }
  EXPECT_LT((world.robot_state(0).q_rad - target).cwiseAbs().maxCoeff(), 5e-3);
  EXPECT_LE(max_speed, 2.175 * 1.05);
}

TEST(World, ObjectRestingOnTableIsSupportedByItsWeight) {
  WorldSpec scene = scene_with_panda();
  scene.objects.push_back(pringles_can({0.5, 0.0, 0.115}));
  World world(scene);
  run_for(world, 1.0);
  EXPECT_NEAR(world.object_pose(0).translation().z(), 0.115, 2e-3);
  double normal_force = 0.0;
  for (const Contact& c : world.contacts()) {
    if ((c.a == "can" && c.b == "table") || (c.a == "table" && c.b == "can")) normal_force += c.normal_force_n;
  }
  EXPECT_NEAR(normal_force, 0.2 * 9.81, 0.1 * 0.2 * 9.81);
  EXPECT_FALSE(world.held_object(0).has_value());
}

TEST(World, MeshObjectRestsOnItsConvexHullAtTheMeshHeight) {
  WorldSpec scene = scene_with_panda();
  ObjectSpec can = pringles_can({0.5, 0.0, 0.115});
  can.shape.kind = ShapeSpec::Kind::Mesh;
  can.shape.mesh_file = std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/objects/pringles_can.obj";
  scene.objects.push_back(can);
  World world(scene);
  run_for(world, 1.0);
  // The mesh spans z in [-0.115, 0.115] about its origin: the hull neither sinks nor floats.
  EXPECT_NEAR(world.object_pose(0).translation().z(), 0.115, 2e-3);
  EXPECT_LT((world.object_pose(0).translation().head<2>() - Eigen::Vector2d(0.5, 0.0)).norm(), 1e-3);
}

TEST(ReachBelowOrigin, PrimitivesExactlyAndMeshesByTheirLowestVertex) {
  const Eigen::Matrix3d upright = Eigen::Matrix3d::Identity();
  const Eigen::Matrix3d lying = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  const Eigen::Matrix3d tilted = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 1, 0).normalized()).toRotationMatrix();
  ShapeSpec box = ShapeSpec::box({0.1, 0.2, 0.3});
  EXPECT_NEAR(reach_below_origin(box, upright), 0.15, 1e-12);
  EXPECT_NEAR(reach_below_origin(box, lying), 0.10, 1e-12);
  // A turned box reaches down with its lowest corner: the largest -z over the 8 corners.
  double corner = 0.0;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d p(c & 1 ? 0.05 : -0.05, c & 2 ? 0.1 : -0.1, c & 4 ? 0.15 : -0.15);
    corner = std::max(corner, -(tilted * p).z());
  }
  EXPECT_NEAR(reach_below_origin(box, tilted), corner, 1e-12);
  const ObjectSpec can = pringles_can({0, 0, 0});
  EXPECT_NEAR(reach_below_origin(can.shape, upright), 0.115, 1e-12);
  EXPECT_NEAR(reach_below_origin(can.shape, lying), 0.037, 1e-12);
  ShapeSpec mesh;
  mesh.kind = ShapeSpec::Kind::Mesh;
  mesh.mesh_file = std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/objects/yellow_cuboid.obj";
  mesh.mesh_scale = 0.8;
  EXPECT_NEAR(reach_below_origin(mesh, upright), 0.8 * 0.075, 1e-6);  // 0.05 x 0.05 x 0.15 m, centred
  EXPECT_NEAR(reach_below_origin(mesh, lying), 0.8 * 0.025, 1e-6);
}

TEST(World, AnObjectPlacedByItsReachRestsWhereItWasPut) {
  // The scaled can, its origin reach_below_origin above the table: it neither falls nor is pushed up.
  WorldSpec scene = scene_with_panda();
  ObjectSpec can = pringles_can({0.5, 0.0, 0.0});
  can.shape.kind = ShapeSpec::Kind::Mesh;
  can.shape.mesh_file = std::filesystem::path(THORGRASP_SOURCE_DIR) / "assets/objects/pringles_can.obj";
  can.shape.mesh_scale = 0.85;
  can.T_world_object.translation().z() = scene.table.top_z_m + reach_below_origin(can.shape, can.T_world_object.linear());
  const double z0 = can.T_world_object.translation().z();
  scene.objects.push_back(can);
  World world(scene);
  run_for(world, 1.0);
  // Within the 2 mm of the other resting tests: Bullet pads a convex hull by its collision margin.
  EXPECT_NEAR(world.object_pose(0).translation().z(), z0, 2e-3);
  EXPECT_LT((world.object_pose(0).translation().head<2>() - Eigen::Vector2d(0.5, 0.0)).norm(), 1e-3);
}

TEST(World, PushMovesTheCanByAboutThePushPath) {
  WorldSpec scene = scene_with_panda();
  scene.objects.push_back(pringles_can({0.5, 0.1, 0.115}));
  PushObject push;
  push.object = "can";
  push.direction = {0.0, -1.0, 0.0};
  push.distance_m = 0.1;
  push.speed_mps = 0.25;
  push.height_m = -0.07;  // low on the can, so that it slides rather than tips
  scene.perturbations.push_back(PerturbationSpec{"push", Trigger::at_time(0.5), push});
  World world(scene);
  run_for(world, 4.0);
  ASSERT_EQ(world.events()[0].status, EventState::Status::Done);
  EXPECT_NEAR(world.events()[0].start_s, 0.5, world.dt_s());
  const Eigen::Isometry3d T = world.object_pose(0);
  EXPECT_NEAR(T.translation().y() - 0.1, -0.1, 0.015);
  EXPECT_NEAR(T.translation().x(), 0.5, 0.01);
  EXPECT_GT(T.linear().col(2).z(), std::cos(5.0 * M_PI / 180.0));  // still upright
}

TEST(World, ASignalTriggerStartsItsEventOnTheStepItIsRaisedFor) {
  // A Signal trigger (the episode raises it, e.g. when a controller enters "close"): the push waits
  // until it is raised and starts on the next step.
  WorldSpec scene = scene_with_panda();
  scene.objects.push_back(pringles_can({0.5, 0.1, 0.115}));
  PushObject push;
  push.object = "can";
  push.direction = {0.0, -1.0, 0.0};
  push.distance_m = 0.05;
  push.speed_mps = 0.25;
  Trigger signal;
  signal.kind = Trigger::Kind::Signal;
  scene.perturbations.push_back(PerturbationSpec{"shove", signal, push});
  World world(scene);
  run_for(world, 1.0);
  EXPECT_EQ(world.events()[0].status, EventState::Status::Waiting);
  const double raised_s = world.time_s();
  world.raise(0);
  run_for(world, 0.1);
  ASSERT_NE(world.events()[0].status, EventState::Status::Waiting);
  EXPECT_NEAR(world.events()[0].start_s, raised_s, world.dt_s() + 1e-9);
}

TEST(World, DisplaceArmMovesTheLinkByAboutTheDisplacementAndTheArmReturns) {
  WorldSpec scene = scene_with_panda();
  DisplaceArm drag;
  drag.robot = "panda";
  drag.link = "panda_link4";
  drag.displacement_m = {0.0, 0.15, 0.0};
  drag.move_s = 1.0;
  drag.hold_s = 1.0;
  scene.perturbations.push_back(PerturbationSpec{"drag", Trigger::at_time(0.2), drag});
  World world(scene);
  const int link4 = world.robot_description(0).link_index("panda_link4");
  const Eigen::Vector3d p0 = world.link_poses(0)[link4].translation();
  const Eigen::VectorXd q0 = world.robot_state(0).q_rad;
  run_for(world, 2.1);  // the end of the hold
  ASSERT_EQ(world.events()[0].status, EventState::Status::Active);
  const Eigen::Vector3d moved = world.link_poses(0)[link4].translation() - p0;
  EXPECT_NEAR(moved.y(), 0.15, 0.035);  // the arm yields against its motors: ~3 cm behind the hand
  EXPECT_LT(std::abs(moved.x()) + std::abs(moved.z()), 0.04);
  run_for(world, 4.0);  // released: the motors bring the arm back
  EXPECT_EQ(world.events()[0].status, EventState::Status::Done);
  EXPECT_LT((world.link_poses(0)[link4].translation() - p0).norm(), 3e-3);
  EXPECT_LT((world.robot_state(0).q_rad - q0).cwiseAbs().maxCoeff(), 5e-3);
}

TEST(World, MoveObjectCarriesTheObjectToTheGoalPose) {
  WorldSpec scene = scene_with_panda();
  scene.objects.push_back(pringles_can({0.5, 0.1, 0.115}));
  MoveObject move;
  move.object = "can";
  move.T_world_goal = Eigen::Translation3d(0.55, -0.1, 0.115) * Eigen::AngleAxisd(0.6, Eigen::Vector3d::UnitZ());
  move.duration_s = 2.0;
  scene.perturbations.push_back(PerturbationSpec{"move", Trigger::at_time(0.1), move});
  World world(scene);
  run_for(world, 3.5);
  EXPECT_EQ(world.events()[0].status, EventState::Status::Done);
  const Eigen::Isometry3d T = world.object_pose(0);
  EXPECT_LT((T.translation() - move.T_world_goal.translation()).norm(), 0.01);
  EXPECT_LT(perception::rotation_angle_rad(T.linear(), move.T_world_goal.linear()), 3.0 * M_PI / 180.0);
}

// A box lying on the table, dragged by its top centre.
WorldSpec scene_with_box() {
  WorldSpec scene = scene_with_panda();
  ObjectSpec box;
  box.name = "box";
  box.shape = ShapeSpec::box({0.06, 0.06, 0.06});
  box.mass_kg = 0.2;
  box.T_world_object = Eigen::Translation3d(0.5, 0.2, 0.03) * Eigen::Isometry3d::Identity();
  scene.objects.push_back(box);
  return scene;
}

DragBody drag_of_box(const std::vector<DragBody::Target>& path, double duration_s) {
  DragBody drag;
  drag.object = "box";
  drag.grab_m = {0.0, 0.0, 0.03};  // the top face's centre
  drag.path = path;
  drag.duration_s = duration_s;
  return drag;
}

TEST(Drag, PullsTheGrabPointToTheTargetWithABoundedForceAndLetsGo) {
  // The target jumps 0.2 m along x, on the table: the spring (40 N at most) pulls the box there
  // against friction; the force never exceeds the bound; after duration_s the drag ends.
  WorldSpec scene = scene_with_box();
  const Eigen::Vector3d top(0.5, 0.2, 0.06), target(0.7, 0.2, 0.06);
  scene.perturbations.push_back(PerturbationSpec{"drag", Trigger::at_time(0.1), drag_of_box({{0.0, top}, {0.2, target}}, 2.0)});
  World world(scene);
  double max_force = 0.0;
  for (int i = 0; i < 240 * 2; ++i) {
    world.step();
    max_force = std::max(max_force, world.events()[0].force_n.norm());
  }
  ASSERT_EQ(world.events()[0].status, EventState::Status::Active);
  const Eigen::Vector3d grab = world.object_pose(0) * Eigen::Vector3d(0.0, 0.0, 0.03);
  EXPECT_LT((grab - target).norm(), 0.01);  // friction and weight against 1000 N/m: a few mm
  EXPECT_LE(max_force, 40.0 + 1e-9);
  EXPECT_GT(max_force, 39.0);  // the 0.2 m jump saturates it
  run_for(world, 0.2);
  EXPECT_EQ(world.events()[0].status, EventState::Status::Done);
  EXPECT_TRUE(world.events()[0].force_n.isZero());
}

TEST(Drag, OneAddedAndExtendedWhileTheWorldRunsIsTheScriptedOne) {
  // What the viewer does, tick by tick: add the drag now, append each new target at the time it
  // comes, set its duration at the release. The world that had the same drag scripted from the
  // start is bit-identical.
  const Eigen::Vector3d top(0.5, 0.2, 0.06);
  const std::vector<DragBody::Target> path = {{0.0, top}, {0.1, top + Eigen::Vector3d(0.05, 0, 0)},
                                              {0.25, top + Eigen::Vector3d(0.1, 0.05, 0.02)}, {0.4, top + Eigen::Vector3d(0.12, 0.1, 0.0)}};
  const double start_s = 100.0 / 240.0, duration_s = 150.0 / 240.0;

  WorldSpec scripted_scene = scene_with_box();
  scripted_scene.perturbations.push_back(PerturbationSpec{"drag", Trigger::at_time(start_s), drag_of_box(path, duration_s)});
  World scripted(scripted_scene);

  World live(scene_with_box());
  std::optional<std::size_t> event;
  std::size_t next = 1;
  for (int i = 0; i < 240 * 2; ++i) {
    const double t = live.time_s();
    if (!event && t + 1e-9 >= start_s) {
      event = live.add_perturbation(PerturbationSpec{"drag", Trigger::at_time(t), drag_of_box({path[0]}, 10.0)});
    }
    if (event) {
      PerturbationSpec p = live.scene().perturbations[*event];
      DragBody& drag = std::get<DragBody>(p.action);
      if (next < path.size() && t - start_s + 1e-9 >= path[next].t_s) drag.path.push_back({t - start_s, path[next++].position_m});
      if (t - start_s + 1e-9 >= duration_s) drag.duration_s = duration_s;
      live.update_perturbation(*event, p);
    }
    live.step();
    scripted.step();
  }
  EXPECT_EQ(live.events().back().status, EventState::Status::Done);
  EXPECT_GT((scripted.object_pose(0).translation() - Eigen::Vector3d(0.5, 0.2, 0.03)).norm(), 0.08);  // it was dragged
  EXPECT_TRUE(live.object_pose(0).isApprox(scripted.object_pose(0), 0.0)) << "live\n"
      << live.object_pose(0).matrix() << "\nscripted\n" << scripted.object_pose(0).matrix();
}

TEST(Drag, PullsARobotLinkAsDisplaceArmDoes) {
  WorldSpec scene = scene_with_panda();
  DragBody drag = DragBody::for_link();
  drag.robot = "panda";
  drag.link = "panda_link4";
  World probe(scene);
  const int link4 = probe.robot_description(0).link_index("panda_link4");
  const Eigen::Vector3d p0 = probe.link_poses(0)[link4].translation();
  drag.path = {{0.0, p0}, {0.3, p0 + Eigen::Vector3d(0.0, 0.15, 0.0)}};
  drag.duration_s = 2.0;
  scene.perturbations.push_back(PerturbationSpec{"drag", Trigger::at_time(0.1), drag});
  World world(scene);
  run_for(world, 2.0);
  const Eigen::Vector3d moved = world.link_poses(0)[link4].translation() - p0;
  EXPECT_NEAR(moved.y(), 0.15, 0.04);  // the arm yields against its motors, a few cm behind the hand
  EXPECT_LT(std::abs(moved.x()) + std::abs(moved.z()), 0.05);
}

TEST(World, PerturbationsAddedWhileRunningAreChecked) {
  World world(scene_with_box());
  EXPECT_THROW(world.add_perturbation(PerturbationSpec{"d", Trigger::at_time(0.0), DragBody()}), std::invalid_argument);  // no target
  DragBody drag = drag_of_box({{0.0, Eigen::Vector3d::Zero()}}, 1.0);
  drag.object = "nothing";
  EXPECT_THROW(world.add_perturbation(PerturbationSpec{"d", Trigger::at_time(0.0), drag}), std::invalid_argument);
  drag = DragBody::for_link();
  drag.robot = "panda";
  drag.link = "panda_link42";
  drag.path = {{0.0, Eigen::Vector3d::Zero()}};
  EXPECT_THROW(world.add_perturbation(PerturbationSpec{"d", Trigger::at_time(0.0), drag}), std::invalid_argument);
  const std::size_t added = world.add_perturbation(PerturbationSpec{"d", Trigger::at_time(0.0), drag_of_box({{0.0, Eigen::Vector3d::Zero()}}, 1.0)});
  EXPECT_EQ(added, 0u);
  EXPECT_THROW(world.add_perturbation(PerturbationSpec{"d", Trigger::at_time(0.0), drag_of_box({{0.0, Eigen::Vector3d::Zero()}}, 1.0)}),
               std::invalid_argument);  // the name is taken
  EXPECT_THROW(world.update_perturbation(added, PerturbationSpec{"d", Trigger::at_time(0.0), Occluder()}), std::invalid_argument);
}

TEST(World, TcpWithinTriggerFiresWhenTheGripperComesClose) {
  WorldSpec scene = scene_with_panda();
  World probe(scene);
  const Eigen::Vector3d tcp0 = probe.robot_state(0).T_world_tcp.translation();
  // A can under the home TCP; the arm is driven down towards it by a joint target.
  scene.objects.push_back(pringles_can({tcp0.x(), tcp0.y(), 0.115}));
  Occluder occluder;
  occluder.waypoints_m = {{0.3, 0.5, 0.5}, {0.3, 0.6, 0.5}};
  scene.perturbations.push_back(
      PerturbationSpec{"when_close", Trigger::tcp_within("panda", "can", 0.35), occluder});
  World world(scene);
  Eigen::VectorXd target = world.robot_state(0).q_rad;
  target[1] += 0.6;  // shoulder forward: the TCP moves down and out
  world.command(0, RobotCommand{target, 0.08});
  double distance_at_start = -1.0;
  for (int i = 0; i < 720 && distance_at_start < 0.0; ++i) {
    world.step();
    if (world.events()[0].status != EventState::Status::Waiting) {
      distance_at_start = (world.robot_state(0).T_world_tcp.translation() - world.object_pose(0).translation()).norm();
    }
  }
  ASSERT_GT(distance_at_start, 0.0) << "the trigger never fired";
  EXPECT_LT(distance_at_start, 0.35);
  EXPECT_GT(distance_at_start, 0.33);  // fired on the step the distance crossed, not later
}

TEST(World, NonCollidingOccluderLeavesObjectsAlone) {
  WorldSpec scene = scene_with_panda();
  scene.objects.push_back(pringles_can({0.5, 0.0, 0.115}));
  Occluder occluder;
  occluder.waypoints_m = {{0.5, 0.0, 0.6}, {0.5, 0.0, 0.115}, {0.5, 0.0, 0.6}};
  occluder.segment_s = 0.5;
  scene.perturbations.push_back(PerturbationSpec{"occ", Trigger::at_time(0.0), occluder});
  World world(scene);
  run_for(world, 0.5);
  ASSERT_EQ(world.proxies().size(), 1u);
  EXPECT_LT((world.proxies()[0].T_world_body.translation() - Eigen::Vector3d(0.5, 0.0, 0.115)).norm(), 1e-3);
  run_for(world, 1.0);
  EXPECT_LT((world.object_pose(0).translation() - Eigen::Vector3d(0.5, 0.0, 0.115)).norm(), 2e-3);
  EXPECT_EQ(world.events()[0].status, EventState::Status::Done);
}


TEST(World, ClosingGripperHoldsABoxAndReportsItsWidth) {
  // Weightless, so that the box floats between the open fingers while they close.
  WorldSpec scene = scene_with_panda();
  scene.physics.gravity_mps2 = Eigen::Vector3d::Zero();
  World probe(scene);
  const Eigen::Isometry3d T_tcp = probe.robot_state(0).T_world_tcp;
  ObjectSpec box;
  box.name = "box";
  box.shape = ShapeSpec::box({0.05, 0.05, 0.05});
  box.mass_kg = 0.1;
  box.T_world_object = T_tcp;
  scene.objects.push_back(box);
  World world(scene);
  EXPECT_FALSE(world.held_object(0).has_value());
  world.command(0, RobotCommand{world.robot_state(0).q_rad, 0.0});
  run_for(world, 1.5);
  ASSERT_TRUE(world.held_object(0).has_value());
  EXPECT_EQ(*world.held_object(0), 0u);
  EXPECT_NEAR(world.robot_state(0).gripper_width_m, 0.05, 0.003);
  // The fingers are geared: the box stays centred between them.
  const Eigen::Vector3d offset = world.robot_state(0).T_world_tcp.inverse() * world.object_pose(0).translation();
  EXPECT_LT(std::abs(offset.y()), 0.003);
}

TEST(World, AGripperClosedOnABoxOpensAtItsFingerSpeedAtOnce) {
  // Closed on a 5 cm box for a second (the command, 0, lies 2.5 cm inside the box per finger),
  // then told to open: the fingers leave the box at once, each at the gripper's 0.05 m/s, so
  // 0.2 s later the width is 5 cm + 2 x 0.05 m/s x 0.2 s = 7 cm.
  WorldSpec scene = scene_with_panda();
  scene.physics.gravity_mps2 = Eigen::Vector3d::Zero();
  World probe(scene);
  ObjectSpec box;
  box.name = "box";
  box.shape = ShapeSpec::box({0.05, 0.05, 0.05});
  box.mass_kg = 0.1;
  box.T_world_object = probe.robot_state(0).T_world_tcp;
  scene.objects.push_back(box);
  World world(scene);
  const Eigen::VectorXd q = world.robot_state(0).q_rad;
  world.command(0, RobotCommand{q, 0.0});
  run_for(world, 1.5);
  const double closed_m = world.robot_state(0).gripper_width_m;
  ASSERT_NEAR(closed_m, 0.05, 0.003);
  world.command(0, RobotCommand{q, 0.08});
  run_for(world, 0.2);
  EXPECT_NEAR(world.robot_state(0).gripper_width_m, closed_m + 2.0 * 0.05 * 0.2, 0.005);
}

TEST(World, TwoRobotsStandWhereTheirBasesArePlaced) {
  WorldSpec scene = scene_with_panda();
  RobotSpec second = scene.robots[0];
  second.name = "panda2";
  second.T_world_base = Eigen::Translation3d(1.0, 0.0, 0.0) * Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ());
  scene.robots.push_back(second);
  World world(scene);
  run_for(world, 0.5);
  ASSERT_EQ(world.robot_count(), 2u);
  const Eigen::Vector3d tcp1 = world.robot_state(0).T_world_tcp.translation();
  const Eigen::Vector3d tcp2 = world.robot_state(1).T_world_tcp.translation();
  // Mirror images about x = 0.5: same height, x symmetric.
  EXPECT_NEAR(tcp1.x() + tcp2.x(), 1.0, 2e-3);
  EXPECT_NEAR(tcp1.z(), tcp2.z(), 2e-3);
}

// The shipped scenes do what their descriptions say.
TEST(ShippedScenes, DisplaceArmDragsTheElbowSidewaysAndTheArmComesBack) {
  const app::Scene scene = app::load_scene(std::filesystem::path(THORGRASP_SOURCE_DIR) / "scenes/displace_arm.json");
  World world(scene);
  const auto& drag = std::get<DisplaceArm>(scene.perturbations[0].action);
  const int link = world.robot_description(0).link_index(drag.link);
  const Eigen::Vector3d p0 = world.link_poses(0)[link] * drag.offset_m;
  const double t_hold_end = scene.perturbations[0].trigger.at_s + drag.move_s + drag.hold_s;
  run_for(world, t_hold_end - 0.05);
  const Eigen::Vector3d moved = world.link_poses(0)[link] * drag.offset_m - p0;
  EXPECT_GT(moved.dot(drag.displacement_m.normalized()), 0.75 * drag.displacement_m.norm());
  run_for(world, scene.duration_s - world.time_s());
  EXPECT_LT((world.link_poses(0)[link] * drag.offset_m - p0).norm(), 5e-3);
}

TEST(ShippedScenes, PringlesPushMovesTheCanSidewaysAndItStaysUpright) {
  const app::Scene scene = app::load_scene(std::filesystem::path(THORGRASP_SOURCE_DIR) / "scenes/pringles_push.json");
  World world(scene);
  const auto& push = std::get<PushObject>(scene.perturbations[0].action);
  run_for(world, scene.duration_s);
  const Eigen::Vector3d moved = world.object_pose(0).translation() - scene.objects[0].T_world_object.translation();
  EXPECT_NEAR(moved.dot(push.direction.normalized()), push.distance_m, 0.02);
  EXPECT_GT(world.object_pose(0).linear().col(2).z(), std::cos(5.0 * M_PI / 180.0));
}


// ---- Robot visuals ----

// A robot whose base shows a mesh of two boxes in two materials (an OBJ and its .mtl), with or
// without a URDF colour, rendered from above.
enum class Paint { OwnMaterials, UrdfColour, Texture };
cv::Mat render_two_material_robot(Paint paint) {
  const bool urdf_colour = paint == Paint::UrdfColour;
  const auto dir = std::filesystem::temp_directory_path() / ("thorgrasp_visual_materials_" + std::to_string(static_cast<int>(paint)));
  std::filesystem::create_directories(dir);
  // Texture: the first material white with a green image (the renderer multiplies the two).
  cv::imwrite((dir / "green.png").string(), cv::Mat(8, 8, CV_8UC3, cv::Scalar(20, 230, 20)));
  std::ofstream(dir / "two.mtl") << (paint == Paint::Texture ? "newmtl red\nKd 1 1 1\nmap_Kd green.png\n" : "newmtl red\nKd 0.9 0.05 0.05\n")
                                 << "newmtl blue\nKd 0.05 0.05 0.9\n";
  std::ofstream obj(dir / "two.obj");
  obj << "mtllib two.mtl\n";
  for (int b = 0; b < 2; ++b) {
    const double x0 = b == 0 ? -0.25 : 0.05, x1 = x0 + 0.2;
    obj << "o box" << b << "\nusemtl " << (b == 0 ? "red" : "blue") << "\n";
    for (int i = 0; i < 8; ++i) obj << "v " << (i & 1 ? x1 : x0) << " " << (i & 2 ? 0.1 : -0.1) << " " << (i & 4 ? 1.1 : 0.9) << "\n";
    const int o = 8 * b;
    for (const auto& f : {std::array<int, 4>{1, 3, 4, 2}, {5, 6, 8, 7}, {1, 2, 6, 5}, {3, 7, 8, 4}, {1, 5, 7, 3}, {2, 4, 8, 6}}) {
      obj << "f " << f[0] + o << " " << f[1] + o << " " << f[2] + o << "\nf " << f[0] + o << " " << f[2] + o << " " << f[3] + o << "\n";
    }
  }
  obj.close();
  const std::string material = urdf_colour ? R"(<material name="green"><color rgba="0.05 0.9 0.05 1"/></material>)" : "";
  std::ofstream(dir / "robot.urdf") << R"(<?xml version="1.0"?><robot name="r">
    <link name="base"><visual><geometry><mesh filename="two.obj"/></geometry>)" << material << R"(</visual></link>
    <link name="l1"><inertial><mass value="0.1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link>
    <link name="panda_hand_tcp"/>
    <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
    <joint name="t" type="fixed"><parent link="l1"/><child link="panda_hand_tcp"/></joint></robot>)";
  WorldSpec scene;
  scene.file = "inline-test-scene.json";
  RobotSpec robot;
  robot.name = "r";
  robot.urdf_file = dir / "robot.urdf";
  robot.q_home_rad = {0.0};
  robot.motor_max_torque_nm = {5.0};
  scene.robots.push_back(robot);
  World world(scene);
  Renderer renderer;
  WorldView view(renderer, world);
  perception::CameraModel camera;
  camera.K = {500.0, 500.0, 320.0, 240.0, 640, 480};
  camera.T_world_cam = perception::look_at(Eigen::Vector3d(0.0, 0.0, 2.5), Eigen::Vector3d(0.0, 0.0, 1.0), Eigen::Vector3d::UnitY());
  return view.render_clean(camera, world).frame.rgb;
}

int count_pixels(const cv::Mat& bgr, int channel) {
  int n = 0;
  for (int r = 0; r < bgr.rows; ++r) {
    for (int c = 0; c < bgr.cols; ++c) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(r, c);
      bool dominant = p[channel] > 120;
      for (int k = 0; k < 3; ++k) dominant = dominant && (k == channel || p[k] < p[channel] / 2);
      n += dominant;
    }
  }
  return n;
}

TEST(WorldView, AVisualMeshWithoutAUrdfColourShowsItsOwnMaterials) {
  // Each box covers about 0.2 x 0.2 m at 1.4 m, some 70 x 70 px: both colours show, in their own
  // halves of the image; with a URDF colour the whole mesh takes it.
  const cv::Mat own = render_two_material_robot(Paint::OwnMaterials);
  const int red = count_pixels(own, 2), blue = count_pixels(own, 0);
  EXPECT_GT(red, 2000);
  EXPECT_GT(blue, 2000);
  EXPECT_EQ(count_pixels(own.colRange(0, 320), 0), 0) << "blue is the box at +x, right in the image";
  const cv::Mat painted = render_two_material_robot(Paint::UrdfColour);
  EXPECT_EQ(count_pixels(painted, 2) + count_pixels(painted, 0), 0);
  EXPECT_GT(count_pixels(painted, 1), red + blue - 500);
  // The first material's diffuse texture: its box green instead of red, the blue box unchanged.
  const cv::Mat textured = render_two_material_robot(Paint::Texture);
  EXPECT_EQ(count_pixels(textured, 2), 0);
  EXPECT_GT(count_pixels(textured.colRange(0, 320), 1), red - 500);
  EXPECT_NEAR(count_pixels(textured, 0), blue, 50);
}

}  // namespace
}  // namespace thorgrasp::physics
