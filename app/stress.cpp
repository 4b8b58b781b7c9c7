#include "app/stress.hpp"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <deque>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "app/output.hpp"
#include "app/scene.hpp"
#include "app/stress_report.hpp"

extern char** environ;

namespace thorgrasp::app {

namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr const char* kCrashed = "crashed";  // failure reason of an episode whose child did not finish
constexpr auto kPollInterval = std::chrono::milliseconds(50);

// The number at `pointer` in `j`, if there is one.
std::optional<double> number_at(const json& j, const char* pointer) {
  try {
    const json::json_pointer p(pointer);
    if (!j.contains(p) || !j.at(p).is_number()) return std::nullopt;
    return j.at(p).get<double>();
  } catch (const json::exception&) {
    return std::nullopt;
  }
}

json optional_json(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

// {"median", "p95", "max"} of a sample; nulls for an empty one.
json distribution(const std::vector<double>& values) {
  if (values.empty()) return {{"median", nullptr}, {"p95", nullptr}, {"max", nullptr}};
  return {{"median", percentile(values, 0.5)},
          {"p95", percentile(values, 0.95)},
          {"max", *std::max_element(values.begin(), values.end())}};
}

// {"mean", "max"} of a sample; nulls for an empty one.
json mean_max(const std::vector<double>& values) {
  if (values.empty()) return {{"mean", nullptr}, {"max", nullptr}};
  return {{"mean", std::accumulate(values.begin(), values.end(), 0.0) / static_cast<double>(values.size())},
          {"max", *std::max_element(values.begin(), values.end())}};
}

// One CSV cell: strings quoted when they need it, nulls empty, numbers round-trip.
std::string csv_cell(const json& v) {
  if (v.is_null()) return "";
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  if (!v.is_string()) return v.dump();
  const std::string s = v.get<std::string>();
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string quoted = "\"";
  for (const char c : s) quoted += (c == '"') ? std::string("\"\"") : std::string(1, c);
  return quoted + "\"";
}

std::string format_duration(double seconds) {
  const long s = std::lround(std::max(0.0, seconds));
  char text[32];
  if (s >= 3600) {
    std::snprintf(text, sizeof text, "%ldh%02ldm", s / 3600, (s / 60) % 60);
  } else {
    std::snprintf(text, sizeof text, "%ldm%02lds", s / 60, s % 60);
  }
  return text;
}

// The last non-empty line of a text file ("" when there is none).
std::string last_line(const fs::path& file) {
  std::ifstream in(file);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  return last;
}

// One child process to start: an episode, or the video re-run of a failed one.
struct Task {
  std::size_t episode;  // index into the records
  bool video_rerun;
};

struct Running {
  Task task;
  Clock::time_point start;
  fs::path summary, log;
  bool timed_out = false;
};

// Starts `binary run ...` for one task with stdout discarded and stderr into `log`; returns its pid.
pid_t spawn_episode(const StressOptions& options, const fs::path& scene_file, std::uint64_t seed,
                    const fs::path& summary, const fs::path& log, const std::optional<fs::path>& video) {
  std::vector<std::string> args = {options.binary.string(), "run", scene_file.string(), "--seed", std::to_string(seed),
                                   "--quiet", "--summary", summary.string()};
  if (options.randomize) args.push_back("--randomize");
  if (options.duration_s) {
    args.push_back("--duration");
    args.push_back(json(*options.duration_s).dump());
  }
  if (video) {  // a failure's re-run: its video and its log (the report plots its tracking error)
    args.push_back("--video");
    args.push_back(video->string());
    args.push_back("--log");
    args.push_back(fs::path(*video).replace_extension(".jsonl").string());
  }
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);

  // Redirect the child's stdout (its summary echo) and stderr (its messages).
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  pid_t pid = 0;
  const int error = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (error != 0) {
    throw std::runtime_error(options.binary.string() + ": cannot start an episode: " + std::strerror(error));
  }
  return pid;
}

// The episode's `success`, false when it is missing or not a bool.
bool summary_success(const json& summary) {
  const auto it = summary.find("success");
  return it != summary.end() && it->is_boolean() && it->get<bool>();
}


// FNV-1a (64 bit) of a file's bytes, as hex: what identifies a scene file's content and a build.
std::string fnv1a_file(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot read it to identify the campaign");
  std::uint64_t h = 1469598103934665603ull;
  char buffer[1 << 16];
  while (in.read(buffer, sizeof buffer) || in.gcount() > 0) {
    for (std::streamsize i = 0; i < in.gcount(); ++i) h = (h ^ static_cast<unsigned char>(buffer[i])) * 1099511628211ull;
  }
  char text[17];
  std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(h));
  return text;
}

// The record of an episode whose child did not finish (the child writes the summary of one that did).
fs::path crash_record(const fs::path& out, std::uint64_t seed) {
  return out / "episodes" / ("seed_" + std::to_string(seed) + ".crash.json");
}

// The episode indices of a campaign that a shard runs.
std::vector<std::size_t> shard_indices(int episodes, const std::optional<Shard>& shard) {
  std::vector<std::size_t> out;
  for (int i = 0; i < episodes; ++i) {
    if (!shard || i % shard->count == shard->index) out.push_back(static_cast<std::size_t>(i));
  }
  return out;
}

// What a folder already holds of an episode: its summary, or a crash not caused from outside.
// nullopt when the episode must run (no record, a torn one, or one killed from outside).
std::optional<EpisodeRecord> recorded(const fs::path& out, std::uint64_t seed) {
  EpisodeRecord r;
  r.seed = seed;
  r.summary_file = "episodes/seed_" + std::to_string(seed) + ".json";
  if (auto summary = read_json_file(out / r.summary_file)) {
    r.summary = std::move(summary);
  } else if (auto crash = read_json_file(crash_record(out, seed)); crash && !crash->value("interrupted", true)) {
    r.exit_code = crash->value("exit_code", -1);
    r.crash = crash->value("crash", std::string("crashed"));
  } else {
    return std::nullopt;
  }
  const fs::path video = out / "videos" / ("seed_" + std::to_string(seed) + ".mp4");
  std::error_code ignored;
  if (fs::exists(video, ignored)) r.video = fs::relative(video, out).string();
  return r;
}

// The keys of two campaign identities that differ (the scene's path and the shard aside).
std::vector<std::string> identity_differences(const json& a, const json& b) {
  std::vector<std::string> keys;
  for (const auto& [key, value] : a.items()) {
    if (key == "scene" || key == "shard") continue;
    if (!b.contains(key) || b.at(key) != value) keys.push_back(key);
  }
  for (const auto& [key, value] : b.items()) {
    if (key != "scene" && key != "shard" && !a.contains(key)) keys.push_back(key);
  }
  return keys;
}

std::string describe_differences(const json& a, const json& b, const std::vector<std::string>& keys) {
  std::string text;
  for (const std::string& key : keys) {
    text += (text.empty() ? "" : "; ") + key + " " + (a.contains(key) ? a.at(key).dump() : "absent") + " vs " +
            (b.contains(key) ? b.at(key).dump() : "absent");
  }
  return text;
}

}  // namespace

Shard parse_shard(const std::string& text) {
  Shard shard;
  char tail = 0;
  if (std::sscanf(text.c_str(), "%d/%d%c", &shard.index, &shard.count, &tail) != 2 || shard.count < 1 || shard.index < 0 ||
      shard.index >= shard.count) {
    throw std::invalid_argument("--shard: expected K/N with 0 <= K < N, got \"" + text + "\"");
  }
  return shard;
}

std::pair<double, double> wilson95(int successes, int trials) {
  if (trials <= 0) return {0.0, 1.0};
  const double z = 1.959963984540054, n = trials, p = successes / n;
  const double centre = (p + z * z / (2 * n)) / (1 + z * z / n);
  const double half = z * std::sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n);
  // No success (or no failure): the bound is exactly 0 (or 1); in floating point centre - half
  // leaves a rounding residue such as 5.6e-17
  return {successes == 0 ? 0.0 : std::max(0.0, centre - half), successes == trials ? 1.0 : std::min(1.0, centre + half)};
}

json campaign_identity(const fs::path& scene_file, const StressOptions& options) {
  return {{"scene", fs::absolute(scene_file).lexically_normal().string()},
          {"scene_fnv1a", fnv1a_file(scene_file)},
          {"build_fnv1a", fnv1a_file(options.binary)},
          {"episodes", options.episodes},
          {"first_seed", options.first_seed},
          {"randomized", options.randomize},
          {"duration_s", options.duration_s ? json(*options.duration_s) : json(nullptr)},
          {"episode_timeout_s", options.episode_timeout_s},
          {"shard", options.shard ? json{options.shard->index, options.shard->count} : json(nullptr)}};
}

json aggregate_stress(const StressRunInfo& info, const std::vector<EpisodeRecord>& episodes) {
  std::vector<const EpisodeRecord*> ordered;
  for (const EpisodeRecord& e : episodes) ordered.push_back(&e);
  std::stable_sort(ordered.begin(), ordered.end(), [](const auto* a, const auto* b) { return a->seed < b->seed; });

  int successes = 0;
  int with_collateral = 0, with_collateral_record = 0;   // episodes that moved another object; whose summary says
  int detection_once = 0, detection_scored = 0;          // first frames with every object found as one box; scored
  std::vector<std::uint64_t> collateral_seeds;
  std::map<std::string, int> failures;
  std::map<std::string, std::vector<std::uint64_t>> failure_seeds;
  std::vector<double> times_s, retries, backsteps, tracking_median_m, control_p95_ms, wall_s;
  json per_episode = json::array();
  for (const EpisodeRecord* e : ordered) {
    json row = {{"seed", e->seed}, {"summary", e->summary_file}, {"exit_code", e->exit_code}};
    const bool crashed = !e->summary || e->exit_code != 0 || !e->crash.empty();

    // A crashed episode: no metrics, failure "crashed" and why.
    if (crashed) {
      ++failures[kCrashed];
      failure_seeds[kCrashed].push_back(e->seed);
      row.update({{"success", false},
                  {"failure", kCrashed},
                  {"crash", e->crash.empty() ? "exit code " + std::to_string(e->exit_code) : e->crash},
                  {"time_to_grasp_s", nullptr},
                  {"retries", nullptr},
                  {"backsteps", nullptr},
                  {"target_lift_m", nullptr},
                  {"collateral", nullptr},
                  {"tracking_position_error_m_median", nullptr},
                  {"control_ms_per_tick_p95", nullptr},
                  {"wall_time_s", nullptr}});
      if (e->video) row["video"] = *e->video;
      per_episode.push_back(row);
      continue;
    }

    // A finished episode: its outcome and the numbers the aggregate is made of.
    const json& s = *e->summary;
    const bool success = summary_success(s);
    std::string failure;
    if (!success) {
      failure = s.contains("failure") && s.at("failure").is_string() ? s.at("failure").get<std::string>()
                : s.contains("success")                               ? "unknown"
                                                                      : "no_grasp_task";
      ++failures[failure];
      failure_seeds[failure].push_back(e->seed);
    }
    const auto time_s = success ? number_at(s, "/time_to_grasp_s") : std::nullopt;
    const auto n_retries = number_at(s, "/retries");
    const auto n_backsteps = number_at(s, "/backsteps");
    const auto tracking_m = number_at(s, "/tracking/position_error_m/median");
    const auto control_ms = number_at(s, "/control_ms_per_tick/p95");
    const auto episode_wall_s = number_at(s, "/wall_time_s");
    if (success) ++successes;
    const bool collateral = s.contains("collateral") && s.at("collateral").is_array() && !s.at("collateral").empty();
    if (s.contains("collateral")) ++with_collateral_record;
    if (collateral) {
      ++with_collateral;
      collateral_seeds.push_back(e->seed);
    }
    if (const auto once = s.find("detection"); once != s.end() && once->contains("all_found_once")) {
      ++detection_scored;
      detection_once += once->at("all_found_once").get<bool>() ? 1 : 0;
    }
    if (time_s) times_s.push_back(*time_s);
    if (n_retries) retries.push_back(*n_retries);
    if (n_backsteps) backsteps.push_back(*n_backsteps);
    if (tracking_m) tracking_median_m.push_back(*tracking_m);
    if (control_ms) control_p95_ms.push_back(*control_ms);
    if (episode_wall_s) wall_s.push_back(*episode_wall_s);
    row.update({{"success", success},
                {"failure", success ? json(nullptr) : json(failure)},
                {"time_to_grasp_s", optional_json(time_s)},
                {"retries", n_retries ? json(std::lround(*n_retries)) : json(nullptr)},
                {"backsteps", n_backsteps ? json(std::lround(*n_backsteps)) : json(nullptr)},
                {"target_lift_m", optional_json(number_at(s, "/target_lift_m"))},
                {"collateral", s.contains("collateral") ? json(s.at("collateral").size()) : json(nullptr)},
                {"tracking_position_error_m_median", optional_json(tracking_m)},
                {"control_ms_per_tick_p95", optional_json(control_ms)},
                {"wall_time_s", optional_json(episode_wall_s)}});
    if (e->video) row["video"] = *e->video;
    per_episode.push_back(row);
  }

  // The header and the distributions.
  const auto n = static_cast<int>(ordered.size());
  json failure_counts = json::object(), seeds_of = json::object();
  for (const auto& [reason, count] : failures) failure_counts[reason] = count;
  for (const auto& [reason, seeds] : failure_seeds) seeds_of[reason] = seeds;
  const auto [low, high] = wilson95(successes, n);
  const auto [collateral_low, collateral_high] = wilson95(with_collateral, with_collateral_record);
  const auto [detection_low, detection_high] = wilson95(detection_once, detection_scored);
  const json tracking = distribution(tracking_median_m);
  const json control = distribution(control_p95_ms);
  const json episode_wall = distribution(wall_s);
  return {{"scene", info.scene},
          {"episodes", n},
          {"first_seed", info.first_seed},
          {"randomized", info.randomized},
          {"successes", successes},
          {"success_rate", n > 0 ? static_cast<double>(successes) / n : 0.0},
          {"wilson95", {low, high}},
          {"failures", failure_counts},
          {"failure_seeds", seeds_of},
          {"collateral", {{"episodes", with_collateral},
                          {"rate", with_collateral_record > 0 ? static_cast<double>(with_collateral) / with_collateral_record : 0.0},
                          {"wilson95", {collateral_low, collateral_high}},
                          {"seeds", collateral_seeds}}},
          {"detection_all_found_once", {{"episodes", detection_once},
                                        {"rate", detection_scored > 0 ? static_cast<double>(detection_once) / detection_scored : 0.0},
                                        {"wilson95", {detection_low, detection_high}}}},
          {"time_to_grasp_s", distribution(times_s)},
          {"retries", mean_max(retries)},
          {"backsteps", mean_max(backsteps)},
          {"tracking_position_error_m_median", {{"median", tracking["median"]}, {"max", tracking["max"]}}},
          {"control_ms_per_tick_p95", {{"max", control["max"]}}},
          {"episode_wall_time_s", {{"median", episode_wall["median"]}, {"max", episode_wall["max"]}}},
          {"wall_s", info.wall_s},
          {"episodes_per_minute", info.episodes_per_minute},
          {"shard", info.shard ? json{info.shard->index, info.shard->count} : json(nullptr)},
          {"per_episode", per_episode}};
}

std::string stress_csv(const json& aggregate) {
  static const char* const kColumns[] = {"seed",
                                         "success",
                                         "failure",
                                         "time_to_grasp_s",
                                         "retries",
                                         "backsteps",
                                         "target_lift_m",
                                         "collateral",
                                         "tracking_position_error_m_median",
                                         "control_ms_per_tick_p95",
                                         "wall_time_s",
                                         "exit_code",
                                         "summary"};
  std::ostringstream csv;
  for (std::size_t c = 0; c < std::size(kColumns); ++c) csv << (c ? "," : "") << kColumns[c];
  csv << '\n';
  for (const json& row : aggregate.at("per_episode")) {
    for (std::size_t c = 0; c < std::size(kColumns); ++c) {
      csv << (c ? "," : "") << csv_cell(row.contains(kColumns[c]) ? row.at(kColumns[c]) : json(nullptr));
    }
    csv << '\n';
  }
  return csv.str();
}

void validate_stress_scene(const fs::path& scene_file, const StressOptions& options) {
  // The nominal scene first: its errors are the scene's, whatever the seed.
  load_scene(scene_file, options.first_seed, Randomize::No);
  if (!options.randomize) return;

  // Then every seed's sample of the random ranges, as the episodes will draw them.
  for (int i = 0; i < options.episodes; ++i) {
    const std::uint64_t seed = options.first_seed + static_cast<std::uint64_t>(i);
    load_scene(scene_file, seed, Randomize::Yes);  // errors name the drawn value and the seed
  }
}

json run_stress(const fs::path& scene_file, const StressOptions& options) {
  if (options.episodes < 1) throw std::invalid_argument("--episodes must be at least 1");
  if (options.jobs < 1) throw std::invalid_argument("--jobs must be at least 1");
  if (options.shard && (options.shard->count < 1 || options.shard->index < 0 || options.shard->index >= options.shard->count)) {
    throw std::invalid_argument("--shard: expected K/N with 0 <= K < N");
  }
  const Clock::time_point started = Clock::now();
  const fs::path episodes_dir = options.out / "episodes";
  const fs::path videos_dir = options.out / "videos";

  // The campaign: a resume must find the same one in the folder.
  const json identity = campaign_identity(scene_file, options);
  const fs::path campaign_file = options.out / "campaign.json";
  if (options.resume && fs::exists(campaign_file)) {
    const std::optional<json> existing = read_json_file(campaign_file);
    if (!existing) throw std::invalid_argument(campaign_file.string() + ": not a campaign description; remove it or use another --out");
    if (const auto keys = identity_differences(*existing, identity); !keys.empty()) {
      throw std::invalid_argument(options.out.string() + " holds another campaign (" +
                                  describe_differences(*existing, identity, keys) + "): --resume needs the same scene, build and settings");
    }
    if (existing->at("shard") != identity.at("shard")) {
      throw std::invalid_argument(options.out.string() + " holds shard " + existing->at("shard").dump() + ", not " +
                                  identity.at("shard").dump());
    }
  }
  fs::create_directories(episodes_dir);
  if (options.video_failures) fs::create_directories(videos_dir);
  write_atomically(campaign_file, identity.dump(2) + '\n', "campaign description");

  // One record per episode of the shard, filled as the children end (or kept from before on a resume).
  const std::vector<std::size_t> indices = shard_indices(options.episodes, options.shard);
  std::vector<EpisodeRecord> records(indices.size());
  std::deque<Task> queue, video_reruns;  // the episodes to run in seed order, then the video re-runs
  int kept = 0;
  for (std::size_t i = 0; i < records.size(); ++i) {
    const std::uint64_t seed = options.first_seed + indices[i];
    if (options.resume) {
      if (std::optional<EpisodeRecord> before = recorded(options.out, seed)) {
        records[i] = std::move(*before);
        ++kept;
        const bool failed = !records[i].summary || !summary_success(*records[i].summary);
        if (failed && options.video_failures && !records[i].video) video_reruns.push_back({i, true});
        continue;
      }
    }
    records[i].seed = seed;
    records[i].summary_file = "episodes/seed_" + std::to_string(seed) + ".json";
    queue.push_back({i, false});
  }
  queue.insert(queue.end(), video_reruns.begin(), video_reruns.end());
  if (options.progress && options.resume) {
    std::fprintf(stderr, "stress: resuming %s: %d of %zu episodes recorded, %zu to run\n", options.out.c_str(), kept,
                 records.size(), records.size() - static_cast<std::size_t>(kept));
  }
  const int to_run = static_cast<int>(records.size()) - kept;

  int done = 0, successes = 0;
  std::map<pid_t, Running> running;
  const auto wall_since = [](Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); };

  // Records an ended child: the episode's outcome, or the video of a re-run.
  const auto finish = [&](const Running& r, int status) {
    EpisodeRecord& record = records[r.task.episode];
    const int exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::string crash;
    if (r.timed_out) {
      crash = "killed after the episode timeout of " + json(options.episode_timeout_s).dump() + " s";
    } else if (WIFSIGNALED(status)) {
      crash = "killed by signal " + std::to_string(WTERMSIG(status)) + " (" + strsignal(WTERMSIG(status)) + ")";
    } else if (exit_code != 0) {
      crash = "exit code " + std::to_string(exit_code);
      if (const std::string why = last_line(r.log); !why.empty()) crash += ": " + why;
    }
    std::optional<json> summary = exit_code == 0 && crash.empty() ? read_json_file(r.summary) : std::nullopt;
    if (crash.empty() && !summary) crash = "no readable summary " + r.summary.string();
    std::error_code ignored;
    if (fs::exists(r.log, ignored) && fs::file_size(r.log, ignored) == 0) fs::remove(r.log, ignored);

    // A video re-run only adds its video to the record.
    if (r.task.video_rerun) {
      const fs::path video = videos_dir / ("seed_" + std::to_string(record.seed) + ".mp4");
      if (fs::exists(video, ignored)) record.video = fs::relative(video, options.out).string();
      if (options.progress) {
        std::fprintf(stderr, "stress: seed %llu re-run with video: %s\n", static_cast<unsigned long long>(record.seed),
                     record.video ? record.video->c_str() : ("no video, " + crash).c_str());
      }
      return;
    }
    record.exit_code = exit_code;
    record.crash = crash;
    record.summary = std::move(summary);
    // A crash is recorded too (the child wrote nothing); one killed from outside (not by our
    // timeout: a kill, a preemption) is marked so that a resume runs it again.
    const fs::path crash_file = crash_record(options.out, record.seed);
    if (!crash.empty()) {
      const bool interrupted = !r.timed_out && WIFSIGNALED(status) &&
                               (WTERMSIG(status) == SIGKILL || WTERMSIG(status) == SIGTERM || WTERMSIG(status) == SIGINT);
      write_atomically(crash_file,
                       json{{"seed", record.seed}, {"exit_code", exit_code}, {"crash", crash}, {"interrupted", interrupted}}.dump(2) + '\n',
                       "crash record");
    } else {
      fs::remove(crash_file, ignored);
    }
    const bool success = crash.empty() && summary_success(*record.summary);
    ++done;
    successes += success ? 1 : 0;
    if (!success && options.video_failures) queue.push_back({r.task.episode, true});

    // Progress: this episode, the tally and the time left at the rate so far.
    if (options.progress) {
      std::string outcome = success ? "success" : crash.empty() ? "failure " : "crashed (" + crash + ")";
      if (!success && crash.empty()) {
        const json& f = record.summary->contains("failure") ? record.summary->at("failure") : json(nullptr);
        outcome += f.is_string() ? f.get<std::string>() : "unknown";
      }
      const double elapsed_s = wall_since(started);
      const double eta_s = elapsed_s / done * (to_run - done);
      std::fprintf(stderr, "stress: %d/%d done, %d successes | seed %llu: %s | elapsed %s, ETA %s\n", kept + done,
                   static_cast<int>(records.size()), successes, static_cast<unsigned long long>(record.seed), outcome.c_str(),
                   format_duration(elapsed_s).c_str(), format_duration(eta_s).c_str());
    }
  };

  // Keep `jobs` children running until every task has ended.
  try {
    while (!queue.empty() || !running.empty()) {
      while (!queue.empty() && static_cast<int>(running.size()) < options.jobs) {
        const Task task = queue.front();
        queue.pop_front();
        const std::string stem = "seed_" + std::to_string(records[task.episode].seed);
        const fs::path dir = task.video_rerun ? videos_dir : episodes_dir;
        Running r{task, Clock::now(), dir / (stem + ".json"), dir / (stem + ".log")};
        std::error_code ignored;
        fs::remove(r.summary, ignored);  // a stale (or torn) summary from an earlier run must not count
        std::optional<fs::path> video;
        if (task.video_rerun) video = videos_dir / (stem + ".mp4");
        const pid_t pid = spawn_episode(options, scene_file, records[task.episode].seed, r.summary, r.log, video);
        running.emplace(pid, std::move(r));
      }

      // Reap our children that ended (only ours: never waitpid(-1)).
      std::vector<std::pair<pid_t, int>> ended;
      for (const auto& [child, r] : running) {
        int status = 0;
        const pid_t pid = waitpid(child, &status, WNOHANG);
        if (pid == child) ended.emplace_back(child, status);
        if (pid < 0 && errno != EINTR) throw std::runtime_error(std::string("waitpid: ") + std::strerror(errno));
      }
      for (const auto& [child, status] : ended) {
        const Running r = std::move(running.at(child));
        running.erase(child);
        finish(r, status);
      }
      if (!ended.empty()) continue;

      // Kill those past the timeout; wait a little.
      if (options.episode_timeout_s > 0) {
        for (auto& [child, r] : running) {
          if (!r.timed_out && wall_since(r.start) > options.episode_timeout_s) {
            r.timed_out = true;
            kill(child, SIGKILL);
          }
        }
      }
      std::this_thread::sleep_for(kPollInterval);
    }
  } catch (...) {
    // The run failed: leave no child behind.
    for (const auto& [child, r] : running) {
      kill(child, SIGKILL);
      waitpid(child, nullptr, 0);
    }
    throw;
  }

  // The aggregate and the table.
  const double wall_s = wall_since(started);
  const StressRunInfo info{scene_file.string(), options.first_seed, options.randomize, wall_s,
                           wall_s > 0.0 ? 60.0 * done / wall_s : 0.0, options.shard};
  const json aggregate = aggregate_stress(info, records);
  write_atomically(options.out / "summary.json", aggregate.dump(2) + '\n', "stress summary");
  write_atomically(options.out / "episodes.csv", stress_csv(aggregate), "episode table");
  write_stress_report(options.out, aggregate, identity, records);
  return aggregate;
}

json merge_campaigns(const std::vector<fs::path>& shards, const fs::path& out) {
  if (shards.empty()) throw std::invalid_argument("merge: no shard folders given");
  // Every folder a shard of one campaign, each shard once, none missing.
  std::vector<json> identities, summaries;
  for (const fs::path& dir : shards) {
    const std::optional<json> identity = read_json_file(dir / "campaign.json");
    if (!identity) throw std::invalid_argument(dir.string() + ": no campaign.json: not a folder `thorgrasp stress` wrote");
    const std::optional<json> summary = read_json_file(dir / "summary.json");
    if (!summary) throw std::invalid_argument(dir.string() + ": no summary.json: the shard did not finish (run it again with --resume)");
    if (!identities.empty()) {
      if (const auto keys = identity_differences(identities.front(), *identity); !keys.empty()) {
        throw std::invalid_argument(dir.string() + " is not a shard of the campaign of " + shards.front().string() + " (" +
                                    describe_differences(identities.front(), *identity, keys) + ")");
      }
    }
    identities.push_back(*identity);
    summaries.push_back(*summary);
  }
  const json& first = identities.front();
  const int count = first.at("shard").is_null() ? 1 : first.at("shard").at(1).get<int>();
  std::map<int, fs::path> by_index;
  for (std::size_t k = 0; k < shards.size(); ++k) {
    const json& shard = identities[k].at("shard");
    const int n = shard.is_null() ? 1 : shard.at(1).get<int>(), index = shard.is_null() ? 0 : shard.at(0).get<int>();
    if (n != count) {
      throw std::invalid_argument(shards[k].string() + " is a shard of " + std::to_string(n) + ", " + shards.front().string() +
                                  " of " + std::to_string(count));
    }
    if (!by_index.emplace(index, shards[k]).second) {
      throw std::invalid_argument(shards[k].string() + " and " + by_index.at(index).string() + " are both shard " +
                                  std::to_string(index) + "/" + std::to_string(count));
    }
  }
  std::string missing;
  for (int index = 0; index < count; ++index) {
    if (!by_index.contains(index)) missing += (missing.empty() ? "" : ", ") + std::to_string(index) + "/" + std::to_string(count);
  }
  if (!missing.empty()) throw std::invalid_argument("merge: shard " + missing + " missing");

  // The records of every episode, copied into `out` with their logs and videos.
  const int episodes = first.at("episodes").get<int>();
  const std::uint64_t first_seed = first.at("first_seed").get<std::uint64_t>();
  std::vector<EpisodeRecord> records;
  fs::create_directories(out / "episodes");
  for (int i = 0; i < episodes; ++i) {
    const std::uint64_t seed = first_seed + static_cast<std::uint64_t>(i);
    const fs::path& dir = by_index.at(i % count);
    std::optional<EpisodeRecord> record = recorded(dir, seed);
    if (!record) {
      throw std::invalid_argument(dir.string() + ": episode seed " + std::to_string(seed) +
                                  " has no record (run the shard again with --resume)");
    }
    const std::string stem = "seed_" + std::to_string(seed);
    for (const fs::path& relative : {fs::path("episodes") / (stem + ".json"), fs::path("episodes") / (stem + ".crash.json"),
                                     fs::path("episodes") / (stem + ".log"), fs::path("videos") / (stem + ".mp4"),
                                     fs::path("videos") / (stem + ".json"), fs::path("videos") / (stem + ".jsonl")}) {
      if (!fs::exists(dir / relative)) continue;
      fs::create_directories((out / relative).parent_path());
      if (fs::absolute(dir / relative) != fs::absolute(out / relative)) {
        fs::copy_file(dir / relative, out / relative, fs::copy_options::overwrite_existing);
      }
    }
    records.push_back(std::move(*record));
  }

  // The campaign as one: the shards ran side by side, so its wall time is the longest shard's and
  // its rate the sum of theirs.
  double wall_s = 0.0, per_minute = 0.0;
  for (const json& s : summaries) {
    wall_s = std::max(wall_s, s.value("wall_s", 0.0));
    per_minute += s.value("episodes_per_minute", 0.0);
  }
  json identity = first;
  identity["shard"] = nullptr;
  identity["merged_from"] = json::array();
  for (const fs::path& dir : shards) identity["merged_from"].push_back(fs::absolute(dir).lexically_normal().string());
  write_atomically(out / "campaign.json", identity.dump(2) + '\n', "campaign description");
  const StressRunInfo info{summaries.front().value("scene", first.at("scene").get<std::string>()), first_seed,
                           first.at("randomized").get<bool>(), wall_s, per_minute, std::nullopt};
  const json aggregate = aggregate_stress(info, records);
  write_atomically(out / "summary.json", aggregate.dump(2) + '\n', "stress summary");
  write_atomically(out / "episodes.csv", stress_csv(aggregate), "episode table");
  write_stress_report(out, aggregate, identity, records);
  return aggregate;
}

}  // namespace thorgrasp::app
