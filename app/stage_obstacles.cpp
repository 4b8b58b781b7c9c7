// The obstacles stage: the other objects on the table, from the detection camera at its rate.
#include <chrono>

#include "app/metrics.hpp"
#include "app/output.hpp"
#include "app/stages.hpp"
#include "perception/detection.hpp"

namespace thorgrasp::app {

bool keeps_obstacles(const EpisodeModel& model) {
  return model.scene.tracker.obstacles.enabled && !model.controlled.empty() &&
         model.scene.camera_with_role(physics::CameraSpec::Role::Detection) != nullptr;
}

ObstacleState make_obstacle_state(const EpisodeModel& model, const RobotsInView& robots, std::uint64_t seed) {
  ObstacleState state;
  state.map = perception::ObstacleMap(model.scene.tracker.obstacles);
  for (const grasp::CollisionModel& collision : robots.collision)
    state.self_filters.emplace_back(collision, model.scene.tracker.obstacles.self_padding_m);
  state.noise.reset(seed * 0x9E3779B97F4A7C15ull + 37);
  return state;
}

bool obstacles_due(const ObstacleState& state, double t_s) { return t_s >= state.next_s - 1e-9; }

perception::RgbdFrame capture_obstacle_frame(ObstacleState& state, const EpisodeModel& model, const physics::World& world,
                                             physics::WorldView& view, const RobotsInView& robots) {
  state.started = std::chrono::steady_clock::now();
  const physics::CameraSpec& camera = *model.scene.camera_with_role(physics::CameraSpec::Role::Detection);
  state.next_s += 1.0 / camera.rate_hz;
  physics::RenderOutput top = view.render_clean(camera.model, world);
  // The robots' own links as their measured joint angles place them.
  for (std::size_t r = 0; r < state.self_filters.size(); ++r) state.self_filters[r].update(robots.kinematics[r]);
  return std::move(top.frame);
}

void update_obstacle_map(ObstacleState& state, const EpisodeModel& model, perception::RgbdFrame& frame,
                         const std::optional<perception::OrientedBox>& target, bool target_lost, double t_s) {
  state.noise.apply(*model.scene.camera_with_role(physics::CameraSpec::Role::Detection), frame);
  const std::vector<perception::DetectedObject> detected =
      detect_without_robots(frame, model.scene.tracker.detection, state.self_filters);
  state.map.update(frame, detected, target, t_s, target_lost);
  if (state.frames == 0) {
    for (const perception::DetectedObject& d : detected) state.first_detections.push_back({d.T_world_box, d.size_m});
  }

  state.cuboids.clear();
  for (const perception::Obstacle& o : state.map.obstacles())
    state.cuboids.push_back({o.box.T_world_box, 0.5 * o.box.size_m});
  ++state.frames;
  state.ms = ms_since(state.started);
}

nlohmann::json obstacles_json(const perception::ObstacleMap& map) {
  nlohmann::json obstacles = nlohmann::json::array();
  for (const perception::Obstacle& o : map.obstacles()) {
    const Eigen::Vector3d c = o.box.T_world_box.translation();
    const Eigen::Quaterniond q(o.box.T_world_box.linear());
    obstacles.push_back({{"id", o.id},
                         {"centre_m", {c.x(), c.y(), c.z()}},
                         {"quat_wxyz", {q.w(), q.x(), q.y(), q.z()}},
                         {"size_m", {o.box.size_m.x(), o.box.size_m.y(), o.box.size_m.z()}},
                         {"first_seen_s", o.first_seen_s},
                         {"last_seen_s", o.last_seen_s}});
  }
  return obstacles;
}

}  // namespace thorgrasp::app
