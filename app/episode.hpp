#pragma once
// One episode of a scene as a steppable pipeline (MuJoCo's mj_step(m, d) in spirit): a const
// EpisodeModel and the mutable state of the world, the tracker and each controlled robot.
//
//   Episode episode(model);            // reset to t = 0: world built, target detected
//   episode.subscribe(log);            // log, video, metrics listen to what each stage produced
//   while (!episode.done()) episode.step();   // one control tick
//
// `run`, `track-eval` and `stress` (through `run`) drive this one Episode; docs/design.md,
// "Anatomy of a tick", lists the stages (app/stages.hpp) and where each lives.

#include <future>
#include <memory>
#include <optional>
#include <random>
#include <vector>

#include "app/episode_model.hpp"
#include "app/stages.hpp"
#include "app/worker.hpp"

namespace thorgrasp::app {

/// What one camera frame produced: the image and, with a tracker, the track stage's output.
struct SensedFrame {
  CameraFrame camera;
  std::optional<TrackOutput> track;
};

/// What one control tick produced, stage by stage.
struct TickOutput {
  std::uint64_t tick = 0;                 ///< index of the tick (0: the first after reset)
  double t_s = 0.0;                       ///< simulated time at its start
  std::vector<SensedFrame> frames;        ///< tracking-camera frames taken during the tick (at 30 Hz camera / 120 Hz control: 0 or 1)
  bool controlled = false;                ///< whether the observe and control stages ran (robots with grasp tasks)
  std::vector<grasp::GraspOutput> control;   ///< per controlled robot (EpisodeModel::controlled order)
  std::vector<double> physics_us;         ///< wall time of each physics step of the tick
};

class Episode;

/// Listens to an episode: the JSONL log, the video, the metrics and the summary are subscribers.
/// Each call happens when the stage's output exists, with the episode in the state it produced
/// it in (a frame is published before the tick's control runs, as a camera driver would deliver it).
class EpisodeSubscriber {
 public:
  virtual ~EpisodeSubscriber() = default;
  /// After reset: the world at t = 0, the target detected.
  virtual void on_reset(const Episode& episode) {}
  /// After the camera and track stages of a frame.
  virtual void on_frame(const Episode& episode, const SensedFrame& frame) {}
  /// After the observe, control and command stages of a tick (before its physics steps).
  virtual void on_control(const Episode& episode, const TickOutput& tick) {}
  /// After the whole tick.
  virtual void on_tick(const Episode& episode, const TickOutput& tick) {}
};

class Episode {
 public:
  /// Builds the state and resets it with the scene's seed. The model must outlive the episode.
  /// Throws std::runtime_error (naming the file) when a mesh, a URDF or the EGL context fails, or
  /// when tracking needs a detection camera that the scene does not have.
  explicit Episode(const EpisodeModel& model);
  ~Episode();
  Episode(const Episode&) = delete;
  Episode& operator=(const Episode&) = delete;

  /// Back to t = 0 with the scene's seed, or with another seed for the camera noise, the detection
  /// and the observers (the scene's `random` ranges are drawn when the scene is loaded, not here).
  void reset();
  void reset(std::uint64_t seed);
  /// Advances one control tick: steps_per_control physics steps (fewer at the very end).
  void step();
  /// Simulated time (s).
  double time() const;
  /// Whether the episode's duration has been simulated.
  bool done() const { return step_ >= model_->total_steps; }
  std::uint64_t seed() const { return seed_; }

  /// Adds a subscriber (not owned; it must outlive the episode's steps) and tells it of the
  /// episode as it is now (on_reset), so that its records start here.
  void subscribe(EpisodeSubscriber& subscriber);

  // ---- the human in the loop (thorgrasp view): perturbations added while the episode runs ----
  /// Appends a perturbation to the world's timeline (physics::World::add_perturbation): the world's
  /// scene().perturbations then hold what a scene file needs to replay it. A reset returns to the
  /// scene's own timeline. Throws std::invalid_argument for a name in use or a body the world lacks.
  std::size_t add_perturbation(physics::PerturbationSpec perturbation) {
    return world_->add_perturbation(std::move(perturbation));
  }
  /// Changes an added perturbation (a drag's targets, an occluder's hold): World::update_perturbation.
  void update_perturbation(std::size_t event, physics::PerturbationSpec perturbation) {
    world_->update_perturbation(event, std::move(perturbation));
  }

  // ---- read access to the state and to what each stage produced ----
  const EpisodeModel& model() const { return *model_; }
  const physics::World& world() const { return *world_; }
  /// The renderer's own view of the world, for subscribers that render more (the video's overview).
  physics::WorldView& view() const { return *view_; }
  const std::string& renderer() const { return renderer_description_; }
  const TrackerState& tracker() const { return tracker_; }
  /// What the controllers see now: the tracked cuboid, nullopt while lost (or without a tracker).
  const std::optional<grasp::TrackedCuboid>& tracked() const { return tracked_; }
  /// The obstacle map (the other objects on the table as the robots believe them); nullopt when
  /// the scene keeps none (keeps_obstacles). Complete between steps and in every callback.
  const std::optional<ObstacleState>& obstacles() const { return obstacles_; }
  const std::vector<ControlledRobotState>& robots() const { return robots_; }
  /// What the last step() produced.
  const TickOutput& last_tick() const { return tick_; }
  std::uint64_t frames() const { return frame_; }
  std::uint64_t physics_steps() const { return step_; }

 private:
  void sense(TickOutput& tick);
  void perceive(double t_s);
  /// Waits for the obstacle map's update that perceive() started, if one is running.
  void settle_obstacles();
  void observe_and_control(TickOutput& tick, double t_s);

  const EpisodeModel* model_;
  std::uint64_t seed_ = 0;
  std::unique_ptr<physics::Renderer> renderer_;   // the EGL context outlives resets
  std::string renderer_description_;
  std::unique_ptr<physics::World> world_;
  std::unique_ptr<physics::WorldView> view_;
  CameraNoise camera_noise_;
  TrackerState tracker_;
  std::optional<grasp::TrackedCuboid> tracked_;
  RobotsInView robots_in_view_;
  std::optional<ObstacleState> obstacles_;
  std::future<void> obstacles_update_;   ///< the detection frame's map update, while it runs beside the tick
  std::optional<perception::OrientedBox> last_target_;   ///< the target's box as last tracked (or detected)
  bool target_lost_ = false;                             ///< the tracker has lost the target since
  std::vector<ControlledRobotState> robots_;
  std::uint64_t step_ = 0, frame_ = 0, tick_index_ = 0;
  TickOutput tick_;
  std::vector<EpisodeSubscriber*> subscribers_;
  Worker depth_worker_;  ///< each frame's depth half (sense()); last, so that it ends first
};

}  // namespace thorgrasp::app
