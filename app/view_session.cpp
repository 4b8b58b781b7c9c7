#include "app/view_session.hpp"

#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>

#include "app/episode_log.hpp"
#include "app/episode_summary.hpp"
#include "app/output.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

namespace {
using Clock = std::chrono::steady_clock;
using nlohmann::json;

double seconds_between(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

json vec3(const Eigen::Vector3d& v) { return {v.x(), v.y(), v.z()}; }

// The scene-file JSON of a perturbation the viewer makes (docs/scene-format.md, "Perturbations").
json perturbation_json(const physics::PerturbationSpec& p, const std::map<std::string, Eigen::Vector3d>& rpy_deg) {
  json out = {{"type", p.type_name()}, {"name", p.name}, {"at_s", p.trigger.at_s}};
  std::visit(
      [&](const auto& action) {
        using T = std::decay_t<decltype(action)>;
        if constexpr (std::is_same_v<T, physics::DragBody>) {
          if (action.object.empty()) {
            out["robot"] = action.robot;
            out["link"] = action.link;
          } else {
            out["object"] = action.object;
          }
          out["grab_m"] = vec3(action.grab_m);
          for (const physics::DragBody::Target& target : action.path) {
            out["path"].push_back({{"t_s", target.t_s}, {"position_m", vec3(target.position_m)}});
          }
          out["duration_s"] = action.duration_s;
          out["stiffness_n_per_m"] = action.stiffness_n_per_m;
          out["damping_n_s_per_m"] = action.damping_n_s_per_m;
          out["max_force_n"] = action.max_force_n;
        } else if constexpr (std::is_same_v<T, physics::MoveObject>) {
          out["object"] = action.object;
          out["goal"] = {{"position", vec3(action.T_world_goal.translation())},
                         {"rpy_deg", vec3(rpy_deg.contains(p.name) ? rpy_deg.at(p.name)
                                                                   : rpy_deg_from_rotation(action.T_world_goal.linear()))}};
          out["duration_s"] = action.duration_s;
          out["max_force_n"] = action.max_force_n;
        } else if constexpr (std::is_same_v<T, physics::Occluder>) {
          out["shape"] = {{"box", {{"size_m", vec3(action.shape.size_m)}}}};
          out["color_rgb"] = {action.color_rgb.x(), action.color_rgb.y(), action.color_rgb.z()};
          for (const Eigen::Vector3d& w : action.waypoints_m) out["waypoints_m"].push_back(vec3(w));
          out["segment_s"] = action.segment_s;
          out["hold_s"] = action.hold_s;
        } else {
          throw std::logic_error("the viewer makes no " + p.type_name());
        }
      },
      p.action);
  return out;
}

// Relative file paths of a scene document, rebased from `from` to `to` (the keys that name files).
void rebase_paths(json& node, const std::filesystem::path& from, const std::filesystem::path& to) {
  if (node.is_array()) {
    for (json& element : node) rebase_paths(element, from, to);
    return;
  }
  if (!node.is_object()) return;
  for (auto& [key, value] : node.items()) {
    if (value.is_string() && (key == "file" || key == "texture" || key == "urdf")) {
      const std::filesystem::path path = value.get<std::string>();
      if (path.is_relative()) value = (from / path).lexically_normal().lexically_relative(to).generic_string();
    } else {
      rebase_paths(value, from, to);
    }
  }
}

// The body a segment id shows, as a drag names it: an object, or a robot's link.
struct Grabbed {
  std::optional<std::size_t> object;
  std::size_t robot = 0;
  int link = -1;
  std::string label;
};
std::optional<Grabbed> body_of(const physics::World& world, std::int32_t segment) {
  const physics::WorldSpec& scene = world.scene();
  Grabbed g;
  if (segment >= 1 && static_cast<std::size_t>(segment) <= scene.objects.size()) {
    g.object = static_cast<std::size_t>(segment - 1);
    g.label = scene.objects[*g.object].name;
    return g;
  }
  if (segment >= physics::segment::kRobotBase && segment < physics::segment::kHand) {
    g.robot = static_cast<std::size_t>((segment - physics::segment::kRobotBase) / 100);
    g.link = (segment - physics::segment::kRobotBase) % 100;
    if (g.robot >= world.robot_count() || static_cast<std::size_t>(g.link) >= world.robot_description(g.robot).links.size()) {
      return std::nullopt;
    }
    g.label = scene.robots[g.robot].name + "/" + world.robot_description(g.robot).links[static_cast<std::size_t>(g.link)].name;
    return g;
  }
  return std::nullopt;
}
}  // namespace

// ---- what the window asks for, applied by the simulation thread at a tick boundary ----
struct ViewSession::Command {
  enum class Kind { Pause, Resume, TogglePause, Step, Reset, NextSeed, Speed, Grab, DragTo, Release, Move, Occluder };
  Kind kind;
  std::int32_t segment = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  double value = 0.0;
};

// Subscribes to the episode: the tracking camera's frames and their history, for the window.
class ViewSession::Feed : public EpisodeSubscriber {
 public:
  explicit Feed(ViewSession& session) : session_(session) {}
  void on_reset(const Episode&) override {
    std::lock_guard lock(session_.mutex_);
    session_.history_.clear();
    session_.camera_.reset();
  }
  void on_frame(const Episode& episode, const SensedFrame& frame) override {
    auto view = std::make_shared<ViewCameraFrame>();
    view->index = frame.camera.index;
    view->rgb = frame.camera.render.frame.rgb.clone();
    view->depth_m = frame.camera.render.frame.depth_m.clone();
    view->overlay = gather_overlay(episode, frame);
    ViewCameraFrame::Sample sample;
    sample.t_s = frame.camera.t_s;
    if (view->overlay.track) {
      const FrameOverlay::Track& t = *view->overlay.track;
      sample.error_mm = 1e3 * (t.T_world_estimate.translation() - t.T_world_true.translation()).norm();
      sample.lost = t.result.lost;
    }
    if (!episode.robots().empty()) sample.phase = grasp::phase_name(episode.robots()[episode.model().main].last.phase);
    std::lock_guard lock(session_.mutex_);
    session_.history_.push_back(sample);
    view->history = session_.history_;
    session_.camera_ = std::move(view);
  }

 private:
  ViewSession& session_;
};

ViewSession::ViewSession(const Scene& scene, std::filesystem::path scene_file, ViewSessionOptions options)
    : scene_file_(std::move(scene_file)), options_(std::move(options)),
      model_(std::make_unique<EpisodeModel>(make_episode_model(scene, options_.settings))) {
  frame_.paused = options_.paused;
  frame_.speed = options_.speed;
  thread_ = std::thread([this] { simulate(); });
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return ready_ || error_; });
  if (error_) {
    lock.unlock();
    thread_.join();
    std::rethrow_exception(error_);
  }
}

ViewSession::~ViewSession() { stop(); }

void ViewSession::stop() {
  {
    std::lock_guard lock(mutex_);
    stop_ = true;
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

ViewFrame ViewSession::latest() const {
  std::lock_guard lock(mutex_);
  if (error_) std::rethrow_exception(error_);
  return frame_;
}

const physics::World& ViewSession::world_at_start() const { return *world_at_start_; }

void ViewSession::start() {
  {
    std::lock_guard lock(mutex_);
    started_ = true;
  }
  changed_.notify_all();
}

void ViewSession::push(Command command) {
  {
    std::lock_guard lock(mutex_);
    commands_.push_back(command);
  }
  changed_.notify_all();
}

void ViewSession::set_paused(bool paused) { push({paused ? Command::Kind::Pause : Command::Kind::Resume}); }
void ViewSession::toggle_pause() { push({Command::Kind::TogglePause}); }
void ViewSession::step_once() { push({Command::Kind::Step}); }
void ViewSession::reset() { push({Command::Kind::Reset}); }
void ViewSession::next_seed() { push({Command::Kind::NextSeed}); }
void ViewSession::set_speed(double speed) { push({Command::Kind::Speed, 0, Eigen::Vector3d::Zero(), speed}); }
void ViewSession::grab(std::int32_t segment, const Eigen::Vector3d& point) { push({Command::Kind::Grab, segment, point}); }
void ViewSession::drag_to(const Eigen::Vector3d& target) { push({Command::Kind::DragTo, 0, target}); }
void ViewSession::release() { push({Command::Kind::Release}); }
void ViewSession::move_object(std::int32_t segment, const Eigen::Vector3d& d) { push({Command::Kind::Move, segment, d}); }
void ViewSession::toggle_occluder() { push({Command::Kind::Occluder}); }

void ViewSession::wait_for_tick(std::uint64_t tick) {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return ticks_ >= tick || frame_.done || error_ || stop_; });
  if (error_) std::rethrow_exception(error_);
}

void ViewSession::wait_done() {
  std::unique_lock lock(mutex_);
  changed_.wait(lock, [&] { return frame_.done || error_ || stop_; });
  if (error_) std::rethrow_exception(error_);
}

nlohmann::json ViewSession::summary() const {
  std::lock_guard lock(mutex_);
  return summary_;
}

void ViewSession::note(std::string message) {
  std::lock_guard lock(mutex_);
  frame_.messages.push_back(std::move(message));
  if (frame_.messages.size() > 4) frame_.messages.erase(frame_.messages.begin());
}

std::filesystem::path ViewSession::save_scene(const std::filesystem::path& folder) {
  std::vector<physics::PerturbationSpec> interactions;
  std::map<std::string, Eigen::Vector3d> move_rpy_deg;
  std::uint64_t seed = 0;
  int index = 0;
  {
    std::lock_guard lock(mutex_);
    interactions = interactions_;
    move_rpy_deg = move_rpy_deg_;
    seed = frame_.seed;
    index = ++saved_;
  }
  std::ifstream in(scene_file_);
  if (!in) throw std::runtime_error(scene_file_.string() + ": cannot read the scene to save the session");
  json document = json::parse(in);
  std::filesystem::create_directories(folder);
  rebase_paths(document, std::filesystem::absolute(scene_file_).parent_path(), std::filesystem::absolute(folder));
  document["seed"] = seed;
  if (options_.settings.duration_s) document["duration_s"] = *options_.settings.duration_s;
  for (const physics::PerturbationSpec& p : interactions) document["perturbations"].push_back(perturbation_json(p, move_rpy_deg));
  const std::filesystem::path file =
      folder / (scene_file_.stem().string() + "_view_seed" + std::to_string(seed) + "_" + std::to_string(index) + ".json");
  open_output(file, "scene") << document.dump(2) << '\n';
  note("saved " + file.string());
  return file;
}

std::string ViewSession::replay_command(const std::filesystem::path& saved) const {
  return "thorgrasp run " + saved.string() + (options_.randomized ? " --randomize" : "");
}

// ---- the simulation thread ----

void ViewSession::simulate() {
  try {
    Episode episode(*model_);
    EpisodeMetrics metrics;
    episode.subscribe(metrics);
    Feed feed(*this);
    episode.subscribe(feed);
    std::unique_ptr<EpisodeLog> log;
    if (options_.log) episode.subscribe(*(log = std::make_unique<EpisodeLog>(*options_.log)));

    // The person's hand and board, as the world's timeline has them.
    struct Drag {
      std::size_t event = 0;
      double start_s = 0.0;
      Eigen::Vector3d target = Eigen::Vector3d::Zero();
      std::optional<Eigen::Vector3d> pending;
      std::string label;  // the body, as the HUD names it
      std::string name;   // the perturbation's
    };
    std::optional<Drag> drag;
    std::optional<std::pair<std::size_t, double>> occluder;  // event, start
    bool paused = options_.paused;
    double speed = options_.speed;
    int steps_asked = 0;
    auto wall_start = Clock::now();
    Clock::time_point anchor_wall = Clock::now();
    double anchor_sim = 0.0;
    std::deque<std::pair<Clock::time_point, double>> recent;  // (wall, sim) of the last second of running
    bool behind = false;                         // fell behind the asked speed within the last second
    std::optional<Clock::time_point> fell_behind;
    bool summarized = false;

    const auto sync_interactions = [&] {
      std::vector<physics::PerturbationSpec> added(episode.world().scene().perturbations.begin() +
                                                       static_cast<std::ptrdiff_t>(model_->scene.perturbations.size()),
                                                   episode.world().scene().perturbations.end());
      std::lock_guard lock(mutex_);
      interactions_ = std::move(added);
    };
    const auto perturbation = [&](std::size_t event) { return episode.world().scene().perturbations.at(event); };
    const auto reanchor = [&] {
      anchor_wall = Clock::now();
      anchor_sim = episode.time();
      recent.clear();
    };
    const auto remaining_s = [&] { return std::max(model_->duration_s - episode.time(), model_->dt_s); };

    const auto apply = [&](const Command& c) {
      using K = Command::Kind;
      switch (c.kind) {
        case K::Pause: paused = true; break;
        case K::Resume: paused = false; steps_asked = 0; reanchor(); break;
        case K::TogglePause: paused = !paused; steps_asked = 0; reanchor(); break;
        case K::Step: ++steps_asked; break;
        case K::Speed: speed = std::max(0.0, c.value); reanchor(); break;
        case K::Reset:
        case K::NextSeed:
          episode.reset(c.kind == K::Reset ? episode.seed() : episode.seed() + 1);
          drag.reset();
          occluder.reset();
          summarized = false;
          fell_behind.reset();
          sync_interactions();
          reanchor();
          note("reset: seed " + std::to_string(episode.seed()));
          break;
        case K::Grab: {
          if (drag || episode.done()) break;
          const auto body = body_of(episode.world(), c.segment);
          if (!body) break;
          physics::DragBody spec = body->object ? physics::DragBody() : physics::DragBody::for_link();
          if (body->object) {
            spec.object = episode.world().scene().objects[*body->object].name;
            spec.grab_m = episode.world().object_pose(*body->object).inverse() * c.point;
          } else {
            spec.robot = episode.world().scene().robots[body->robot].name;
            spec.link = episode.world().robot_description(body->robot).links[static_cast<std::size_t>(body->link)].name;
            spec.grab_m = episode.world().link_poses(body->robot)[static_cast<std::size_t>(body->link)].inverse() * c.point;
          }
          spec.path.push_back({0.0, c.point});
          spec.duration_s = remaining_s() + 1.0;  // until released
          physics::PerturbationSpec p;
          p.name = "view_drag" + std::to_string(episode.world().events().size());
          p.trigger = physics::Trigger::at_time(episode.time());
          p.action = spec;
          const std::string name = p.name;
          drag = Drag{episode.add_perturbation(std::move(p)), episode.time(), c.point, std::nullopt, body->label, name};
          sync_interactions();
          break;
        }
        case K::DragTo:
          if (drag) drag->pending = c.point;
          break;
        case K::Release:
          if (drag) {
            physics::PerturbationSpec p = perturbation(drag->event);
            std::get<physics::DragBody>(p.action).duration_s = std::max(episode.time() - drag->start_s, model_->dt_s);
            episode.update_perturbation(drag->event, std::move(p));
            drag.reset();
            sync_interactions();
          }
          break;
        case K::Move: {
          const auto body = body_of(episode.world(), c.segment);
          if (!body || !body->object || episode.done()) break;
          physics::MoveObject move;
          move.object = body->label;
          Eigen::Isometry3d goal = episode.world().object_pose(*body->object);
          goal.translation() += c.point;
          // The orientation as the saved scene gives it back: from the roll, pitch and yaw it writes.
          const Eigen::Vector3d rpy_deg = rpy_deg_from_rotation(goal.linear());
          goal.linear() = rotation_from_rpy_deg(rpy_deg);
          move.T_world_goal = goal;
          move.duration_s = 1.0;
          physics::PerturbationSpec p;
          p.name = "view_move" + std::to_string(episode.world().events().size());
          {
            std::lock_guard lock(mutex_);
            move_rpy_deg_[p.name] = rpy_deg;
          }
          p.trigger = physics::Trigger::at_time(episode.time());
          p.action = move;
          episode.add_perturbation(std::move(p));
          sync_interactions();
          break;
        }
        case K::Occluder: {
          if (episode.done()) break;
          if (occluder) {  // away again, from now
            physics::PerturbationSpec p = perturbation(occluder->first);
            auto& board = std::get<physics::Occluder>(p.action);
            board.hold_s = std::max(0.0, episode.time() - occluder->second - board.segment_s);
            episode.update_perturbation(occluder->first, std::move(p));
            occluder.reset();
          } else {  // a board 40 % of the way from the tracking camera to the target, lowered from above
            const Eigen::Vector3d camera = model_->tracking().model.T_world_cam.translation();
            const Eigen::Vector3d target = episode.tracked() ? Eigen::Vector3d(episode.tracked()->T_world_box.translation())
                                                              : Eigen::Vector3d(episode.world().object_pose(model_->target).translation());
            const Eigen::Vector3d d = target - camera;
            Eigen::Index thin = 0;
            d.cwiseAbs().maxCoeff(&thin);
            physics::Occluder board;
            board.shape = physics::ShapeSpec::box(Eigen::Vector3d::Constant(0.2));
            board.shape.size_m[thin] = 0.02;
            const Eigen::Vector3d front = camera + 0.4 * d;
            board.waypoints_m = {front + Eigen::Vector3d(0, 0, 0.6), front, front + Eigen::Vector3d(0, 0, 0.6)};
            board.segment_s = 0.5;
            board.hold_s = remaining_s() + 1.0;  // until taken away
            physics::PerturbationSpec p;
            p.name = "view_occluder" + std::to_string(episode.world().events().size());
            p.trigger = physics::Trigger::at_time(episode.time());
            p.action = board;
            occluder = {episode.add_perturbation(std::move(p)), episode.time()};
          }
          sync_interactions();
          break;
        }
      }
    };

    const auto publish = [&] {
      ViewFrame& f = frame_;
      std::lock_guard lock(mutex_);
      f.world = physics::snapshot(episode.world());
      f.camera = camera_;
      f.tick = ticks_;
      f.seed = episode.seed();
      f.t_s = episode.time();
      f.duration_s = model_->duration_s;
      f.paused = paused;
      f.speed = speed;
      f.behind = behind;
      f.done = episode.done() || (options_.max_ticks && ticks_ >= *options_.max_ticks);
      f.real_time_factor = recent.size() >= 2 ? (recent.back().second - recent.front().second) /
                                                    std::max(1e-9, seconds_between(recent.front().first, recent.back().first))
                                              : 0.0;
      f.dragging = drag ? std::optional<std::string>(drag->label) : std::nullopt;
      f.drag_target_m = drag ? std::optional<Eigen::Vector3d>(drag->target) : std::nullopt;
      f.drag_point_m.reset();
      if (drag) {
        for (const physics::ProxyVisual& v : f.world.proxies) {
          if (v.event == drag->name) f.drag_point_m = v.T_world_body.translation();
        }
      }
      f.occluder = occluder.has_value();
      f.phase = episode.robots().empty() ? "" : grasp::phase_name(episode.robots()[model_->main].last.phase);
      if (f.done && !summarized) {
        summary_ = metrics.summary(episode, seconds_between(wall_start, Clock::now()));
        summarized = true;
        f.outcome = summary_.value("success", false) ? "success" : "failed: " + summary_.value("failure", std::string("?"));
      } else if (!f.done) {
        f.outcome.clear();
      }
    };

    {
      std::lock_guard lock(mutex_);
      world_at_start_ = &episode.world();
    }
    publish();
    {
      std::lock_guard lock(mutex_);
      ready_ = true;
    }
    changed_.notify_all();
    {
      std::unique_lock lock(mutex_);
      changed_.wait(lock, [&] { return started_ || stop_; });
    }
    wall_start = Clock::now();  // the summary's wall time: from the first tick (run's also counts building the episode)
    reanchor();

    for (;;) {
      // Take what the window asked for; stop when told.
      std::deque<Command> commands;
      {
        std::lock_guard lock(mutex_);
        if (stop_) break;
        commands.swap(commands_);
      }
      for (const Command& c : commands) apply(c);

      const bool can_step = !episode.done() && !(options_.max_ticks && ticks_ >= *options_.max_ticks);
      const bool stepping = can_step && (!paused || steps_asked > 0);
      double wait_s = 0.0;
      if (!stepping) {
        wait_s = 0.05;
      } else if (speed > 0.0 && !paused) {
        // Wall-clock pace: never ahead of speed x wall time; when behind by more than 0.2 s, say
        // so and go on from here rather than catch up in a burst.
        const double target = anchor_sim + speed * seconds_between(anchor_wall, Clock::now());
        const double ahead = episode.time() - target;
        if (ahead > 0.0) {
          wait_s = ahead / speed;
        } else if (ahead < -0.2) {
          fell_behind = Clock::now();
          anchor_wall = Clock::now();
          anchor_sim = episode.time();
        }
      }
      if (wait_s > 0.0) {
        if (!stepping) publish();
        std::unique_lock lock(mutex_);
        changed_.wait_for(lock, std::chrono::duration<double>(std::min(wait_s, 0.05)),
                          [&] { return stop_ || !commands_.empty(); });
        continue;
      }

      // The drag target of this tick, then the tick.
      if (drag && drag->pending && (*drag->pending - drag->target).norm() > 1e-6) {
        physics::PerturbationSpec p = perturbation(drag->event);
        std::get<physics::DragBody>(p.action).path.push_back({episode.time() - drag->start_s, *drag->pending});
        episode.update_perturbation(drag->event, std::move(p));
        drag->target = *drag->pending;
        sync_interactions();
      }
      if (paused) --steps_asked;
      episode.step();
      {
        std::lock_guard lock(mutex_);
        ++ticks_;
      }
      recent.emplace_back(Clock::now(), episode.time());
      while (recent.size() > 2 && seconds_between(recent.front().first, recent.back().first) > 1.0) recent.pop_front();
      behind = fell_behind && seconds_between(*fell_behind, Clock::now()) < 1.0;
      publish();
      changed_.notify_all();
    }
    if (!summarized) {
      json summary = metrics.summary(episode, seconds_between(wall_start, Clock::now()));
      std::lock_guard lock(mutex_);
      summary_ = std::move(summary);
    }
  } catch (...) {
    std::lock_guard lock(mutex_);
    error_ = std::current_exception();
  }
  changed_.notify_all();
}

}  // namespace thorgrasp::app
