#pragma once
// The const half of an episode (MuJoCo's mjModel, Pinocchio's Model): the loaded scene, the
// controllers' robot models, each controlled robot's settings and hand-over partners, the rates.
// Built once from a validated scene; an Episode (app/episode.hpp) holds the state that changes.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "grasp/grasp_controller.hpp"
#include "grasp/robot_model.hpp"
#include "perception/camera_model.hpp"
#include "app/scene.hpp"

namespace thorgrasp::app {

/// The tracker that follows the target in an episode.
enum class TrackerKind {
  None,         ///< no tracker (scripted scenes; the grasp controllers then see nothing)
  ThorGicp,     ///< THOR + the project's G-ICP
  ThorGicpPcl,  ///< THOR + pcl::GeneralizedIterativeClosestPoint
  Particle,     ///< PCL's KLD particle filter (the paper's baseline)
};
/// "none", "thor-gicp", "thor-gicp-pcl", "particle".
const char* tracker_name(TrackerKind kind);
/// The kind of a name as users type it. Throws std::invalid_argument for an unknown one.
TrackerKind parse_tracker(const std::string& name);

/// What the command line adds to a scene for one episode.
struct EpisodeSettings {
  std::optional<double> duration_s;       ///< overrides the scene's episode length
  TrackerKind tracker = TrackerKind::ThorGicp;
  std::optional<std::size_t> target;      ///< the tracked object when no robot has a grasp task (default 0)
  bool detect = false;                    ///< detect the target at t = 0 even without a tracker (track-eval)
};

/// A robot driven by the grasp controller, as the episode sets it up.
struct ControlledRobotModel {
  std::size_t robot = 0;             ///< index into Scene::robots
  grasp::GraspConfig config;         ///< the scene's grasp settings with this robot's task applied
  grasp::GraspPlan plan;             ///< carry poses, give / take
  std::optional<std::size_t> giver;  ///< hand-over taker: the giver (index into EpisodeModel::controlled)
  std::optional<std::size_t> taker;  ///< hand-over giver: the taker (index into EpisodeModel::controlled)
};

/// Everything an episode of a scene needs that does not change while it runs.
struct EpisodeModel {
  Scene scene;
  EpisodeSettings settings;
  std::vector<grasp::RobotModel> robots;            ///< the controllers' models, one per scene robot (from the URDFs)
  std::vector<ControlledRobotModel> controlled;     ///< robots with a grasp task, in scene order
  std::size_t main = 0;                             ///< the controlled robot whose grasp counts: a hand-over's taker, else the first
  std::size_t target = 0;                           ///< the tracked object (index into Scene::objects)
  std::size_t tracking_camera = 0;                  ///< index into Scene::cameras
  perception::CameraModel overview;                 ///< the video's second view
  grasp::Cuboid table;                              ///< the table as the controllers know it (workspace calibration)
  double duration_s = 0.0;
  double dt_s = 0.0;                                ///< physics step
  std::uint64_t total_steps = 0;                    ///< physics steps of the episode
  int steps_per_control = 1;                        ///< physics steps per control tick
  double control_dt_s = 0.0;                        ///< steps_per_control * dt_s
  double frame_period_s = 0.0;                      ///< 1 / tracking camera rate

  const physics::CameraSpec& tracking() const { return scene.cameras[tracking_camera]; }
};

/// Builds the model of an episode of `scene`. Throws std::runtime_error naming the file when the
/// scene has no tracking camera or a robot description cannot be loaded.
EpisodeModel make_episode_model(Scene scene, EpisodeSettings settings);

/// The observer seed of a controlled robot for an episode seed (each robot its own stream).
std::uint64_t observer_seed(std::uint64_t episode_seed, std::size_t robot);

}  // namespace thorgrasp::app
