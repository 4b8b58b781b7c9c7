// Benchmarks of the 6-DoF tracking's point-cloud stages: both G-ICP backends on the same box view
// pair, and the voxel filter on a dense view.

#include <benchmark/benchmark.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <numbers>
#include <random>

#include "app/bench.hpp"
#include "app/metrics.hpp"
#include "perception/point_cloud.hpp"
#include "perception/registration.hpp"

namespace thorgrasp::app {
namespace {

using perception::PointCloud;
using perception::Pose;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kSpacingM = 0.0015;       // surface sampling: an RGB-D camera's pixel footprint at ~0.9 m
constexpr double kNoiseM = 0.001;          // depth noise
constexpr double kLeafM = 0.005;           // the tracker's voxel filter
constexpr double kDenseSpacingM = 0.0009;  // the voxel filter's input: ~20k points

// The faces of a 0.05 x 0.05 x 0.15 m box (object frame, centred) that face a viewer at `eye_world`,
// sampled on a jittered grid of `spacing_m`, placed in the world at T_world_object, with isotropic
// Gaussian noise of `noise_m`
PointCloud box_view(const Pose& T_world_object, const Eigen::Vector3d& eye_world, double spacing_m, double noise_m,
                    std::mt19937_64& rng) {
  const Eigen::Vector3d size_m(0.05, 0.05, 0.15);
  const Eigen::Vector3d eye_object = T_world_object.inverse() * eye_world;
  std::uniform_real_distribution<double> jitter(0.0, spacing_m);
  std::normal_distribution<double> gauss(0.0, 1.0);
  PointCloud world;
  for (int axis = 0; axis < 3; ++axis) {
    const int u = (axis + 1) % 3, v = (axis + 2) % 3;
    for (const double side : {-1.0, 1.0}) {
      if (side * (eye_object[axis] - side * 0.5 * size_m[axis]) <= 0.0) continue;  // face turned away
      const double u0 = jitter(rng), v0 = jitter(rng);
      for (double a = -0.5 * size_m[u] + u0; a < 0.5 * size_m[u]; a += spacing_m) {
        for (double b = -0.5 * size_m[v] + v0; b < 0.5 * size_m[v]; b += spacing_m) {
          Eigen::Vector3d p;
          p[axis] = side * 0.5 * size_m[axis];
          p[u] = a;
          p[v] = b;
          world.push_back(T_world_object * p + noise_m * Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng)));
        }
      }
    }
  }
  return world;
}

// A tracking problem of the benchmarks: a template seen at the last pose and a view after the
// box turned 5 degrees about a random axis and moved 1 cm in a random direction, both sampled with
// their own noise and voxel-filtered (~1.25k points); `seed` draws the motion and the noise
struct BoxPair {
  PointCloud template_object;
  PointCloud observed_world;
  Pose T_world_true;
  Pose guess;
};
BoxPair box_pair(std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  const auto random_direction = [&] {
    Eigen::Vector3d d;
    do d = Eigen::Vector3d(gauss(rng), gauss(rng), gauss(rng));
    while (d.norm() < 1e-6);
    return Eigen::Vector3d(d.normalized());
  };
  BoxPair pair;
  pair.guess = Eigen::Translation3d(0.45, -0.1, 0.78) * Eigen::AngleAxisd(30.0 * kDeg, Eigen::Vector3d::UnitZ());
  const Eigen::Vector3d moved_m = 0.01 * random_direction();
  const Eigen::Vector3d axis = random_direction();
  pair.T_world_true = Eigen::Translation3d(moved_m) * pair.guess * Eigen::AngleAxisd(5.0 * kDeg, axis);
  const Eigen::Vector3d eye_world = pair.guess * Eigen::Vector3d(0.45, 0.3, 0.4);
  for (const Eigen::Vector3d& p : perception::voxel_filter(box_view(pair.guess, eye_world, kSpacingM, kNoiseM, rng), kLeafM)) {
    pair.template_object.push_back(pair.guess.inverse() * p);
  }
  pair.observed_world = perception::voxel_filter(box_view(pair.T_world_true, eye_world, kSpacingM, kNoiseM, rng), kLeafM);
  return pair;
}

// One backend aligning the pair; counters: GICP iterations, errors against the truth, cloud sizes
void bench_backend(benchmark::State& state, std::unique_ptr<perception::Registration> registration) {
  const BoxPair pair = box_pair(1);
  registration->set_template(pair.template_object);
  perception::RegistrationResult result;
  for (auto _ : state) {
    result = registration->align(pair.observed_world, pair.guess);
    benchmark::DoNotOptimize(result);
  }
  state.counters["iterations"] = result.iterations;
  state.counters["error_deg"] =
      perception::rotation_angle_rad(result.T_world_template.linear(), pair.T_world_true.linear()) / kDeg;
  state.counters["error_mm"] = 1e3 * (result.T_world_template.translation() - pair.T_world_true.translation()).norm();
  state.counters["points"] = static_cast<double>(pair.observed_world.size());
  state.counters["template_points"] = static_cast<double>(pair.template_object.size());
}

}  // namespace

nlohmann::json registration_comparison(int pairs, int repetitions) {
  // Every backend on the same pairs (seeds 1..pairs): each pair aligned `repetitions` times, the
  // time of each alignment and the error of the last kept
  struct Figures {
    std::vector<double> ms, iterations, error_mm, error_deg;
  };
  Figures fast, both_ways, pcl;
  std::size_t points = 0, template_points = 0;
  const auto measure = [&](Figures& f, perception::Registration& registration, const BoxPair& pair) {
    registration.set_template(pair.template_object);
    perception::RegistrationResult result;
    for (int r = 0; r < repetitions; ++r) {
      const auto start = std::chrono::steady_clock::now();
      result = registration.align(pair.observed_world, pair.guess);
      f.ms.push_back(ms_since(start));
    }
    f.iterations.push_back(result.iterations);
    f.error_mm.push_back(1e3 * (result.T_world_template.translation() - pair.T_world_true.translation()).norm());
    f.error_deg.push_back(perception::rotation_angle_rad(result.T_world_template.linear(), pair.T_world_true.linear()) / kDeg);
  };
  const std::unique_ptr<perception::Registration> ours = perception::make_fast_gicp();
  perception::RegistrationSetting both_ways_setting;
  both_ways_setting.pair_both_ways = true;
  const std::unique_ptr<perception::Registration> ours_both_ways = perception::make_fast_gicp(both_ways_setting);
  const std::unique_ptr<perception::Registration> reference = perception::make_pcl_gicp();
  for (int i = 0; i < pairs; ++i) {
    const BoxPair pair = box_pair(static_cast<std::uint64_t>(i) + 1);
    points += pair.observed_world.size();
    template_points += pair.template_object.size();
    measure(fast, *ours, pair);
    measure(both_ways, *ours_both_ways, pair);
    measure(pcl, *reference, pair);
  }
  const auto figures = [](const Figures& f) {
    return nlohmann::json{{"ms_median", percentile(f.ms, 0.5)},
                          {"iterations_median", percentile(f.iterations, 0.5)},
                          {"error_mm", percentile(f.error_mm, 0.5)},
                          {"error_mm_p95", percentile(f.error_mm, 0.95)},
                          {"error_deg", percentile(f.error_deg, 0.5)},
                          {"error_deg_p95", percentile(f.error_deg, 0.95)}};
  };
  nlohmann::json out;
  out["fast_gicp"] = figures(fast);
  out["fast_gicp_both_ways"] = figures(both_ways);  // the fast backend with pair_both_ways
  out["pcl_gicp"] = figures(pcl);
  out["pairs"] = pairs;
  out["points_mean"] = static_cast<double>(points) / std::max(pairs, 1);
  out["template_points_mean"] = static_cast<double>(template_points) / std::max(pairs, 1);
  out["speedup"] = out["pcl_gicp"]["ms_median"].get<double>() / out["fast_gicp"]["ms_median"].get<double>();
  out["speedup_both_ways"] = out["pcl_gicp"]["ms_median"].get<double>() / out["fast_gicp_both_ways"]["ms_median"].get<double>();
  return out;
}

void register_registration_benchmarks() {
  // The two G-ICP backends on the same ~1.2k-point box view pair (5 deg + 1 cm off, seed 1)
  benchmark::RegisterBenchmark("registration/fast_gicp", [](benchmark::State& state) {
    bench_backend(state, perception::make_fast_gicp());
  })->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("registration/pcl_gicp", [](benchmark::State& state) {
    bench_backend(state, perception::make_pcl_gicp());
  })->Unit(benchmark::kMillisecond);

  // The voxel filter on a dense (~20k-point) view of the box, 5 mm leaf
  benchmark::RegisterBenchmark("registration/voxel_filter", [](benchmark::State& state) {
    std::mt19937_64 rng(2);
    const Pose T_world_box = Eigen::Translation3d(0.45, -0.1, 0.78) * Eigen::AngleAxisd(30.0 * kDeg, Eigen::Vector3d::UnitZ());
    const PointCloud dense = box_view(T_world_box, T_world_box * Eigen::Vector3d(0.45, 0.3, 0.4), kDenseSpacingM, kNoiseM, rng);
    std::size_t kept = 0;
    for (auto _ : state) {
      const PointCloud filtered = perception::voxel_filter(dense, kLeafM);
      kept = filtered.size();
      benchmark::DoNotOptimize(filtered.data());
    }
    state.counters["points_in"] = static_cast<double>(dense.size());
    state.counters["points_out"] = static_cast<double>(kept);
  })->Unit(benchmark::kMillisecond);
}

}  // namespace thorgrasp::app
