#include "app/episode_log.hpp"

#include "app/output.hpp"

namespace thorgrasp::app {

using nlohmann::json;

EpisodeLog::EpisodeLog(const std::filesystem::path& file) : file_(file), out_(open_output(file, "log")) {}

void EpisodeLog::on_reset(const Episode& episode) {
  visibility_ = TargetVisibility(episode.model().target);
  if (written_) out_ = open_output(file_, "log");
  written_ = false;
}

void EpisodeLog::on_frame(const Episode& episode, const SensedFrame& frame) {
  const EpisodeModel& m = episode.model();
  const physics::World& world = episode.world();
  json line = {{"t", frame.camera.t_s},
               {"frame", frame.camera.index},
               {"active_events", world.active_events()},
               {"target_visible_fraction", visibility_.fraction(frame.camera)}};
  // Every robot as its encoders report it, and the held object (ground truth).
  for (std::size_t r = 0; r < m.scene.robots.size(); ++r) {
    const physics::RobotState state = world.robot_state(r);
    const auto held = world.held_object(r);
    line["robots"].push_back({{"name", m.scene.robots[r].name},
                              {"q", vec_json(state.q_rad)},
                              {"gripper_width_m", state.gripper_width_m},
                              {"tcp", pose_json(state.T_world_tcp)},
                              {"held_object", held ? json(m.scene.objects[*held].name) : json(nullptr)}});
  }
  // The controlled robots: phase, command and the followed candidate of the last control tick.
  for (std::size_t i = 0; i < episode.robots().size(); ++i) {
    const ControlledRobotState& c = episode.robots()[i];
    json& robot = line["robots"][m.controlled[i].robot];
    robot["phase"] = grasp::phase_name(c.last.phase);
    robot["backstep"] = c.last.backstep;
    if (c.last.backstep) robot["blocking"] = c.last.blocking;
    robot["retries"] = c.controller.retries();
    const auto chosen = c.controller.chosen();
    robot["candidate"] = chosen ? json(*chosen) : json(nullptr);
    robot["q_command"] = vec_json(c.last.q_target);
    if (chosen) {
      const grasp::GraspCandidate& g = c.observer.candidates()[static_cast<std::size_t>(*chosen)];
      robot["followed"] = {{"q", vec_json(g.q)},
                           {"age", g.age},
                           {"feasible", g.feasible},
                           {"inside", g.inside},
                           {"centre_distance_m", g.centre_distance_m},
                           {"min_distance_m", g.min_distance_m},
                           {"tcp", pose_json(g.T_world_tcp)}};
    }
  }
  for (std::size_t o = 0; o < m.scene.objects.size(); ++o) {
    json pose = pose_json(world.object_pose(o));
    pose["name"] = m.scene.objects[o].name;
    line["objects"].push_back(pose);
  }
  if (frame.track) {
    const perception::TrackResult& tracked = frame.track->result;
    line["tracker"] = {{"name", episode.tracker().tracker->name()},
                       {"pose", pose_json(tracked.T_world_object * episode.tracker().detection->T_detected_true)},
                       {"lost", tracked.lost},
                       {"score_2d", tracked.score_2d},
                       {"rmse_m", tracked.fitness_rmse_m}};
  }
  // The obstacle map as the robots believe it (updated at the detection camera's rate).
  if (episode.obstacles()) line["obstacles"] = obstacles_json(episode.obstacles()->map);
  // What the person (or the script) does with a force: the spring of a drag, displace_arm, move_object.
  for (std::size_t i = 0; i < world.events().size(); ++i) {
    const physics::EventState& event = world.events()[i];
    if (event.status != physics::EventState::Status::Active || event.force_n.isZero()) continue;
    line["forces"].push_back({{"event", event.name},
                              {"type", event.type},
                              {"body", world.scene().perturbations[i].body()},
                              {"force_n", vec_json(event.force_n)}});
  }
  out_ << line.dump() << '\n';
  written_ = true;
}

}  // namespace thorgrasp::app
