#pragma once
// The simulation half of `thorgrasp view`: the scene's Episode on a thread of its own, stepped at
// wall-clock pace (or as fast as it goes), with the person's interactions turned into perturbations
// of the running world's timeline, and what the window draws published after every tick.
//
//   ViewSession session(scene, scene_file, options);   // the episode starts (paused or running)
//   session.grab(segment_id, point);  session.drag_to(target);  session.release();
//   const ViewFrame frame = session.latest();          // what to draw, from any thread
//
// The window (app/view_window.cpp) only reads ViewFrames and calls these methods: the world is
// stepped and changed by the simulation thread alone, at tick boundaries, so that an untouched
// viewer episode is the `run` episode of the same seed, and a touched one is replayed by the scene
// that save_scene() writes (the interactions as scripted `drag`, `move_object` and `occluder`
// perturbations with the times they happened at).

#include <Eigen/Geometry>
#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "app/episode.hpp"
#include "app/episode_video.hpp"
#include "app/scene.hpp"

namespace thorgrasp::app {

/// What the tracking camera's last frame showed, with the history the plot strip draws.
struct ViewCameraFrame {
  std::uint64_t index = 0;
  cv::Mat rgb;       ///< the noisy image the tracker saw (BGR)
  cv::Mat depth_m;   ///< its depth (CV_32FC1, 0 = no return)
  FrameOverlay overlay;
  struct Sample {
    double t_s = 0.0;
    double error_mm = -1.0;  ///< tracking position error against ground truth; < 0 without a track
    bool lost = false;
    std::string phase;       ///< the main robot's phase, empty without a controller
  };
  std::vector<Sample> history;  ///< one per frame since the reset
};

/// Everything the window draws of the simulation, as of one tick.
struct ViewFrame {
  physics::WorldSnapshot world;
  std::shared_ptr<const ViewCameraFrame> camera;  ///< null before the first frame
  std::uint64_t tick = 0;
  std::uint64_t seed = 0;
  double t_s = 0.0, duration_s = 0.0;
  bool paused = false, done = false;
  double speed = 1.0;               ///< asked: simulated seconds per wall second (0: as fast as it goes)
  double real_time_factor = 0.0;    ///< measured over the last second of running
  bool behind = false;              ///< the machine cannot keep up with the asked speed
  std::optional<std::string> dragging;   ///< the body being dragged ("can", "panda/panda_link4")
  std::optional<Eigen::Vector3d> drag_target_m, drag_point_m;  ///< where it is pulled to, and from
  bool occluder = false;            ///< the person's board is in front of the tracking camera
  std::string phase;                ///< the main robot's phase
  std::string outcome;              ///< at the end: "success" or the failure reason
  std::vector<std::string> messages;  ///< the latest notes for the HUD (saved files, refusals)
};

struct ViewSessionOptions {
  bool paused = false;
  double speed = 1.0;                        ///< 0: as fast as the machine goes (no pacing)
  std::optional<std::filesystem::path> log;  ///< the JSONL log of `run --log`, of the current episode
  std::optional<std::uint64_t> max_ticks;    ///< stop stepping after this many ticks (--headless-steps)
  EpisodeSettings settings;                  ///< the tracker, a duration override
  bool randomized = false;                   ///< the scene's random ranges were sampled (for the replay command)
};

class ViewSession {
 public:
  /// Builds the episode on the simulation thread and waits until it stands at t = 0. Throws what
  /// Episode throws (a mesh, a URDF, the EGL context) and std::runtime_error for an unwritable log.
  ViewSession(const Scene& scene, std::filesystem::path scene_file, ViewSessionOptions options);
  /// Stops the simulation thread (stop()).
  ~ViewSession();
  /// Stops the simulation thread where it is; summary() then holds the episode as it stood.
  void stop();
  ViewSession(const ViewSession&) = delete;
  ViewSession& operator=(const ViewSession&) = delete;

  /// The world as of the last tick. Rethrows the simulation thread's error, if it had one.
  ViewFrame latest() const;
  /// The simulated world at t = 0, for building a renderer's view of its meshes (WorldView) before
  /// start(): the simulation thread does not step it until then.
  const physics::World& world_at_start() const;
  /// Lets the simulation thread step (paused or not, as the options say).
  void start();
  const EpisodeModel& model() const { return *model_; }

  // ---- controls: applied by the simulation thread before its next tick ----
  void set_paused(bool paused);
  void toggle_pause();
  /// One control tick, while paused.
  void step_once();
  /// Back to t = 0 with the same seed, or with the next one.
  void reset();
  void next_seed();
  /// Simulated seconds per wall second; 0 for as fast as the machine goes.
  void set_speed(double speed);
  /// Blocks until the simulation thread has stepped `tick` ticks since the start (ViewFrame::tick),
  /// the episode is done, or it failed.
  void wait_for_tick(std::uint64_t tick);
  /// Blocks until the episode is done (or max_ticks stepped, or it failed).
  void wait_done();

  // ---- the person's hand ----
  /// Grabs the body a pixel of the given segment id shows (physics::segment: an object or a robot
  /// link; others are ignored) at the world point seen there: from the next tick a bounded-force
  /// spring pulls that point towards the drag target.
  void grab(std::int32_t segment, const Eigen::Vector3d& point_world);
  void drag_to(const Eigen::Vector3d& target_world);
  void release();
  /// Takes an object and puts it down moved by `displacement_world` (a `move_object`).
  void move_object(std::int32_t segment, const Eigen::Vector3d& displacement_world);
  /// A board between the tracking camera and the target, or away again.
  void toggle_occluder();

  /// Writes the scene with this episode's interactions as scripted perturbations and the episode's
  /// seed: `run` on it replays what happened. Written to `folder`/<scene>_view_seed<N>_<k>.json,
  /// with the scene's relative paths rebased. Returns the file; throws std::runtime_error when it
  /// cannot be written.
  std::filesystem::path save_scene(const std::filesystem::path& folder);
  /// The `thorgrasp run` command line that replays a saved scene.
  std::string replay_command(const std::filesystem::path& saved) const;
  /// The episode's summary (as `run` prints it): when it is done, or after stop(); null before.
  nlohmann::json summary() const;

 private:
  struct Command;
  class Feed;
  void simulate();
  void note(std::string message);
  void push(Command command);

  std::filesystem::path scene_file_;
  ViewSessionOptions options_;
  std::unique_ptr<EpisodeModel> model_;
  std::thread thread_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<Command> commands_;
  ViewFrame frame_;
  std::shared_ptr<const ViewCameraFrame> camera_;
  std::vector<ViewCameraFrame::Sample> history_;
  std::vector<physics::PerturbationSpec> interactions_;  ///< the current episode's, as the world has them now
  std::map<std::string, Eigen::Vector3d> move_rpy_deg_;  ///< each move's goal angles, as the scene writes them
  nlohmann::json summary_;
  const physics::World* world_at_start_ = nullptr;
  bool ready_ = false, started_ = false, stop_ = false;
  std::uint64_t ticks_ = 0;
  int saved_ = 0;
  std::exception_ptr error_;
};

}  // namespace thorgrasp::app
