#include "app/episode.hpp"

#include <chrono>
#include <future>

#include "app/metrics.hpp"
#include "perception/features.hpp"

namespace thorgrasp::app {

namespace {
const std::vector<grasp::Cuboid> kNoObstacles;
}  // namespace

Episode::Episode(const EpisodeModel& model) : model_(&model) {
  // OpenCV's colour tables, which the tracker's first features would build, are built beside the
  // start of the renderer and the first world (nothing there converts colours to Lab).
  std::future<void> colour_tables = std::async(std::launch::async, perception::prepare_colour_conversion);
  renderer_ = std::make_unique<physics::Renderer>();
  renderer_description_ = renderer_->description();
  reset();
  colour_tables.get();
}

Episode::~Episode() {
  if (obstacles_update_.valid()) obstacles_update_.wait();  // an update's failure goes with it
}

double Episode::time() const { return world_->time_s(); }

void Episode::subscribe(EpisodeSubscriber& subscriber) {
  subscribers_.push_back(&subscriber);
  subscriber.on_reset(*this);
}

void Episode::reset() { reset(model_->scene.seed); }

void Episode::reset(std::uint64_t seed) {
  const EpisodeModel& m = *model_;
  settle_obstacles();
  seed_ = seed;

  // The world as the scene describes it; the renderer's meshes depend on the scene alone and are
  // uploaded once, for the first world.
  world_ = std::make_unique<physics::World>(m.scene);
  if (!view_) view_ = std::make_unique<physics::WorldView>(*renderer_, *world_);
  camera_noise_.reset(seed * 0x9E3779B97F4A7C15ull + 17);

  // Each controlled robot: candidates seeded at home, the controller at rest; every robot's
  // collision model and kinematics for keeping the others away.
  robots_.clear();
  for (std::size_t i = 0; i < m.controlled.size(); ++i) robots_.push_back(make_controlled_robot(m, i, seed));
  robots_in_view_ = make_robots_in_view(m);

  // The tracker of the target, started from the top-down detection.
  tracker_ = {};
  tracked_.reset();
  if ((m.settings.tracker != TrackerKind::None || m.settings.detect) && !m.scene.objects.empty()) {
    tracker_.tracker = make_tracker(m.settings.tracker, m.scene.tracker);
    std::mt19937_64 detection_rng(seed * 0x9E3779B97F4A7C15ull + 29);
    tracker_.detection = detect_target(m.scene, *world_, *view_, m.target, detection_rng);
    tracker_.redetect_rng.seed(seed * 0x9E3779B97F4A7C15ull + 31);
    tracker_.self_filters = make_tracker_self_filters(m, robots_in_view_);
  }

  // The obstacle map, from the same detection camera at its rate (its first frame at t = 0).
  last_target_.reset();
  target_lost_ = false;
  if (tracker_.detection) last_target_ = perception::OrientedBox{tracker_.detection->object.T_world_box, tracker_.detection->object.size_m};
  obstacles_.reset();
  if (keeps_obstacles(m)) obstacles_ = make_obstacle_state(m, robots_in_view_, seed);

  step_ = frame_ = tick_index_ = 0;
  tick_ = {};
  for (EpisodeSubscriber* s : subscribers_) s->on_reset(*this);
}

void Episode::step() {
  const EpisodeModel& m = *model_;
  TickOutput tick;
  tick.tick = tick_index_;
  tick.t_s = world_->time_s();
  // The tick: its frames when the camera is due, observe + control on its first physics step,
  // then the commands and the physics steps.
  for (int s = 0; s < m.steps_per_control && !done(); ++s) {
    const double t = world_->time_s();
    if (obstacles_ && obstacles_due(*obstacles_, t)) perceive(t);
    if (camera_due(m, t, frame_)) sense(tick);
    if (s == 0 && !robots_.empty()) observe_and_control(tick, t);
    command_scripted(m, *world_, t);
    tick.physics_us.push_back(step_physics(*world_));
    ++step_;
  }
  settle_obstacles();
  tick_ = std::move(tick);
  ++tick_index_;
  for (EpisodeSubscriber* s : subscribers_) s->on_tick(*this, tick_);
}

void Episode::sense(TickOutput& tick) {
  using Clock = std::chrono::steady_clock;
  const physics::CameraSpec& camera = model_->tracking();
  SensedFrame frame;
  frame.camera = render_camera(*model_, *world_, *view_, frame_);
  perception::RgbdFrame& image = frame.camera.render.frame;
  // While a robot holds the target, the kinematic map T_world_tcp(q_t) * T_tcp_object is the
  // tracker's initial guess.
  std::optional<perception::Pose> guess;
  for (std::size_t i = 0; i < robots_.size(); ++i) {
    if (!guess) guess = robots_[i].controller.kinematic_map(world_->robot_state(model_->controlled[i].robot).q_rad);
  }
  const bool tracking = tracker_.tracker != nullptr;
  if (tracking) {
    // The robots where their joint sensors say they are, for the self-filter; the tracker's input
    // is this frame, its depth as the depth half below leaves it.
    if (!tracker_.self_filters.empty()) update_robots_in_view(robots_in_view_, *world_);
    tracker_.input = image;
  }

  // The noise in two halves: the depth's (with the stream's draws) and the robots' points out of
  // it on the worker, the colour's here and then the tracker's search of the colour image,
  // which waits for the depth before it reads it. Each half writes its own image, so the frame is
  // that of doing them in turn.
  camera_noise_.begin(camera);
  double depth_noise_ms = 0.0;
  SelfFiltered filtered;
  std::future<void> depth_half = depth_worker_.run([&] {
    const auto start = Clock::now();
    camera_noise_.apply_depth(camera, image.depth_m);
    depth_noise_ms = ms_since(start);
    if (tracking) filtered = filter_robot_points(tracker_, image, robots_in_view_, tracked_);
    camera_noise_.finish(camera, &depth_worker_);  // the next fields: seeded after this frame's draws
  });
  const auto depth_ready = [&depth_half] {
    if (depth_half.valid()) depth_half.get();
  };
  // The half reads and writes this frame's locals: it has ended before they do, whatever happens
  struct WaitForTheDepthHalf {
    std::future<void>& half;
    ~WaitForTheDepthHalf() {
      if (half.valid()) half.wait();
    }
  } wait_on_exit{depth_half};
  const auto colour_start = Clock::now();
  camera_noise_.apply_colour(camera, image.rgb);
  const double colour_noise_ms = ms_since(colour_start);

  if (tracking) {
    frame.track = track(tracker_, frame.camera, guess, depth_ready);
    depth_ready();
    frame.track->robot_points = filtered.robot_points;
    frame.track->self_filter_ms = filtered.ms;
    if (frame.camera.index > 0) frame.track->ms += filtered.ms;  // the tracker's work a frame (0 on frame 0)
    redetect(tracker_, *model_, *world_, *view_, frame.camera, *frame.track);
    tracked_ = frame.track->cuboid;
    target_lost_ = !tracked_;
    if (tracked_) last_target_ = perception::OrientedBox{tracked_->T_world_box, tracked_->size_m};
  }
  depth_ready();
  frame.camera.noise_ms = depth_noise_ms + colour_noise_ms;
  frame.camera.render_ms += frame.camera.noise_ms;
  settle_obstacles();
  for (EpisodeSubscriber* s : subscribers_) s->on_frame(*this, frame);
  tick.frames.push_back(std::move(frame));
  ++frame_;
}

void Episode::perceive(double t_s) {
  // The detection camera's frame with the robots where their joint sensors say they are. The
  // detection and the map's update run on another thread beside the rest of the tick (the
  // tracking camera's frame) and are waited for before anything reads the map: the controllers,
  // the subscribers, the next step. Their inputs are this moment's, so the map is what it would be
  // in line.
  update_robots_in_view(robots_in_view_, *world_);
  perception::RgbdFrame frame = capture_obstacle_frame(*obstacles_, *model_, *world_, *view_, robots_in_view_);
  obstacles_update_ = std::async(std::launch::async, [this, frame = std::move(frame), target = last_target_,
                                                      lost = target_lost_, t_s]() mutable {
    update_obstacle_map(*obstacles_, *model_, frame, target, lost, t_s);
  });
}

void Episode::settle_obstacles() {
  if (obstacles_update_.valid()) obstacles_update_.get();
}

void Episode::observe_and_control(TickOutput& tick, double t_s) {
  settle_obstacles();
  // Robot by robot, in scene order: each reads its partners' latest messages, so a hand-over taker
  // hears what the giver published this tick and the giver what the taker published the last.
  update_robots_in_view(robots_in_view_, *world_);
  for (std::size_t i = 0; i < robots_.size(); ++i) {
    const grasp::GraspInput input = control_input(*model_, i, *world_, tracked_, robots_in_view_, obstacles_ ? obstacles_->cuboids : kNoObstacles, robots_, t_s);
    observe(robots_[i], input, model_->control_dt_s);
    const grasp::GraspOutput& out = control(robots_[i], input, model_->control_dt_s);
    command_controlled(*model_, *world_, i, out);
    tick.control.push_back(out);
  }
  tick.controlled = true;
  for (EpisodeSubscriber* s : subscribers_) s->on_control(*this, tick);
}

}  // namespace thorgrasp::app
