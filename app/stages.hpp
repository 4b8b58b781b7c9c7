#pragma once
// The stages of one control tick, each a function of the episode's const model and the part of
// the state it owns, with typed inputs and outputs (docs/design.md, "Anatomy of a tick"):
//
//   stage     file                   rate                     in -> out
//   obstacles app/stage_obstacles.cpp detection camera (5 Hz) world, measured q -> the obstacle map (other objects)
//   camera    app/stage_camera.cpp   tracking camera (30 Hz)  world -> CameraFrame (RGB-D + segmentation)
//   track     app/stage_track.cpp    tracking camera          RgbdFrame without the robots (measured q), kinematic-map guess -> TrackOutput (cuboid)
//   observe   app/stage_observe.cpp  control (120 Hz)         q_t, cuboid -> the robot's grasp candidates
//   control   app/stage_control.cpp  control                  q_t, width, cuboid, candidates, partner -> GraspOutput
//   command   app/stage_command.cpp  every physics step       GraspOutput / script -> motor targets
//   physics   app/stage_physics.cpp  physics (240 Hz)         world -> world after dt
//
// app/episode.cpp calls them in this order and publishes what each produced to the subscribers.

#include <chrono>
#include <cstdint>
#include <functional>
#include <future>
#include <nlohmann/json_fwd.hpp>
#include <memory>
#include <optional>
#include <random>
#include <vector>

#include "app/episode_model.hpp"
#include "app/target_detection.hpp"
#include "app/worker.hpp"
#include "grasp/grasp_controller.hpp"
#include "grasp/observer.hpp"
#include "perception/tracker.hpp"
#include "physics/camera_noise.hpp"
#include "physics/renderer.hpp"
#include "physics/world.hpp"
#include "perception/obstacle_map.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

struct RobotsInView;

// ---- noise ----

/// A camera's noise stream: its rng and the Gaussian fields of the next frame. The fields depend on
/// the stream alone, not on the images, so they are drawn on another thread while the rest of the
/// tick runs; the frames are those of drawing them in place (physics::apply_noise). The tracking
/// camera has one, the obstacles stage's detection frames another.
class CameraNoise {
 public:
  CameraNoise() = default;
  CameraNoise(const CameraNoise&) = delete;
  CameraNoise& operator=(const CameraNoise&) = delete;
  CameraNoise(CameraNoise&&) = default;             ///< the fields being drawn move with the stream
  CameraNoise& operator=(CameraNoise&&) = default;  ///< (a replaced draw is waited for: std::async's future)
  ~CameraNoise() { reset(0); }
  /// The stream from `seed`; fields drawn ahead are dropped.
  void reset(std::uint64_t seed);
  /// Adds the noise to a frame of the camera and starts drawing the next frame's fields.
  void apply(const physics::CameraSpec& camera, perception::RgbdFrame& frame);

  /// apply() in parts, for the depth and the colour on two threads: begin() takes this frame's
  /// fields; then apply_depth() (the only draws from the stream) and apply_colour() may run at the
  /// same time, each writing its own image; finish(), after both, starts drawing the next frame's
  /// fields. The frame is the one apply() makes.
  void begin(const physics::CameraSpec& camera);
  void apply_depth(const physics::CameraSpec& camera, cv::Mat& depth_m);
  void apply_colour(const physics::CameraSpec& camera, cv::Mat& rgb) const;
  /// With a worker, the next fields are drawn there after what it was handed before; else on a
  /// thread of their own.
  void finish(const physics::CameraSpec& camera, Worker* worker = nullptr);

 private:
  std::mt19937_64 rng_;
  std::future<physics::NoiseFields> next_;  ///< the next frame's fields, when drawn ahead
  physics::NoiseFields current_;            ///< this frame's, from begin() to the next begin()
};

// ---- obstacles ----

/// What the obstacles stage owns: the map of the other objects on the table and the robots'
/// self-filters (which of the detection camera's points are the robots' own links).
struct ObstacleState {
  perception::ObstacleMap map;
  std::vector<grasp::SelfFilter> self_filters;   ///< one per robot (RobotsInView order)
  CameraNoise noise;                             ///< the detection camera's noise for these frames
  double next_s = 0.0;                           ///< the detection camera's next frame
  std::vector<grasp::Cuboid> cuboids;            ///< the map as the controllers see it
  std::uint64_t frames = 0;                      ///< detection frames read
  std::vector<perception::OrientedBox> first_detections;   ///< the first frame's detections (the target's too), for scoring
  double ms = 0.0;  ///< wall time of the last frame, from its render to the map's update
  std::chrono::steady_clock::time_point started;  ///< when the last frame's render began
};

/// Whether the scene keeps an obstacle map: a detection camera, obstacles enabled, a controlled robot.
bool keeps_obstacles(const EpisodeModel& model);
/// The obstacles stage at the start of an episode (the map empty, the first frame due at t = 0).
/// `robots` must outlive the state (the self-filters refer to its collision models).
ObstacleState make_obstacle_state(const EpisodeModel& model, const RobotsInView& robots, std::uint64_t seed);
/// Whether the detection camera's next frame is due at time t_s.
bool obstacles_due(const ObstacleState& state, double t_s);
/// One detection frame, in two halves. The first, on the episode's thread (it renders): the clean
/// frame, and the self-filters moved to the robots' measured configurations (`robots` already at
/// this moment's joint readings).
perception::RgbdFrame capture_obstacle_frame(ObstacleState& state, const EpisodeModel& model, const physics::World& world,
                                             physics::WorldView& view, const RobotsInView& robots);
/// The second: the frame's noise (the state's stream), the robots' own points filtered out, the
/// objects detected, the map updated with the target's box as the tracker last had it
/// (`target_lost`: the tracker has lost it since). It reads the model and writes the frame and the
/// state alone, so it may run on another thread while the episode's thread goes on, until
/// something reads the map. No ground truth.
void update_obstacle_map(ObstacleState& state, const EpisodeModel& model, perception::RgbdFrame& frame,
                         const std::optional<perception::OrientedBox>& target, bool target_lost, double t_s);
/// The obstacle map as the robots believe it: per obstacle its id, box (centre, orientation, edge
/// lengths) and the times it was first and last seen. For the summary and the log.
nlohmann::json obstacles_json(const perception::ObstacleMap& map);

// ---- camera ----

/// One tracking-camera frame.
struct CameraFrame {
  std::uint64_t index = 0;          ///< 0: the frame the tracker is initialized with
  double t_s = 0.0;                 ///< simulated time it was taken at
  physics::RenderOutput render;     ///< RGB-D as a camera driver gives it, and the segmentation (ground truth)
  double render_ms = 0.0;           ///< wall time of the render, noise included
  double noise_ms = 0.0;            ///< of which the noise model
};

/// Whether the tracking camera takes its next frame at time t_s.
bool camera_due(const EpisodeModel& model, double t_s, std::uint64_t next_frame);
/// Renders the tracking camera, without its noise (CameraNoise adds it).
CameraFrame render_camera(const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
                          std::uint64_t index);

// ---- track ----

/// What the track stage owns: the tracker of the target and where it started.
struct TrackerState {
  std::unique_ptr<perception::ObjectTracker> tracker;  ///< null with TrackerKind::None
  std::optional<TargetDetection> detection;            ///< the top-down detection of the target at t = 0
  std::mt19937_64 redetect_rng;                         ///< the detection camera's noise after t = 0
  double next_redetect_s = 0.0;                         ///< while lost, the detection camera is read from then
  int reacquisitions = 0;                               ///< losses ended by a re-detection
  std::vector<grasp::SelfFilter> self_filters;          ///< one per robot (RobotsInView order); empty: none
  perception::RgbdFrame input;                          ///< the last frame as the tracker read it
};

/// What the track stage produced for one frame.
struct TrackOutput {
  perception::TrackResult result;                 ///< frame 0: the detected pose
  std::optional<perception::Pose> guess;          ///< the kinematic map it was given (nullopt on frame 0)
  std::optional<grasp::TrackedCuboid> cuboid;     ///< what the controllers see: nullopt while lost
  double ms = 0.0;                                ///< wall time of track() (0 on frame 0)
  int robot_points = 0;                           ///< depth points taken out as the robots' own
  double self_filter_ms = 0.0;                    ///< wall time of taking them out
};

/// The tracker of a kind, with the scene's settings. Null for TrackerKind::None.
std::unique_ptr<perception::ObjectTracker> make_tracker(TrackerKind kind, const perception::TrackerConfig& config);
/// The robots' self-filters for the tracking camera (none when the scene's tracker/self_filter is off).
std::vector<grasp::SelfFilter> make_tracker_self_filters(const EpisodeModel& model, const RobotsInView& robots);
/// The frame with the depth of every point on a robot (state.self_filters at the robots' measured
/// configurations) set to 0, no return. Only the pixels near the target are read: the last tracked
/// cuboid's image doubled in size and grown by 16 px, or the whole image without one.
perception::RgbdFrame without_robot_points(const perception::RgbdFrame& frame,
                                           const std::vector<grasp::SelfFilter>& filters,
                                           const std::optional<grasp::TrackedCuboid>& last, int* removed);
/// What filter_robot_points took out of a frame's depth.
struct SelfFiltered {
  int robot_points = 0;  ///< depth points taken out as the robots' own
  double ms = 0.0;       ///< wall time of taking them out (0 with no self-filter)
};
/// The track stage's depth half: the tracker's input depth (state.input.depth_m) is the frame's
/// without the robots' points (state.self_filters moved to `robots`' measured configurations,
/// around `last`, the cuboid tracked in the frame before), or the frame's own with no self-filter.
/// It writes state.input.depth_m and the self-filters alone, so it may run on another thread
/// beside track()'s search of the colour image, until track() calls its depth_ready().
SelfFiltered filter_robot_points(TrackerState& state, const perception::RgbdFrame& frame, const RobotsInView& robots,
                                 const std::optional<grasp::TrackedCuboid>& last);
/// Frame 0 initializes the tracker from the detection; later frames track from the guess. The
/// tracker reads state.input: its colour image and camera set by the caller, its depth once
/// `depth_ready()` has returned (filter_robot_points done). TrackOutput::ms leaves the wait out.
/// Precondition: state.tracker and state.detection are set.
TrackOutput track(TrackerState& state, const CameraFrame& frame, const std::optional<perception::Pose>& guess,
                  const std::function<void()>& depth_ready);
/// The objects of a detection camera's frame without the points inside the robots' self-filters
/// (moved to the measured configurations by the caller): a hand over the table is no object.
/// With no filters, every object.
std::vector<perception::DetectedObject> detect_without_robots(const perception::RgbdFrame& top_down,
                                                           const perception::DetectionConfig& config,
                                                           const std::vector<grasp::SelfFilter>& self_filters);
/// While the tracker is lost, every redetect_interval_s: the detection camera's frame without the
/// robots' points (state.self_filters, as track() left them), its objects, those that match the
/// target's size (perception::match_detections), and the tracker's re-acquisition from each,
/// nearest the last estimate first, until one succeeds. On success sets out's pose and cuboid and
/// counts state.reacquisitions. No ground truth: the detection camera's image, the robots' measured
/// joints and the target's size.
void redetect(TrackerState& state, const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
              const CameraFrame& frame, TrackOutput& out);

// ---- observe and control (per controlled robot) ----

/// The mutable half of a controlled robot: its candidate set, its controller, what it said last.
struct ControlledRobotState {
  grasp::GraspObserver observer;
  grasp::GraspController controller;
  grasp::GraspOutput last;            ///< the controller's output of the last control tick
  grasp::HandOverMessage message;     ///< what it published to its hand-over partner last
  double control_ms = 0.0;            ///< wall time of its last observe + control
  double observe_ms = 0.0;            ///< of which observe
};

/// A controlled robot as the episode starts: candidates seeded at home, the controller at rest.
ControlledRobotState make_controlled_robot(const EpisodeModel& model, std::size_t controlled, std::uint64_t seed);

/// Every robot's collision model and kinematics, for keeping the others away (the environment).
struct RobotsInView {
  std::vector<grasp::CollisionModel> collision;
  std::vector<grasp::Kinematics> kinematics;   ///< at the measured configurations of this tick
};
RobotsInView make_robots_in_view(const EpisodeModel& model);
/// Moves every robot's kinematics to its measured configuration.
void update_robots_in_view(RobotsInView& robots, const physics::World& world);

/// The control tick's input of one controlled robot: what its sensors say (q_t, the gripper
/// width), the tracked cuboid, the table, the other robots and the obstacles, and its partners'
/// latest messages.
grasp::GraspInput control_input(const EpisodeModel& model, std::size_t controlled, const physics::World& world,
                                const std::optional<grasp::TrackedCuboid>& cuboid, const RobotsInView& robots,
                                const std::vector<grasp::Cuboid>& obstacles,
                                const std::vector<ControlledRobotState>& states, double t_s);

/// The observe stage: the controller reads its measurements and says what it needs observed; the
/// observer then takes one step of every candidate towards that cuboid from q_t (paper: the
/// grasp configuration observer). Nothing is observed while the controller does not look for a grasp.
void observe(ControlledRobotState& robot, const grasp::GraspInput& input, double dt_s);
/// The control stage: the controller follows the observer's candidates (backstepping, gripper
/// phases), candidates it gave up are re-seeded, and its hand-over message is published.
const grasp::GraspOutput& control(ControlledRobotState& robot, const grasp::GraspInput& input, double dt_s);

// ---- command ----

/// Joint targets of a scripted robot at time t: linear between keyframes, from home before the first.
physics::RobotCommand scripted_command(const physics::RobotSpec& spec, const std::vector<JointKeyframe>& script, double t_s);
/// The command stage for scripted robots (every physics step).
void command_scripted(const EpisodeModel& model, physics::World& world, double t_s);
/// The command stage for a controlled robot (every control tick): its motors; the perturbations that
/// wait for its phase are raised.
void command_controlled(const EpisodeModel& model, physics::World& world, std::size_t controlled,
                        const grasp::GraspOutput& output);

// ---- physics ----

/// One physics step (perturbation actors, motors, Bullet); returns its wall time in µs.
double step_physics(physics::World& world);

}  // namespace thorgrasp::app
