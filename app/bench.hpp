#pragma once
// `thorgrasp bench`: throughput of each stage, measured with Google Benchmark.

#include <filesystem>
#include <string>
#include <vector>

#include "app/scene.hpp"

namespace thorgrasp::app {

/// Registers the registration benchmarks (fast GICP vs PCL's on the same clouds, voxel filter).
void register_registration_benchmarks();
/// Registers the 2D tracker benchmarks (features, Siamese track, re-detection).
void register_siamese_benchmarks();

/// Registers the grasp benchmarks (observer tick, whole control tick) for the scene's first robot.
void register_grasp_benchmarks(const Scene& scene);

/// Runs the benchmarks on a scene; `benchmark_args` are Google Benchmark flags (--benchmark_*).
int run_bench(const std::filesystem::path& scene_file, const std::vector<std::string>& benchmark_args);

}  // namespace thorgrasp::app
