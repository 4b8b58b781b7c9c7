#pragma once
// `thorgrasp bench`: throughput of each stage, measured with Google Benchmark.

#include <filesystem>
#include <optional>
#include <nlohmann/json.hpp>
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

/// Both G-ICP backends (and the fast one pairing both ways) on the same `pairs` box view pairs (the
/// registration benchmarks' problem, seeds 1..pairs: each its own 5 degree turn, 1 cm move and
/// noise), each pair aligned `repetitions` times: per backend the median ms of every alignment, the
/// median and p95 of the pose error each reaches, and the speed ratios (bench --json's `registration`).
nlohmann::json registration_comparison(int pairs, int repetitions);

/// `bench --json`: the demo scene as a user runs it (real-time factors of `run` with and without
/// video, on one core, two at once; per-stage medians; a stress campaign's episodes per minute),
/// registration and tracking against the PCL baselines; written to `out_file` and printed.
/// `duration_s` shortens every episode (default: the scene's length).
int run_bench_json(const std::filesystem::path& scene_file, const std::filesystem::path& out_file, int repetitions,
                   std::optional<double> duration_s);

/// Runs the benchmarks on a scene; `benchmark_args` are Google Benchmark flags (--benchmark_*).
int run_bench(const std::filesystem::path& scene_file, const std::vector<std::string>& benchmark_args);

}  // namespace thorgrasp::app
