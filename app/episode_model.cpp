#include "app/episode_model.hpp"

#include <cmath>
#include <stdexcept>

namespace thorgrasp::app {

const char* tracker_name(TrackerKind kind) {
  switch (kind) {
    case TrackerKind::None: return "none";
    case TrackerKind::ThorGicp: return "thor-gicp";
    case TrackerKind::ThorGicpPcl: return "thor-gicp-pcl";
    case TrackerKind::Particle: return "particle";
  }
  return "?";
}

TrackerKind parse_tracker(const std::string& name) {
  for (TrackerKind kind : {TrackerKind::None, TrackerKind::ThorGicp, TrackerKind::ThorGicpPcl, TrackerKind::Particle}) {
    if (name == tracker_name(kind)) return kind;
  }
  throw std::invalid_argument("unknown tracker '" + name + "' (expected thor-gicp, thor-gicp-pcl, particle or none)");
}

std::uint64_t observer_seed(std::uint64_t episode_seed, std::size_t robot) {
  return episode_seed * 0x9E3779B97F4A7C15ull + 101 + robot;
}

namespace {

// The overview camera of the scene, or a default one looking at the table from the front right.
perception::CameraModel overview_camera(const Scene& scene, const perception::CameraModel& tracking) {
  if (const auto* cam = scene.camera_with_role(physics::CameraSpec::Role::Overview)) return cam->model;
  perception::CameraModel model;
  model.K = tracking.K;
  model.T_world_cam = perception::look_at({1.5, -1.1, 0.9}, {0.35, 0.0, 0.2});
  return model;
}

// The table as the controllers know it (static workspace calibration): a cuboid.
grasp::Cuboid table_cuboid(const physics::TableSpec& table) {
  grasp::Cuboid box;
  box.T_world_box.translation() = Eigen::Vector3d(table.center_xy_m.x(), table.center_xy_m.y(), table.top_z_m - 0.5 * table.size_m.z());
  box.half_extents_m = 0.5 * table.size_m;
  return box;
}

}  // namespace

EpisodeModel make_episode_model(Scene scene, EpisodeSettings settings) {
  EpisodeModel m;
  m.settings = settings;

  // Rates: physics at dt, control every steps_per_control steps, the tracking camera at its rate.
  const physics::CameraSpec* tracking = scene.camera_with_role(physics::CameraSpec::Role::Tracking);
  if (!tracking) throw std::runtime_error(scene.file.string() + ": the scene has no tracking camera");
  m.tracking_camera = static_cast<std::size_t>(tracking - scene.cameras.data());
  m.overview = overview_camera(scene, tracking->model);
  m.table = table_cuboid(scene.table);
  m.duration_s = settings.duration_s.value_or(scene.duration_s);
  m.dt_s = scene.physics.dt_s;
  m.total_steps = static_cast<std::uint64_t>(std::llround(m.duration_s / m.dt_s));
  m.steps_per_control = static_cast<int>(std::max(1L, std::lround(1.0 / (scene.grasp.control_rate_hz * m.dt_s))));
  m.control_dt_s = static_cast<double>(m.steps_per_control) * m.dt_s;
  m.frame_period_s = 1.0 / tracking->rate_hz;

  // The controllers' own models of the robots, from the same URDFs the simulator builds them from.
  for (const physics::RobotSpec& robot : scene.robots) {
    try {
      m.robots.push_back(grasp::load_urdf(robot.urdf_file, urdf_options(robot)));
    } catch (const grasp::RobotModelError& e) {
      throw std::runtime_error(scene.file.string() + ": robot '" + robot.name + "': " + e.what());
    }
  }

  // The target: the object of the first grasp task, else the one asked for, else the first object.
  m.target = settings.target.value_or(0);
  for (const RobotTask& task : scene.tasks) {
    if (task.grasp) {
      m.target = *scene.find_object(task.grasp->object);
      break;
    }
  }

  // Each robot with a grasp task: the scene's settings with its task applied.
  for (std::size_t r = 0; r < scene.robots.size(); ++r) {
    const physics::RobotSpec& robot = scene.robots[r];
    if (!scene.tasks[r].grasp) continue;
    const GraspTask& task = *scene.tasks[r].grasp;
    ControlledRobotModel c;
    c.robot = r;
    c.config = scene.grasp;   // the observer's seed is the episode's: set at each reset (make_controlled_robot)
    c.config.observer.grasp_height_fraction = task.height_fraction;
    if (task.min_approach_alignment) c.config.observer.min_approach_alignment = *task.min_approach_alignment;
    // In a hand-over each robot grasps from its own side, approaching towards the partner's base,
    // so the other half of the object stays free for the partner's hand.
    const std::string& partner_name = !task.give_to.empty() ? task.give_to : task.take_from;
    if (const std::optional<std::size_t> p = partner_name.empty() ? std::nullopt : scene.find_robot(partner_name)) {
      Eigen::Vector3d towards = scene.robots[*p].T_world_base.translation() - robot.T_world_base.translation();
      towards.z() = 0.0;
      if (towards.norm() > 1e-6) c.config.observer.approach_direction = towards.normalized();
    }
    c.plan = {task.carry_to, !task.give_to.empty(), !task.take_from.empty()};
    m.controlled.push_back(std::move(c));
  }

  // Hand-over partners by index, and the robot whose result counts: the taker, else the first.
  const auto controlled_index = [&](const std::string& name) -> std::optional<std::size_t> {
    for (std::size_t i = 0; i < m.controlled.size(); ++i) {
      if (scene.robots[m.controlled[i].robot].name == name) return i;
    }
    return std::nullopt;
  };
  for (std::size_t i = 0; i < m.controlled.size(); ++i) {
    const GraspTask& task = *scene.tasks[m.controlled[i].robot].grasp;
    if (!task.take_from.empty()) {
      m.controlled[i].giver = controlled_index(task.take_from);
      m.main = i;
    }
    if (!task.give_to.empty()) m.controlled[i].taker = controlled_index(task.give_to);
  }
  m.scene = std::move(scene);
  return m;
}

}  // namespace thorgrasp::app
