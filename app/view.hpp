#pragma once
// `thorgrasp view`: the interactive testbed. A window (GLFW) shows the scene from an orbit camera
// with the tracking camera's view, its depth and a plot strip of the tracking error beside it; the
// person drags objects and robot links with the mouse, drops a board in front of the camera, and
// pauses, steps, resets and saves the session as a scene. The episode is the one `run` steps
// (app/view_session.hpp); docs/viewer.md lists the keys.

#include <cstdint>
#include <filesystem>
#include <optional>

#include "app/episode_model.hpp"

namespace thorgrasp::app {

struct ViewOptions {
  std::optional<std::uint64_t> seed;
  bool randomize = false;
  bool paused = false;                           ///< start paused
  double speed = 1.0;                            ///< simulated seconds per wall second; 0: as fast as it goes
  TrackerKind tracker = TrackerKind::ThorGicp;
  std::optional<double> duration_s;              ///< overrides the scene's episode length
  std::optional<std::filesystem::path> log;      ///< the JSONL log of `run --log`
  std::optional<std::filesystem::path> record;   ///< MP4 of the window from the start (V toggles it later)
  std::optional<std::filesystem::path> status;   ///< a JSON file rewritten twice a second: time, real-time factor, input latency, where each object is in the window
  std::filesystem::path save_dir = "out/view";   ///< screenshots, saved scenes, recordings started with V
  std::optional<std::uint64_t> headless_steps;   ///< no window: step this many control ticks as fast as possible
  std::optional<std::filesystem::path> replay;   ///< show this log (of `run --log`, `view --log`) of the scene instead of simulating
  int width = 1280, height = 720;                ///< the window's size
};

/// Runs the viewer until the window is closed (or, headless, the steps are done); prints the
/// episode's summary to stdout. Returns the exit code. Throws SceneError for a bad scene and
/// std::runtime_error when no window can be opened (no display).
int run_view(const std::filesystem::path& scene_file, const ViewOptions& options);

}  // namespace thorgrasp::app
