#pragma once
// `thorgrasp stress`: many seeded episodes of one scene, each in its own child process
// (`thorgrasp run ... --summary`), and the aggregate of their summaries.

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "app/metrics.hpp"

namespace thorgrasp::app {

/// What `thorgrasp stress` was asked to run and where to write it.
struct StressOptions {
  int episodes = 1;                              ///< seeds first_seed .. first_seed + episodes - 1
  std::uint64_t first_seed = 1;                  ///< seed of the first episode
  int jobs = 2;                                  ///< child processes at a time
  std::filesystem::path out = "stress";          ///< output folder: summary.json, episodes.csv, episodes/, videos/
  bool randomize = true;                         ///< pass --randomize to every episode
  std::optional<double> duration_s;              ///< overrides the scene's episode length
  bool video_failures = false;                   ///< re-run each failed seed with --video into out/videos/
  double episode_timeout_s = 0.0;                ///< wall seconds before a child is killed (0: no limit)
  bool progress = true;                          ///< progress lines on stderr
  std::filesystem::path binary = "/proc/self/exe";  ///< the thorgrasp executable the children run
};

/// The run as a whole, for the aggregate's header.
struct StressRunInfo {
  std::string scene;             ///< the scene file as given
  std::uint64_t first_seed = 1;  ///< seed of the first episode
  bool randomized = true;        ///< the episodes sampled the scene's random ranges
  double wall_s = 0.0;           ///< wall time of the whole stress run
};

/// How one child episode ended, as the parent saw it.
struct EpisodeRecord {
  std::uint64_t seed = 0;                 ///< the episode's seed
  std::string summary_file;               ///< the child's summary, relative to the output folder
  std::optional<nlohmann::json> summary;  ///< its parsed content; empty when the child crashed or wrote none
  int exit_code = 0;                      ///< the child's exit code; 128 + signal when a signal ended it
  std::string crash;                      ///< why it counts as crashed ("" when it did not)
  std::optional<std::string> video;       ///< the failure re-run's video, relative to the output folder
};

/// The aggregate summary.json of the episodes: a pure function of the records (no I/O).
/// An episode without a summary, or whose child exited non-zero, counts as failure "crashed".
nlohmann::json aggregate_stress(const StressRunInfo& info, const std::vector<EpisodeRecord>& episodes);

/// episodes.csv: a header and one row per entry of the aggregate's per_episode.
std::string stress_csv(const nlohmann::json& aggregate);


/// Loads the scene as written and, when randomizing, once per seed of the run (the random ranges
/// sampled as the episodes will draw them), so that scene errors surface before any episode starts.
/// Throws SceneError naming the file and the JSON pointer (and, for a sample, the seed).
void validate_stress_scene(const std::filesystem::path& scene_file, const StressOptions& options);

/// Runs the episodes, writes out/summary.json and out/episodes.csv, returns the aggregate.
/// Call validate_stress_scene first. Throws std::runtime_error when the run itself
/// fails (a child cannot be started, an output cannot be written).
nlohmann::json run_stress(const std::filesystem::path& scene_file, const StressOptions& options);

}  // namespace thorgrasp::app
