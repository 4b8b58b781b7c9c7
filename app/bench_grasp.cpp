// Benchmarks of the grasp side: one observer tick and one whole control tick (observer + choice +
// pre-grasp IK + backstepping step) on a standing cuboid with the table, as in the paper scenes,
// and with 5 and 10 obstacles around it, as in the clutter scenes.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>

#include "app/bench.hpp"
#include "grasp/collision_model.hpp"
#include "grasp/grasp_controller.hpp"
#include "grasp/kinematics.hpp"
#include "app/scene.hpp"

namespace thorgrasp::app {

namespace {

// The yellow cuboid of the paper scenes standing on the table, and the table.
grasp::TrackedCuboid standing_cuboid() {
  grasp::TrackedCuboid box;
  box.T_world_box.translation() = Eigen::Vector3d(0.5, 0.05, 0.075);
  box.T_world_box.linear() = Eigen::AngleAxisd(0.35, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  box.size_m = Eigen::Vector3d(0.05, 0.05, 0.15);
  return box;
}

// The table and `obstacles` boxes (6 x 6 x 10 cm, as the clutter scenes' small neighbours) on a
// ring 15 cm around the cuboid, the first beside it towards +y.
grasp::Environment table_environment(const physics::TableSpec& spec, int obstacles = 0) {
  grasp::Environment env;
  grasp::Cuboid table;
  table.T_world_box.translation() =
      Eigen::Vector3d(spec.center_xy_m.x(), spec.center_xy_m.y(), spec.top_z_m - 0.5 * spec.size_m.z());
  table.half_extents_m = 0.5 * spec.size_m;
  env.table = table;
  const Eigen::Vector3d centre = standing_cuboid().T_world_box.translation();
  for (int i = 0; i < obstacles; ++i) {
    const double angle = M_PI / 2.0 + 2.0 * M_PI * i / std::max(obstacles, 1);
    grasp::Cuboid box;
    box.T_world_box.translation() = Eigen::Vector3d(centre.x() + 0.15 * std::cos(angle), centre.y() + 0.15 * std::sin(angle),
                                                    spec.top_z_m + 0.05);
    box.half_extents_m = Eigen::Vector3d(0.03, 0.03, 0.05);
    env.obstacles.push_back(box);
  }
  return env;
}

}  // namespace

void register_grasp_benchmarks(const Scene& scene) {
  if (scene.robots.empty()) return;
  const physics::RobotSpec robot = scene.robots.front();
  const grasp::GraspConfig config = scene.grasp;
  const physics::TableSpec table = scene.table;
  const Eigen::VectorXd q_home =
      Eigen::Map<const Eigen::VectorXd>(robot.q_home_rad.data(), static_cast<Eigen::Index>(robot.q_home_rad.size()));

  // One observer tick: N candidates each take one LM step, are re-costed and ranked.
  benchmark::RegisterBenchmark("grasp/observer_tick", [=](benchmark::State& state) {
    const grasp::RobotModel model = grasp::load_urdf(robot.urdf_file, urdf_options(robot));
    grasp::ObserverConfig observer_config = config.observer;
    observer_config.candidates = static_cast<int>(state.range(0));
    grasp::GraspObserver observer(model, robot.T_world_base, q_home, observer_config, config.motion);
    const grasp::TrackedCuboid box = standing_cuboid();
    const grasp::Environment env = table_environment(table, static_cast<int>(state.range(1)));
    for (auto _ : state) observer.update(q_home, box, env);
  })->Args({10, 0})->Args({20, 0})->Args({10, 5})->Args({10, 10})->ArgNames({"candidates", "obstacles"})->Unit(benchmark::kMicrosecond);

  // One collision query: every shape of the robot's collision model against a cuboid beside the
  // hand, at home (the observer and the controller make several per candidate and tick).
  benchmark::RegisterBenchmark("grasp/collision_query", [=](benchmark::State& state) {
    const grasp::RobotModel model = grasp::load_urdf(robot.urdf_file, urdf_options(robot));
    const grasp::CollisionModel collision(model);
    grasp::Kinematics kin(model, robot.T_world_base);
    kin.update(q_home, 0.04);
    grasp::Cuboid cuboid;
    cuboid.T_world_box.translation() = kin.tcp_pose().translation() + Eigen::Vector3d(0.08, 0.05, -0.1);
    cuboid.half_extents_m = Eigen::Vector3d(0.03, 0.04, 0.06);
    std::vector<grasp::Distance> out;
    for (auto _ : state) {
      collision.distances(kin, cuboid, {}, out);
      benchmark::DoNotOptimize(out.data());
    }
    state.counters["shapes"] = static_cast<double>(collision.shapes().size());
  })->Unit(benchmark::kMicrosecond);

  // Reading the URDF with the controllers' code, hulls of collision meshes included (the first
  // iteration computes them, later ones find them in the process's cache).
  benchmark::RegisterBenchmark("grasp/load_urdf", [=](benchmark::State& state) {
    for (auto _ : state) benchmark::DoNotOptimize(grasp::load_urdf(robot.urdf_file, urdf_options(robot)).links.size());
  })->Unit(benchmark::kMillisecond);

  // One control tick in approach: observer + candidate choice + pre-grasp IK + backstepping step,
  // with the arm following the command exactly (restarted every 2 s of control so it keeps approaching).
  benchmark::RegisterBenchmark("grasp/control_tick", [=](benchmark::State& state) {
    const grasp::RobotModel model = grasp::load_urdf(robot.urdf_file, urdf_options(robot));
    const double dt = 1.0 / config.control_rate_hz;
    auto controller = std::make_unique<grasp::GraspController>(model, robot.T_world_base, q_home, config);
    auto observer = std::make_unique<grasp::GraspObserver>(model, robot.T_world_base, q_home, config.observer, config.motion);
    grasp::GraspInput input;
    input.q = q_home;
    input.gripper_width_m = 0.08;
    input.object = standing_cuboid();
    input.environment = table_environment(table, static_cast<int>(state.range(0)));
    int ticks = 0;
    for (auto _ : state) {
      const grasp::GraspOutput out = grasp::grasp_tick(*controller, *observer, input, dt);
      input.q = out.q_target;
      input.t_s += dt;
      if (++ticks % 240 == 0) {
        state.PauseTiming();
        controller = std::make_unique<grasp::GraspController>(model, robot.T_world_base, q_home, config);
        observer = std::make_unique<grasp::GraspObserver>(model, robot.T_world_base, q_home, config.observer, config.motion);
        input.q = q_home;
        input.t_s = 0.0;
        state.ResumeTiming();
      }
    }
  })->Arg(0)->Arg(5)->Arg(10)->ArgName("obstacles")->Unit(benchmark::kMicrosecond);
}

}  // namespace thorgrasp::app
