// `thorgrasp bench --json FILE`: what a user of the demo scene sees, side by side, in one run
// (docs/performance.md explains every figure and how it is measured).
#include <fcntl.h>
#include <sched.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <algorithm>
#include <fstream>
#include <optional>
#include <stdexcept>
#include <thread>

#include "app/bench.hpp"
#include "app/metrics.hpp"
#include "app/output.hpp"
#include "app/track_eval.hpp"

namespace thorgrasp::app {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

/// A `thorgrasp` child process (this executable) with stdout and stderr discarded; on one core
/// (CPU 0) when `one_core`. Returns its pid.
pid_t start_child(const std::vector<std::string>& args, bool one_core) {
  std::vector<std::string> full = {"/proc/self/exe"};
  full.insert(full.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : full) argv.push_back(a.data());
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) throw std::runtime_error(std::string("bench: fork: ") + std::strerror(errno));
  if (pid == 0) {
    const int null = open("/dev/null", O_WRONLY);
    dup2(null, STDOUT_FILENO);
    dup2(null, STDERR_FILENO);
    if (one_core) {
      cpu_set_t cpus;
      CPU_ZERO(&cpus);
      CPU_SET(0, &cpus);
      sched_setaffinity(0, sizeof cpus, &cpus);  // inherited by every thread the episode starts
    }
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

/// Waits for a child; throws naming what it ran unless it exited with 0.
void wait_child(pid_t pid, const std::string& what) {
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error(std::string("bench: waitpid: ") + std::strerror(errno));
  }
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) throw std::runtime_error("bench: `thorgrasp " + what + "` failed");
}

json read_json(const fs::path& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error("bench: " + file.string() + " was not written");
  return json::parse(in);
}

/// `thorgrasp run SCENE` episodes, `at_once` of them at a time, `repetitions` times; their summaries.
std::vector<json> run_episodes(const fs::path& scene, const fs::path& dir, const std::vector<std::string>& extra,
                               bool video, bool one_core, int at_once, int repetitions) {
  std::vector<json> summaries;
  for (int r = 0; r < repetitions; ++r) {
    std::vector<std::pair<pid_t, fs::path>> children;
    for (int i = 0; i < at_once; ++i) {
      const std::string stem = "run" + std::to_string(r) + "_" + std::to_string(i);
      std::vector<std::string> args = {"run", scene.string(), "--quiet", "--summary", (dir / (stem + ".json")).string()};
      args.insert(args.end(), extra.begin(), extra.end());
      if (video) {
        args.push_back("--video");
        args.push_back((dir / (stem + ".mp4")).string());
      }
      children.emplace_back(start_child(args, one_core), dir / (stem + ".json"));
    }
    for (const auto& [pid, summary] : children) {
      wait_child(pid, "run " + scene.string());
      summaries.push_back(read_json(summary));
    }
  }
  return summaries;
}

/// {"median", "runs": [...]} of a summary number over the runs.
json over_runs(const std::vector<json>& summaries, const char* key) {
  std::vector<double> values;
  for (const json& s : summaries) values.push_back(s.at(key).get<double>());
  return {{"median", percentile(values, 0.5)}, {"runs", values}};
}

/// The summaries' stages_ms, each figure the median over the runs.
json stage_medians(const std::vector<json>& summaries) {
  json out = json::object();
  for (const auto& [stage, first] : summaries.front().at("stages_ms").items()) {
    std::vector<double> medians, p95s;
    for (const json& s : summaries) {
      medians.push_back(s.at("stages_ms").at(stage).at("median").get<double>());
      p95s.push_back(s.at("stages_ms").at(stage).at("p95").get<double>());
    }
    out[stage] = {{"median", percentile(medians, 0.5)}, {"p95", percentile(p95s, 0.5)}, {"count", first.at("count")}};
  }
  return out;
}

/// One tracker's figures from a track-eval summary.
json tracker_figures(const json& t) {
  return {{"ms_per_frame_median", t.at("ms_per_frame").at("median")},
          {"position_error_m_median", t.at("position_error_m").at("median")},
          {"rotation_error_rad_median", t.at("rotation_error_rad").at("median")},
          {"lost_frames", t.at("lost_frames")}};
}

}  // namespace

int run_bench_json(const fs::path& scene_file, const fs::path& out_file, int repetitions, std::optional<double> duration_s) {
  if (repetitions < 1) throw std::invalid_argument("bench: --repetitions must be at least 1");
  std::vector<std::string> extra;  // what every child is given besides its own arguments
  if (duration_s) extra = {"--duration", json(*duration_s).dump()};
  const Scene scene = load_scene(scene_file);
  const fs::path dir = fs::temp_directory_path() / ("thorgrasp_bench_" + std::to_string(getpid()));
  fs::create_directories(dir);
  const auto progress = [](const char* what) { std::fprintf(stderr, "[thorgrasp bench] %s\n", what); };
  json result = {{"scene", scene_file.string()},
                 {"duration_s", duration_s ? json(*duration_s) : json(nullptr)},
                 {"repetitions", repetitions},
                 {"cpus", std::thread::hardware_concurrency()},
                 {"lp_num_threads", std::getenv("LP_NUM_THREADS") ? json(std::getenv("LP_NUM_THREADS")) : json(nullptr)}};

  // `run` as a user runs it: the summary's real-time factor (simulated / wall time of the episode)
  progress("run with video");
  const std::vector<json> video = run_episodes(scene_file, dir, extra, true, false, 1, repetitions);
  progress("run without video");
  const std::vector<json> no_video = run_episodes(scene_file, dir, extra, false, false, 1, repetitions);
  progress("run with video on one core");
  const std::vector<json> one_core = run_episodes(scene_file, dir, extra, true, true, 1, repetitions);
  progress("two runs at once, without video");
  const std::vector<json> two = run_episodes(scene_file, dir, extra, false, false, 2, repetitions);
  result["renderer"] = video.front().at("renderer");
  result["real_time_factor"] = {{"video", over_runs(video, "real_time_factor")},
                                {"no_video", over_runs(no_video, "real_time_factor")},
                                {"video_one_core", over_runs(one_core, "real_time_factor")},
                                {"two_workers", over_runs(two, "real_time_factor")}};
  result["stages_ms"] = stage_medians(video);
  result["stages_ms_no_video"] = stage_medians(no_video);

  // A stress campaign: 4 randomized episodes, 2 at a time
  progress("stress --episodes 4 --jobs 2");
  std::vector<double> per_minute;
  for (int r = 0; r < repetitions; ++r) {
    const fs::path stress_dir = dir / ("stress" + std::to_string(r));
    std::vector<std::string> args = {"stress", scene_file.string(), "--episodes", "4", "--jobs", "2", "--quiet", "--out",
                                     stress_dir.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    const pid_t pid = start_child(args, false);
    wait_child(pid, "stress " + scene_file.string());
    const json s = read_json(stress_dir / "summary.json");
    per_minute.push_back(60.0 * s.at("episodes").get<double>() / s.at("wall_s").get<double>());
  }
  result["episodes_per_minute"] = {{"median", percentile(per_minute, 0.5)}, {"runs", per_minute}, {"episodes", 4}, {"jobs", 2}};

  // Registration: the project's G-ICP against PCL's on the same clouds
  progress("registration");
  result["registration"] = registration_comparison(30, 3);

  // Tracking: THOR + G-ICP against the particle filter on the same rendered frames (4 s: the push starts at 2 s)
  progress("track-eval thor-gicp,particle (4 s)");
  TrackEvalOptions eval;
  eval.trackers = {"thor-gicp", "particle"};
  eval.duration_s = duration_s ? std::min(*duration_s, 4.0) : 4.0;
  eval.progress = false;
  const json tracked = run_track_eval(scene, eval);
  const json thor = tracker_figures(tracked.at("trackers").at("thor-gicp"));
  const json particle = tracker_figures(tracked.at("trackers").at("particle"));
  result["tracker_vs_particle"] = {
      {"frames", tracked.at("frames")},
      {"thor_gicp", thor},
      {"particle", particle},
      {"speedup", particle.at("ms_per_frame_median").get<double>() / thor.at("ms_per_frame_median").get<double>()},
      {"position_error_ratio",
       thor.at("position_error_m_median").get<double>() / particle.at("position_error_m_median").get<double>()}};

  fs::remove_all(dir);
  open_output(out_file, "bench JSON") << result.dump(2) << '\n';
  std::printf("%s\n", result.dump(2).c_str());
  return 0;
}

}  // namespace thorgrasp::app
