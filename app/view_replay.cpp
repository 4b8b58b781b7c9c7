#include "app/view_replay.hpp"

#include <algorithm>
#include <fstream>
#include <stdexcept>

#include "physics/world_view.hpp"

namespace thorgrasp::app {

namespace {
using nlohmann::json;

// A log line's key, or an error naming the file, the line and the key.
const json& key(const json& node, const char* name, const std::string& where) {
  if (!node.is_object() || !node.contains(name)) throw std::invalid_argument(where + ": missing key \"" + name + "\"");
  return node.at(name);
}

Eigen::Isometry3d pose_of(const json& pose, const std::string& where) {
  const json& p = key(pose, "position", where);
  const json& q = key(pose, "quat_wxyz", where);
  if (!p.is_array() || p.size() != 3 || !q.is_array() || q.size() != 4) throw std::invalid_argument(where + ": expected a pose");
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(p[0].get<double>(), p[1].get<double>(), p[2].get<double>());
  T.linear() = Eigen::Quaterniond(q[0].get<double>(), q[1].get<double>(), q[2].get<double>(), q[3].get<double>()).normalized().toRotationMatrix();
  return T;
}
}  // namespace

ViewReplay::ViewReplay(const Scene& scene, const std::filesystem::path& log)
    : log_(log), model_(std::make_unique<EpisodeModel>(make_episode_model(scene, {}))),
      world_(std::make_unique<physics::World>(model_->scene)) {
  std::ifstream in(log);
  if (!in) throw std::invalid_argument(log.string() + ": cannot read the log to replay");
  const std::size_t robot_count = model_->scene.robots.size(), object_count = model_->scene.objects.size();
  int number = 0;
  for (std::string text; std::getline(in, text);) {
    ++number;
    if (text.empty()) continue;
    const std::string where = log.string() + ":" + std::to_string(number);
    try {
      const json line = json::parse(text);
      Frame f;
      f.t_s = key(line, "t", where).get<double>();
      if (!frames_.empty() && f.t_s < frames_.back().t_s) throw std::invalid_argument(where + ": time goes back");
      const json& objects = key(line, "objects", where);
      if (objects.size() != object_count) {
        throw std::invalid_argument(where + ": " + std::to_string(objects.size()) + " objects, the scene has " +
                                    std::to_string(object_count) + " (a log of another scene?)");
      }
      for (std::size_t o = 0; o < object_count; ++o) {
        if (key(objects[o], "name", where) != model_->scene.objects[o].name) {
          throw std::invalid_argument(where + ": object " + std::to_string(o) + " is " + objects[o]["name"].dump() +
                                      ", the scene's is \"" + model_->scene.objects[o].name + "\" (a log of another scene?)");
        }
        f.objects.push_back(pose_of(objects[o], where));
      }
      const json& robots = key(line, "robots", where);
      if (robots.size() != robot_count) throw std::invalid_argument(where + ": the robots are not the scene's");
      for (std::size_t r = 0; r < robot_count; ++r) {
        const json& robot = robots[r];
        if (key(robot, "name", where) != model_->scene.robots[r].name) throw std::invalid_argument(where + ": the robots are not the scene's");
        const std::vector<double> q = key(robot, "q", where).get<std::vector<double>>();
        if (static_cast<Eigen::Index>(q.size()) != world_->robot_state(r).q_rad.size()) {
          throw std::invalid_argument(where + ": robot \"" + model_->scene.robots[r].name + "\" has " +
                                      std::to_string(world_->robot_state(r).q_rad.size()) + " arm joints, the line " +
                                      std::to_string(q.size()));
        }
        f.q.push_back(Eigen::Map<const Eigen::VectorXd>(q.data(), static_cast<Eigen::Index>(q.size())));
        f.gripper_width_m.push_back(key(robot, "gripper_width_m", where).get<double>());
        f.phases.push_back(robot.value("phase", std::string()));
        f.followed.push_back(robot.contains("followed") ? std::optional(pose_of(robot["followed"].at("tcp"), where)) : std::nullopt);
      }
      f.active_events = line.value("active_events", std::vector<std::string>{});
      for (const json& o : line.value("obstacles", json::array())) {
        const json& c = key(o, "centre_m", where);
        perception::OrientedBox box;
        box.T_world_box = pose_of({{"position", c}, {"quat_wxyz", key(o, "quat_wxyz", where)}}, where);
        const std::vector<double> size = key(o, "size_m", where).get<std::vector<double>>();
        if (size.size() != 3) throw std::invalid_argument(where + ": an obstacle's size_m has " + std::to_string(size.size()) + " values");
        box.size_m = Eigen::Vector3d(size[0], size[1], size[2]);
        f.obstacles.push_back(box);
      }
      if (line.contains("tracker")) {
        const json& tracker = line["tracker"];
        f.tracked = pose_of(key(tracker, "pose", where), where);
        f.lost = tracker.value("lost", false);
        f.score = tracker.value("score_2d", 0.0);
        f.rmse_m = tracker.value("rmse_m", 0.0);
        f.tracker = tracker.value("name", std::string());
      }
      frames_.push_back(std::move(f));
    } catch (const json::exception& e) {
      throw std::invalid_argument(where + ": " + e.what());
    }
  }
  if (frames_.empty()) throw std::invalid_argument(log.string() + ": no frames to replay");

  // The error strip over the whole episode.
  const std::size_t main_robot = model_->controlled.empty() ? 0 : model_->controlled[model_->main].robot;
  for (const Frame& f : frames_) {
    ViewCameraFrame::Sample s;
    s.t_s = f.t_s;
    if (f.tracked) s.error_mm = 1e3 * (f.tracked->translation() - f.objects[model_->target].translation()).norm();
    s.lost = f.lost;
    if (!model_->controlled.empty()) s.phase = f.phases[main_robot];
    history_.push_back(s);
  }
}

ViewReplay::~ViewReplay() = default;

std::size_t ViewReplay::frame_at(double t_s) const {
  const auto after = std::upper_bound(frames_.begin(), frames_.end(), t_s + 1e-9, [](double t, const Frame& f) { return t < f.t_s; });
  return after == frames_.begin() ? 0 : static_cast<std::size_t>(after - frames_.begin() - 1);
}

ViewFrame ViewReplay::frame(std::size_t index, physics::WorldView& view) {
  const Frame& f = frames_.at(index);
  ViewFrame out;
  out.world.t_s = f.t_s;
  out.world.object_poses = f.objects;
  for (std::size_t r = 0; r < f.q.size(); ++r) {
    world_->set_joint_positions(r, f.q[r], 0.5 * f.gripper_width_m[r]);
    out.world.link_poses.push_back(world_->link_poses(r));
  }
  out.t_s = f.t_s;
  out.duration_s = duration_s();
  out.tick = index;
  out.done = index + 1 == frames_.size();
  if (!model_->controlled.empty()) out.phase = f.phases[model_->controlled[model_->main].robot];

  // The tracking camera's view of these poses, and what the tracker and the observer said.
  auto camera = std::make_shared<ViewCameraFrame>();
  camera->index = index;
  const physics::RenderOutput rendered = view.render_clean(model_->tracking().model, out.world, physics::RenderImages::Colour | physics::RenderImages::Depth);
  camera->rgb = rendered.frame.rgb;
  camera->depth_m = rendered.frame.depth_m;
  FrameOverlay& overlay = camera->overlay;
  overlay.hud.time_s = f.t_s;
  overlay.hud.lines.push_back("replay of " + log_.filename().string() + ": frame " + std::to_string(index + 1) + " / " +
                              std::to_string(frames_.size()));
  overlay.hud.lines.push_back(f.active_events.empty() ? "no perturbation" : "perturbation: " + f.active_events.front());
  for (std::size_t r = 0; r < f.phases.size(); ++r) {
    if (!f.phases[r].empty()) overlay.hud.lines.push_back(model_->scene.robots[r].name + ": " + f.phases[r]);
    if (f.followed[r]) overlay.candidates.push_back({{{*f.followed[r], true}}, 0, {}});
  }
  overlay.obstacles = f.obstacles;
  if (!f.obstacles.empty()) overlay.hud.lines.push_back("obstacles: " + std::to_string(f.obstacles.size()));
  if (f.tracked) {
    FrameOverlay::Track track;
    track.result.lost = f.lost;
    track.result.score_2d = f.score;
    track.result.fitness_rmse_m = f.rmse_m;
    track.T_world_estimate = *f.tracked;
    track.T_world_true = f.objects[model_->target];
    overlay.track = track;
    char text[128];
    std::snprintf(text, sizeof text, "%s: %s  score %.2f  rmse %.1f mm", f.tracker.c_str(), f.lost ? "LOST" : "tracking", f.score,
                  1e3 * f.rmse_m);
    overlay.hud.lines.push_back(text);
  }
  camera->history = history_;
  out.camera = std::move(camera);
  return out;
}

}  // namespace thorgrasp::app
