// thorgrasp: the command line. The only file that includes CLI11.

#include <CLI/CLI.hpp>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <string>
#include <iostream>
#include <limits>
#include <thread>

#include "app/bench.hpp"
#include "app/run.hpp"
#include "app/stress.hpp"
#include "app/track_eval.hpp"
#include "app/view.hpp"
#include "app/scene.hpp"

namespace {
constexpr int kExitBadInput = 2;  // malformed scene, missing file, bad arguments

// llvmpipe, Mesa's software rasterizer, shares each image's tiles among LP_NUM_THREADS threads,
// one per core by default. Twice as many balance the work better: the few tiles that show the
// robot cost most (docs/performance.md). A user's own setting stands; a GPU ignores it. Set
// before any thread starts (setenv is not safe beside another thread's getenv).
void choose_software_rasterizer_threads() {
  if (std::getenv("LP_NUM_THREADS") != nullptr) return;
  const unsigned cores = std::max(1u, std::thread::hardware_concurrency());
  setenv("LP_NUM_THREADS", std::to_string(std::min(2 * cores, 32u)).c_str(), 0);
}
}  // namespace

int main(int argc, char** argv) {
  using namespace thorgrasp;
  choose_software_rasterizer_threads();
  CLI::App cli{"thorgrasp: a testbed for reactive grasping of unknown objects under human perturbations"};
  cli.require_subcommand(1);
  cli.fallthrough();  // --egl-device may follow the subcommand
  std::optional<int> egl_device;
  cli.add_option("--egl-device", egl_device,
                 "render on this EGL device (index; default: the first hardware device, else llvmpipe); "
                 "sets THORGRASP_EGL_DEVICE, which stress passes on to its episodes")
      ->check(CLI::Range(0, 255));

  // thorgrasp run SCENE [--video] [--log] [--summary] [--seed] [--randomize] [--duration] [--quiet]
  std::string scene_file;
  app::RunOptions options;
  std::string tracker = "thor-gicp";
  std::string video, log, summary;
  std::optional<std::uint64_t> seed;
  std::optional<double> duration;
  bool quiet = false;
  bool randomize = false;
  CLI::App* run = cli.add_subcommand("run", "run a scene headless: physics, cameras, perturbations");
  run->add_option("scene", scene_file, "scene JSON file")->required();
  run->add_option("--video", video, "write an MP4 of the episode");
  run->add_option("--log", log, "write one JSON line per camera frame");
  run->add_option("--summary", summary, "write the summary JSON (it is printed to stdout as well)");
  run->add_option("--seed", seed, "random seed (overrides the scene's)");
  run->add_option("--duration", duration, "episode length in seconds (overrides the scene's)")
      ->check(CLI::PositiveNumber);
  run->add_option("--tracker", tracker, "tracker of the first object: thor-gicp, thor-gicp-pcl, particle or none")
      ->capture_default_str();
  run->add_flag("--randomize", randomize, "sample the scene's random ranges with the seed");
  run->add_flag("--quiet,-q", quiet, "no progress on stderr");

  // thorgrasp track-eval SCENE --trackers a,b [--csv] [--plot] [--summary] [--object] [--seed] [--duration]
  std::string eval_scene, trackers = "thor-gicp,particle", csv, plot, eval_summary, object;
  std::optional<std::uint64_t> eval_seed;
  std::optional<double> eval_duration;
  bool eval_quiet = false;
  CLI::App* eval = cli.add_subcommand("track-eval", "score trackers against ground truth on a scene");
  eval->add_option("scene", eval_scene, "scene JSON file")->required();
  eval->add_option("--trackers", trackers, "comma-separated: thor-gicp, thor-gicp-pcl, particle")
      ->capture_default_str();
  eval->add_option("--object", object, "object to track (default: the scene's first)");
  eval->add_option("--csv", csv, "per-frame errors");
  eval->add_option("--plot", plot, "PNG of the errors over time");
  eval->add_option("--summary", eval_summary, "summary JSON (also printed to stdout)");
  eval->add_option("--seed", eval_seed, "random seed (overrides the scene's)");
  eval->add_option("--duration", eval_duration, "seconds (overrides the scene's)")->check(CLI::PositiveNumber);
  eval->add_flag("--quiet,-q", eval_quiet, "no progress on stderr");

  // thorgrasp stress SCENE --episodes N [--first-seed] [--jobs] [--out] [--no-randomize] [--duration] [--video-failures]
  std::string stress_scene;
  app::StressOptions stress_options;
  std::optional<double> stress_duration;
  bool stress_quiet = false;
  CLI::App* stress = cli.add_subcommand("stress", "run many seeded episodes of a scene, one process each, and aggregate");
  stress->add_option("scene", stress_scene, "scene JSON file")->required();
  stress->add_option("--episodes,-n", stress_options.episodes, "number of episodes (seeds first-seed ..)")
      ->required()
      ->check(CLI::Range(1, std::numeric_limits<int>::max()));
  stress->add_option("--first-seed", stress_options.first_seed, "seed of the first episode")->capture_default_str();
  stress->add_option("--jobs,-j", stress_options.jobs, "episodes at a time (processes)")
      ->capture_default_str()
      ->check(CLI::Range(1, 64));
  stress->add_option("--out", stress_options.out, "output folder (default: out/stress/SCENE_NAME)");
  stress->add_flag("--randomize,!--no-randomize", stress_options.randomize,
                   "sample the scene's random ranges with each seed (default) or not");
  stress->add_option("--duration", stress_duration, "episode length in seconds (overrides the scene's)")
      ->check(CLI::PositiveNumber);
  stress->add_flag("--video-failures", stress_options.video_failures, "re-run each failed seed with a video");
  stress->add_option("--episode-timeout", stress_options.episode_timeout_s,
                     "wall seconds after which an episode is killed and counted as crashed (0: no limit)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  stress->add_flag("--quiet,-q", stress_quiet, "no progress on stderr");
  stress->add_flag("--resume", stress_options.resume,
                   "keep the episodes --out holds of this same campaign (scene, build, settings) and run the others");
  std::string stress_shard;
  stress->add_option("--shard", stress_shard, "run only shard K of N (episode i belongs to shard i % N): K/N");

  // thorgrasp merge DIR... --out DIR
  std::vector<std::string> merge_dirs;
  std::string merge_out;
  CLI::App* merge = cli.add_subcommand("merge", "combine the shard folders of one stress campaign into one");
  merge->add_option("shards", merge_dirs, "the shards' --out folders")->required();
  merge->add_option("--out", merge_out, "the merged campaign's folder")->required();

  // thorgrasp view SCENE [--seed] [--randomize] [--paused] [--speed] [--record] [--log] [--status] [--save-dir] [--headless-steps]
  std::string view_scene, view_tracker = "thor-gicp", view_log, view_record, view_status;
  app::ViewOptions view_options;
  CLI::App* view = cli.add_subcommand("view", "the interactive testbed: a window where you play the human (docs/viewer.md)");
  view->add_option("scene", view_scene, "scene JSON file")->required();
  view->add_option("--seed", view_options.seed, "random seed (overrides the scene's)");
  view->add_flag("--randomize", view_options.randomize, "sample the scene's random ranges with the seed");
  view->add_flag("--paused", view_options.paused, "start paused (space resumes)");
  view->add_option("--speed", view_options.speed, "simulated seconds per wall second (0: as fast as it goes)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  std::optional<double> view_duration;
  view->add_option("--duration", view_duration, "episode length in seconds (overrides the scene's)")->check(CLI::PositiveNumber);
  view->add_option("--tracker", view_tracker, "tracker of the target: thor-gicp, thor-gicp-pcl, particle or none")
      ->capture_default_str();
  view->add_option("--log", view_log, "write one JSON line per camera frame, as run --log (of the current episode)");
  view->add_option("--record", view_record, "record the window to this MP4 from the start (V toggles recording)");
  view->add_option("--status", view_status, "rewrite this JSON twice a second: time, real-time factor, input latency, objects' pixels");
  view->add_option("--save-dir", view_options.save_dir, "folder for screenshots, saved scenes and recordings")->capture_default_str();
  std::string view_replay;
  view->add_option("--replay", view_replay, "show this log of the scene (run --log, view --log) frame by frame instead of simulating");
  view->add_option("--headless-steps", view_options.headless_steps,
                   "no window: step this many control ticks as fast as possible (the episode `run` steps)")
      ->check(CLI::PositiveNumber);
  view->add_option("--size", [&](const CLI::results_t& r) {
        return std::sscanf(r[0].c_str(), "%dx%d", &view_options.width, &view_options.height) == 2 &&
               view_options.width >= 640 && view_options.height >= 480;
      }, "window size WxH (at least 640x480)")->default_str("1280x720");

  // thorgrasp bench [--scene SCENE] [--benchmark_* flags]
  std::string bench_scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/pringles_push.json";
  CLI::App* bench = cli.add_subcommand("bench", "throughput of each stage (Google Benchmark)");
  bench->add_option("--scene", bench_scene, "scene to measure on");
  std::string bench_json;
  int bench_repetitions = 1;
  bench->add_option("--json", bench_json,
                    "instead of the Google Benchmark stages: the scene as a user runs it, side by side "
                    "with the PCL baselines, written to this JSON file (docs/performance.md)");
  bench->add_option("--repetitions", bench_repetitions, "with --json: runs of each measurement (medians over them)")
      ->check(CLI::PositiveNumber);
  std::optional<double> bench_duration;
  bench->add_option("--duration", bench_duration, "with --json: episode length in seconds (default: the scene's)")
      ->check(CLI::PositiveNumber);
  bench->allow_extras();
  bench->fallthrough(false);  // unknown flags are Google Benchmark's (--egl-device goes before `bench`)

  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int code = cli.exit(e);
    return code == 0 ? 0 : kExitBadInput;
  }

  if (egl_device) setenv("THORGRASP_EGL_DEVICE", std::to_string(*egl_device).c_str(), 1);  // before any thread starts

  try {
    if (*run) {
      const app::Scene scene =
          app::load_scene(scene_file, seed, randomize ? app::Randomize::Yes : app::Randomize::No);
      if (!video.empty()) options.video = video;
      if (!log.empty()) options.log = log;
      if (!summary.empty()) options.summary = summary;
      options.duration_s = duration;
      options.progress = !quiet;
      options.tracker = app::parse_tracker(tracker);
      const nlohmann::json result = app::run_episode(scene, options);
      std::cout << result.dump(2) << std::endl;
      return 0;
    }
    if (*eval) {
      const app::Scene scene = app::load_scene(eval_scene, eval_seed);
      app::TrackEvalOptions eval_options;
      eval_options.trackers.clear();
      for (std::size_t start = 0; start <= trackers.size();) {
        const std::size_t comma = std::min(trackers.find(',', start), trackers.size());
        if (comma > start) eval_options.trackers.push_back(trackers.substr(start, comma - start));
        start = comma + 1;
      }
      eval_options.object = object;
      if (!csv.empty()) eval_options.csv = csv;
      if (!plot.empty()) eval_options.plot = plot;
      if (!eval_summary.empty()) eval_options.summary = eval_summary;
      eval_options.duration_s = eval_duration;
      eval_options.progress = !eval_quiet;
      std::cout << app::run_track_eval(scene, eval_options).dump(2) << std::endl;
      return 0;
    }
    if (*stress) {
      if (stress->count("--out") == 0) {
        stress_options.out = std::filesystem::path("out") / "stress" / std::filesystem::path(stress_scene).stem();
      }
      stress_options.duration_s = stress_duration;
      stress_options.progress = !stress_quiet;
      if (!stress_shard.empty()) stress_options.shard = app::parse_shard(stress_shard);
      app::validate_stress_scene(stress_scene, stress_options);
      nlohmann::json result = app::run_stress(stress_scene, stress_options);
      result.erase("per_episode");  // the per-episode rows are in the files
      std::cout << result.dump(2) << std::endl;
      return 0;
    }
    if (*merge) {
      std::vector<std::filesystem::path> shards(merge_dirs.begin(), merge_dirs.end());
      nlohmann::json result = app::merge_campaigns(shards, merge_out);
      result.erase("per_episode");
      std::cout << result.dump(2) << std::endl;
      return 0;
    }
    if (*view) {
      if (!view_log.empty()) view_options.log = view_log;
      if (!view_record.empty()) view_options.record = view_record;
      if (!view_status.empty()) view_options.status = view_status;
      if (!view_replay.empty()) view_options.replay = view_replay;
      view_options.tracker = app::parse_tracker(view_tracker);
      view_options.duration_s = view_duration;
      return app::run_view(view_scene, view_options);
    }
    if (*bench && !bench_json.empty()) return app::run_bench_json(bench_scene, bench_json, bench_repetitions, bench_duration);
    if (*bench) return app::run_bench(bench_scene, bench->remaining());
  } catch (const app::SceneError& e) {
    std::fprintf(stderr, "thorgrasp: %s\n", e.what());
    return kExitBadInput;
  } catch (const std::invalid_argument& e) {  // a bad option value: unknown tracker or object
    std::fprintf(stderr, "thorgrasp: %s\n", e.what());
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "thorgrasp: %s\n", e.what());
    return 1;
  }
  return 0;
}
