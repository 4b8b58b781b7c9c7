#include "app/bench.hpp"

#include <benchmark/benchmark.h>

#include <memory>

#include "physics/camera_noise.hpp"
#include "physics/renderer.hpp"
#include "app/episode.hpp"
#include "app/scene.hpp"
#include "physics/world.hpp"
#include "physics/world_view.hpp"
#include "app/target_detection.hpp"
#include "perception/thor_gicp_tracker.hpp"
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>

namespace thorgrasp::app {

int run_bench(const std::filesystem::path& scene_file, const std::vector<std::string>& benchmark_args) {
  const Scene scene = load_scene(scene_file);
  const physics::CameraSpec* tracking = scene.camera_with_role(physics::CameraSpec::Role::Tracking);

  // Physics: one step of the scene's world (robots holding, objects resting).
  benchmark::RegisterBenchmark("physics/step", [&](benchmark::State& state) {
    physics::World world(scene);
    for (auto _ : state) world.step();
    state.counters["dt_s"] = world.dt_s();
  })->Unit(benchmark::kMicrosecond)->UseRealTime();

  // Rendering: the tracking camera (RGB + depth + segmentation readback), clean and with noise.
  benchmark::RegisterBenchmark("camera/render_tracking", [&](benchmark::State& state) {
    physics::World world(scene);
    physics::Renderer renderer;
    physics::WorldView view(renderer, world);
    std::mt19937_64 rng(1);
    for (auto _ : state) benchmark::DoNotOptimize(view.render(*tracking, world, rng));
    state.SetLabel(std::to_string(tracking->model.K.width) + "x" + std::to_string(tracking->model.K.height) + " " +
                   renderer.description());
  })->Unit(benchmark::kMillisecond)->UseRealTime();  // llvmpipe renders on its own threads

  // The tracking camera's noise model alone, on a rendered frame.
  benchmark::RegisterBenchmark("camera/noise", [&](benchmark::State& state) {
    physics::World world(scene);
    physics::Renderer renderer;
    physics::WorldView view(renderer, world);
    const perception::RgbdFrame clean = view.render_clean(tracking->model, world).frame;
    std::mt19937_64 rng(1);
    perception::RgbdFrame frame = clean;
    for (auto _ : state) {
      state.PauseTiming();
      clean.rgb.copyTo(frame.rgb);
      clean.depth_m.copyTo(frame.depth_m);
      state.ResumeTiming();
      physics::apply_noise(tracking->noise, frame, rng);
    }
  })->Unit(benchmark::kMillisecond)->UseRealTime();

  // Its two halves as the episode runs them (the fields drawn ahead): the depth's (noise, edge
  // dropout) on one thread, the colour's on another.
  for (const bool depth_half : {true, false}) {
    const char* name = depth_half ? "camera/noise_depth_half" : "camera/noise_colour_half";
    benchmark::RegisterBenchmark(name, [&, depth_half](benchmark::State& state) {
      physics::World world(scene);
      physics::Renderer renderer;
      physics::WorldView view(renderer, world);
      const perception::RgbdFrame clean = view.render_clean(tracking->model, world).frame;
      const physics::NoiseFields fields =
          physics::draw_noise_fields(tracking->noise, 1, clean.depth_m.size(), clean.rgb.size(), clean.rgb.channels());
      std::mt19937_64 rng(1);
      cv::Mat image;
      for (auto _ : state) {
        state.PauseTiming();
        (depth_half ? clean.depth_m : clean.rgb).copyTo(image);
        state.ResumeTiming();
        if (depth_half) {
          physics::apply_depth_noise(tracking->noise, image, fields, rng);
        } else {
          physics::apply_colour_noise(tracking->noise, image, fields);
        }
      }
    })->Unit(benchmark::kMillisecond)->UseRealTime();
  }

  // The noise model's Gaussian fields of one tracking frame (depth, then colour), as the episode
  // draws them (physics::NormalStream) and as cv::RNG's fill draws the same numbers.
  const cv::Size image_size(tracking->model.K.width, tracking->model.K.height);
  benchmark::RegisterBenchmark("camera/noise_fields", [&, image_size](benchmark::State& state) {
    std::uint64_t seed = 1;
    for (auto _ : state) benchmark::DoNotOptimize(physics::draw_noise_fields(tracking->noise, seed++, image_size, image_size, 3));
  })->Unit(benchmark::kMillisecond);
  benchmark::RegisterBenchmark("camera/noise_fields_opencv", [&, image_size](benchmark::State& state) {
    cv::Mat depth(image_size, CV_32FC1), rgb(image_size, CV_32FC3);
    std::uint64_t seed = 1;
    for (auto _ : state) {
      cv::RNG rng(seed++);
      rng.fill(depth, cv::RNG::NORMAL, 0.0, 1.0);
      rng.fill(rgb, cv::RNG::NORMAL, 0.0, tracking->noise.rgb_sigma);
      benchmark::DoNotOptimize(rgb.data);
    }
  })->Unit(benchmark::kMillisecond);

  // One simulated second of the episode as `run` steps it (camera, tracker, observer, controller,
  // physics; no video, log or metrics), started again when the scene's duration is over.
  benchmark::RegisterBenchmark("episode/one_sim_second", [&](benchmark::State& state) {
    const EpisodeModel model = make_episode_model(scene, {});
    Episode episode(model);
    const int ticks = static_cast<int>(std::lround(1.0 / model.control_dt_s));
    for (auto _ : state) {
      for (int t = 0; t < ticks; ++t) {
        if (episode.done()) {
          state.PauseTiming();
          episode.reset();
          state.ResumeTiming();
        }
        episode.step();
      }
    }
    // Simulated seconds per wall-clock second.
    state.counters["real_time_factor"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
  })->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();

  // The whole tracker per frame (2D + mask + cloud + registration), one thread, on the scene's
  // first second of tracking frames (rendered beforehand, so only the tracker is timed).
  benchmark::RegisterBenchmark("tracker/thor_gicp_frame", [&](benchmark::State& state) {
    cv::setNumThreads(1);
    physics::World world(scene);
    physics::Renderer renderer;
    physics::WorldView view(renderer, world);
    std::mt19937_64 rng(1);
    const TargetDetection start = detect_target(scene, world, view, 0, rng);
    std::vector<perception::RgbdFrame> frames;
    const int steps_per_frame = std::max(1, static_cast<int>(std::lround(1.0 / (tracking->rate_hz * world.dt_s()))));
    for (int f = 0; f < static_cast<int>(tracking->rate_hz); ++f) {
      frames.push_back(view.render(*tracking, world, rng).frame);
      for (int s = 0; s < steps_per_frame; ++s) world.step();
    }
    perception::ThorGicpTracker tracker(scene.tracker.thor_gicp);
    tracker.initialize(frames.front(), start.object);
    std::size_t next = 1;
    for (auto _ : state) {
      benchmark::DoNotOptimize(tracker.track(frames[next], std::nullopt));
      next = next + 1 < frames.size() ? next + 1 : 1;
    }
    cv::setNumThreads(-1);
  })->Unit(benchmark::kMillisecond)->UseRealTime();

  register_registration_benchmarks();
  register_siamese_benchmarks();
  register_grasp_benchmarks(scene);

  std::vector<std::string> args{"thorgrasp bench"};
  args.insert(args.end(), benchmark_args.begin(), benchmark_args.end());
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  int argc = static_cast<int>(argv.size());
  benchmark::Initialize(&argc, argv.data());
  if (benchmark::ReportUnrecognizedArguments(argc, argv.data())) return 2;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

}  // namespace thorgrasp::app
