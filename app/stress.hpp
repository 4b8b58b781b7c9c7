#pragma once
// `thorgrasp stress`: many seeded episodes of one scene, each in its own child process
// (`thorgrasp run ... --summary`), and the aggregate of their summaries.

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "app/metrics.hpp"

namespace thorgrasp::app {

/// A share of a campaign's episodes: episode index i (seed first_seed + i) belongs to shard
/// i % count. `--shard K/N` on the command line; a Slurm array task runs one.
struct Shard {
  int index = 0;
  int count = 1;
  bool operator==(const Shard&) const = default;
};
/// "K/N" with 0 <= K < N. Throws std::invalid_argument.
Shard parse_shard(const std::string& text);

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
  bool resume = false;           ///< keep the episodes `out` holds of the same campaign; run the others
  std::optional<Shard> shard;    ///< run only this share of the episodes
};

/// The identity of a campaign (out/campaign.json): the scene (path and content), the build (the
/// children's executable) and the settings that decide the episodes. A resume must find the same;
/// shards merge when all but `shard` agree.
nlohmann::json campaign_identity(const std::filesystem::path& scene_file, const StressOptions& options);

/// The Wilson score interval (95 %) of a success rate: [low, high]; [0, 1] for no trials.
std::pair<double, double> wilson95(int successes, int trials);

/// The run as a whole, for the aggregate's header.
struct StressRunInfo {
  std::string scene;             ///< the scene file as given
  std::uint64_t first_seed = 1;  ///< seed of the first episode
  bool randomized = true;        ///< the episodes sampled the scene's random ranges
  double wall_s = 0.0;           ///< wall time of the whole stress run
  double episodes_per_minute = 0.0;  ///< episodes this run simulated per minute of its wall time
  std::optional<Shard> shard;    ///< the share it ran, when not the whole campaign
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

/// Runs the episodes, writes out/campaign.json, out/summary.json and out/episodes.csv, returns the
/// aggregate. Each episode's record is written as it ends, atomically: its summary
/// (episodes/seed_K.json, by the child) or, for a crash, episodes/seed_K.crash.json. With
/// options.resume the records already there are kept (those of episodes killed from outside are
/// run again). Call validate_stress_scene first. Throws std::invalid_argument when `out` holds
/// another campaign and std::runtime_error when the run itself fails (a child cannot be started,
/// an output cannot be written).
nlohmann::json run_stress(const std::filesystem::path& scene_file, const StressOptions& options);

/// `thorgrasp merge`: the shard folders of one campaign combined into `out` (their records copied,
/// campaign.json, summary.json, episodes.csv), as the campaign run in one piece would have written
/// them, apart from the wall times. Throws std::invalid_argument naming the folder and what differs
/// for shards of different campaigns, a shard missing or run twice, or an episode without a record.
nlohmann::json merge_campaigns(const std::vector<std::filesystem::path>& shards, const std::filesystem::path& out);

}  // namespace thorgrasp::app
