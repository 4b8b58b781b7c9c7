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
  if (video) {
    args.push_back("--video");
    args.push_back(video->string());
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

// Reads a child's summary; nullopt when it is missing or not JSON.
std::optional<json> read_summary(const fs::path& file) {
  std::ifstream in(file);
  if (!in) return std::nullopt;
  try {
    return json::parse(in);
  } catch (const json::exception&) {
    return std::nullopt;
  }
}

}  // namespace


json aggregate_stress(const StressRunInfo& info, const std::vector<EpisodeRecord>& episodes) {
  std::vector<const EpisodeRecord*> ordered;
  for (const EpisodeRecord& e : episodes) ordered.push_back(&e);
  std::stable_sort(ordered.begin(), ordered.end(), [](const auto* a, const auto* b) { return a->seed < b->seed; });

  int successes = 0;
  std::map<std::string, int> failures;
  std::vector<double> times_s, retries, backsteps, tracking_median_m, control_p95_ms, wall_s;
  json per_episode = json::array();
  for (const EpisodeRecord* e : ordered) {
    json row = {{"seed", e->seed}, {"summary", e->summary_file}, {"exit_code", e->exit_code}};
    const bool crashed = !e->summary || e->exit_code != 0 || !e->crash.empty();

    // A crashed episode: no metrics, failure "crashed" and why.
    if (crashed) {
      ++failures[kCrashed];
      row.update({{"success", false},
                  {"failure", kCrashed},
                  {"crash", e->crash.empty() ? "exit code " + std::to_string(e->exit_code) : e->crash},
                  {"time_to_grasp_s", nullptr},
                  {"retries", nullptr},
                  {"backsteps", nullptr},
                  {"target_lift_m", nullptr},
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
    }
    const auto time_s = success ? number_at(s, "/time_to_grasp_s") : std::nullopt;
    const auto n_retries = number_at(s, "/retries");
    const auto n_backsteps = number_at(s, "/backsteps");
    const auto tracking_m = number_at(s, "/tracking/position_error_m/median");
    const auto control_ms = number_at(s, "/control_ms_per_tick/p95");
    const auto episode_wall_s = number_at(s, "/wall_time_s");
    if (success) ++successes;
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
                {"tracking_position_error_m_median", optional_json(tracking_m)},
                {"control_ms_per_tick_p95", optional_json(control_ms)},
                {"wall_time_s", optional_json(episode_wall_s)}});
    if (e->video) row["video"] = *e->video;
    per_episode.push_back(row);
  }

  // The header and the distributions.
  const auto n = static_cast<int>(ordered.size());
  json failure_counts = json::object();
  for (const auto& [reason, count] : failures) failure_counts[reason] = count;
  const json tracking = distribution(tracking_median_m);
  const json control = distribution(control_p95_ms);
  const json episode_wall = distribution(wall_s);
  return {{"scene", info.scene},
          {"episodes", n},
          {"first_seed", info.first_seed},
          {"randomized", info.randomized},
          {"successes", successes},
          {"success_rate", n > 0 ? static_cast<double>(successes) / n : 0.0},
          {"failures", failure_counts},
          {"time_to_grasp_s", distribution(times_s)},
          {"retries", mean_max(retries)},
          {"backsteps", mean_max(backsteps)},
          {"tracking_position_error_m_median", {{"median", tracking["median"]}, {"max", tracking["max"]}}},
          {"control_ms_per_tick_p95", {{"max", control["max"]}}},
          {"episode_wall_time_s", {{"median", episode_wall["median"]}, {"max", episode_wall["max"]}}},
          {"wall_s", info.wall_s},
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
  const Clock::time_point started = Clock::now();
  const fs::path episodes_dir = options.out / "episodes";
  const fs::path videos_dir = options.out / "videos";
  fs::create_directories(episodes_dir);
  if (options.video_failures) fs::create_directories(videos_dir);

  // One record per seed, filled as the children end.
  std::vector<EpisodeRecord> records(static_cast<std::size_t>(options.episodes));
  std::deque<Task> queue;
  for (std::size_t i = 0; i < records.size(); ++i) {
    records[i].seed = options.first_seed + i;
    records[i].summary_file = "episodes/seed_" + std::to_string(records[i].seed) + ".json";
    queue.push_back({i, false});
  }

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
    std::optional<json> summary = exit_code == 0 && crash.empty() ? read_summary(r.summary) : std::nullopt;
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
      const double eta_s = elapsed_s / done * (options.episodes - done);
      std::fprintf(stderr, "stress: %d/%d done, %d successes | seed %llu: %s | elapsed %s, ETA %s\n", done,
                   options.episodes, successes, static_cast<unsigned long long>(record.seed), outcome.c_str(),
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
        fs::remove(r.summary, ignored);  // a stale summary from an earlier run must not count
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
  const StressRunInfo info{scene_file.string(), options.first_seed, options.randomize, wall_since(started)};
  const json aggregate = aggregate_stress(info, records);
  open_output(options.out / "summary.json", "stress summary") << aggregate.dump(2) << '\n';
  open_output(options.out / "episodes.csv", "episode table") << stress_csv(aggregate);
  return aggregate;
}

}  // namespace thorgrasp::app
