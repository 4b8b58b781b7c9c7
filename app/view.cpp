// `thorgrasp view`: the window, the orbit camera, the mouse and the keys. The only file that
// includes GLFW. The simulation runs in app/view_session.cpp; this thread draws what it publishes.
//
// Each drawn frame: the 3-D view is rendered offscreen (the project's EGL renderer, from the
// session's latest WorldSnapshot) at the size of its part of the window, the overlays and the
// inset panels are drawn with OpenCV, and the image is copied into the window (glDrawPixels in a
// GLFW window whose context is made through EGL as well, so that both contexts share one API).

#define GLFW_INCLUDE_NONE
#include <GL/gl.h>
#include <GLFW/glfw3.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <numbers>
#include <opencv2/imgproc.hpp>

#include "app/metrics.hpp"
#include "app/output.hpp"
#include "app/view.hpp"
#include "app/view_replay.hpp"
#include "app/view_session.hpp"
#include "app/video.hpp"
#include "physics/media.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

namespace {
using Clock = std::chrono::steady_clock;
using nlohmann::json;

constexpr int kColumn = 320;            // width of the inset column (px)
constexpr double kFrameInterval_s = 1.0 / 30.0;  // the window draws at most at 30 Hz
constexpr double kSpeeds[] = {0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 0.0};  // 0: as fast as it goes

const char* const kHelp[] = {
    "mouse  left-drag an object or a link: pull it (a spring of bounded force)",
    "       shift + left-drag an object: carry it and put it down there",
    "       left-drag elsewhere: orbit   right / middle drag: pan   wheel: zoom",
    "space  pause / resume          S  one control tick (paused)",
    "R      reset (same seed)        N  restart with the next seed",
    "[ ]    slower / faster (1/8x .. 4x, then as fast as it goes)",
    "O      board in front of the tracking camera / away again",
    "1-9    view from scene camera k  0  back to the orbit camera",
    "T      tracker overlay   C  candidates, obstacles   I  insets",
    "K      save the session as a scene (its interactions scripted)",
    "P      screenshot (PNG)   V  start / stop recording the window (MP4)",
    "H      this help          Esc / Q  quit",
};

const char* const kReplayHelp[] = {
    "replay of a log: nothing is simulated",
    "space  play / pause         [ ]  slower / faster (1/8x .. 8x)",
    "left / right  one frame (shift: one second)   Home / End  first / last frame",
    "drag the bar at the bottom: scrub   left-drag elsewhere: orbit",
    "right / middle drag: pan   wheel: zoom   1-9, 0: scene cameras, orbit",
    "T, C, I  tracker overlay, candidates, insets   P  screenshot   V  record",
    "H      this help          Esc / Q  quit",
};

// ---- the orbit camera ----
struct Orbit {
  Eigen::Vector3d target{0.5, 0.0, 0.05};
  double yaw_rad = std::numbers::pi, pitch_rad = 0.5, distance_m = 1.6;
  double fov_y_rad = 50.0 * std::numbers::pi / 180.0;
  std::optional<std::size_t> snapped;  // showing a scene camera

  Eigen::Vector3d eye() const {
    return target + distance_m * Eigen::Vector3d(std::cos(pitch_rad) * std::cos(yaw_rad),
                                                 std::cos(pitch_rad) * std::sin(yaw_rad), std::sin(pitch_rad));
  }
  perception::CameraModel camera(cv::Size size) const {
    perception::CameraModel c;
    c.K.width = size.width;
    c.K.height = size.height;
    c.K.fy = 0.5 * size.height / std::tan(0.5 * fov_y_rad);
    c.K.fx = c.K.fy;
    c.K.cx = 0.5 * (size.width - 1);
    c.K.cy = 0.5 * (size.height - 1);
    c.T_world_cam = perception::look_at(eye(), target);
    c.min_range_m = 0.02;
    c.max_range_m = 30.0;
    return c;
  }
  // Looks from `eye` along the camera's axis, orbiting about the point where it meets the table.
  void look_from(const perception::CameraModel& camera, double table_z) {
    const Eigen::Vector3d eye = camera.T_world_cam.translation();
    const Eigen::Vector3d forward = camera.T_world_cam.linear().col(2);
    double along = 1.0;
    if (forward.z() < -1e-3) along = std::clamp((table_z - eye.z()) / forward.z(), 0.3, 5.0);
    target = eye + along * forward;
    const Eigen::Vector3d back = eye - target;
    distance_m = back.norm();
    pitch_rad = std::asin(std::clamp(back.z() / distance_m, -1.0, 1.0));
    yaw_rad = std::atan2(back.y(), back.x());
  }
};

// A world ray through a pixel of a camera.
struct Ray {
  Eigen::Vector3d origin, direction;
};
Ray ray_through(const perception::CameraModel& camera, double u, double v) {
  const Eigen::Vector3d origin = camera.T_world_cam.translation();
  return {origin, (camera.back_project_world(u, v, 1.0) - origin).normalized()};
}
std::optional<Eigen::Vector3d> hit_plane(const Ray& ray, const Eigen::Vector3d& point, const Eigen::Vector3d& normal) {
  const double d = ray.direction.dot(normal);
  if (std::abs(d) < 1e-6) return std::nullopt;
  const double s = (point - ray.origin).dot(normal) / d;
  if (s <= 0.0) return std::nullopt;
  return ray.origin + s * ray.direction;
}

// ---- the inset panels ----
cv::Mat depth_panel(const cv::Mat& depth_m, cv::Size size) {
  cv::Mat scaled;
  depth_m.convertTo(scaled, CV_8U, 255.0 / 2.0);  // 0 .. 2 m
  cv::Mat colour;
  cv::applyColorMap(scaled, colour, cv::COLORMAP_TURBO);
  colour.setTo(cv::Scalar(0, 0, 0), depth_m <= 0.0f);
  cv::Mat out;
  cv::resize(colour, out, size, 0, 0, cv::INTER_NEAREST);
  return out;
}

cv::Mat plot_panel(const std::vector<ViewCameraFrame::Sample>& history, double duration_s, cv::Size size,
                   std::optional<double> cursor_s = std::nullopt) {
  cv::Mat plot(size, CV_8UC3, cv::Scalar(28, 28, 28));
  const int top = 26, bottom = size.height - 30, left = 34, right = size.width - 8;
  const double max_mm = 20.0;
  for (double mm : {5.0, 10.0, 15.0, 20.0}) {
    const int y = bottom - static_cast<int>((bottom - top) * mm / max_mm);
    cv::line(plot, {left, y}, {right, y}, cv::Scalar(60, 60, 60), 1);
    cv::putText(plot, std::to_string(static_cast<int>(mm)), {4, y + 4}, cv::FONT_HERSHEY_PLAIN, 0.8, cv::Scalar(150, 150, 150));
  }
  const auto x_of = [&](double t) { return left + static_cast<int>((right - left) * std::clamp(t / duration_s, 0.0, 1.0)); };
  // The phase as a colour band under the plot, the error as a line (red while lost).
  const auto phase_colour = [](const std::string& phase) {
    const std::size_t h = std::hash<std::string>{}(phase);
    return cv::Scalar(80 + h % 150, 80 + (h / 150) % 150, 80 + (h / 22500) % 150);
  };
  std::string last_phase;
  int last_label_end = -1000;
  for (std::size_t i = 0; i < history.size(); ++i) {
    const ViewCameraFrame::Sample& s = history[i];
    const int x0 = x_of(s.t_s), x1 = i + 1 < history.size() ? x_of(history[i + 1].t_s) : x0 + 1;
    if (!s.phase.empty()) cv::rectangle(plot, cv::Point(x0, bottom + 4), cv::Point(std::max(x1, x0 + 1), bottom + 12), phase_colour(s.phase), cv::FILLED);
    if (!s.phase.empty() && s.phase != last_phase) {
      // A label per phase change, where the previous one leaves room.
      const int width = cv::getTextSize(s.phase, cv::FONT_HERSHEY_PLAIN, 0.8, 1, nullptr).width;
      if (x0 > last_label_end + 4) {
        cv::putText(plot, s.phase, {x0, bottom + 24}, cv::FONT_HERSHEY_PLAIN, 0.8, phase_colour(s.phase));
        last_label_end = x0 + width;
      }
      last_phase = s.phase;
    }
    if (i == 0 || s.error_mm < 0.0 || history[i - 1].error_mm < 0.0) continue;
    const auto y_of = [&](double mm) { return bottom - static_cast<int>((bottom - top) * std::min(mm, max_mm) / max_mm); };
    cv::line(plot, {x_of(history[i - 1].t_s), y_of(history[i - 1].error_mm)}, {x0, y_of(s.error_mm)},
             s.lost ? cv::Scalar(60, 60, 230) : cv::Scalar(80, 220, 120), 1, cv::LINE_AA);
  }
  if (cursor_s) cv::line(plot, {x_of(*cursor_s), top}, {x_of(*cursor_s), bottom + 12}, cv::Scalar(255, 255, 255), 1);
  cv::putText(plot, "tracking error (mm) and phase", {left, 16}, cv::FONT_HERSHEY_SIMPLEX, 0.42, cv::Scalar(220, 220, 220), 1, cv::LINE_AA);
  return plot;
}

// ---- the viewer ----
class Viewer {
 public:
  /// A window on a running session, or on a replay (exactly one of the two).
  Viewer(ViewSession* session, ViewReplay* replay, const ViewOptions& options, std::string title)
      : session_(session), replay_(replay), options_(options) {
    const EpisodeModel& m = model();
    table_z_ = m.scene.table.top_z_m;
    orbit_.look_from(m.overview, table_z_);

    glfwWindowHint(GLFW_CONTEXT_CREATION_API, GLFW_EGL_CONTEXT_API);
    glfwWindowHint(GLFW_RESIZABLE, GLFW_TRUE);
    window_ = glfwCreateWindow(options.width, options.height, title.c_str(), nullptr, nullptr);
    if (!window_) throw std::runtime_error("view: cannot open a " + std::to_string(options.width) + " x " +
                                           std::to_string(options.height) + " window (GLFW, OpenGL through EGL)");
    glfwSetWindowUserPointer(window_, this);
    glfwSetKeyCallback(window_, [](GLFWwindow* w, int key, int, int action, int mods) {
      if (action == GLFW_PRESS || action == GLFW_REPEAT) self(w).key(key, mods);
    });
    glfwSetMouseButtonCallback(window_, [](GLFWwindow* w, int button, int action, int mods) { self(w).button(button, action, mods); });
    glfwSetCursorPosCallback(window_, [](GLFWwindow* w, double x, double y) { self(w).cursor(x, y); });
    glfwSetScrollCallback(window_, [](GLFWwindow* w, double, double dy) { self(w).scroll(dy); });

    // The offscreen renderer of the 3-D view, with the world's meshes (read before the session steps).
    renderer_.emplace();
    view_.emplace(*renderer_, session_ ? session_->world_at_start() : replay_->world());
    for (const physics::CameraSpec& c : m.scene.cameras) scene_cameras_.push_back(c.model);
    if (options.record) start_recording(*options.record);
  }

  ~Viewer() {
    if (window_) glfwDestroyWindow(window_);
  }

  /// Draws the first frame (the renderers' shaders compile on it), before the simulation starts.
  void first_frame() {
    glfwPollEvents();
    draw();
  }

  void loop() {
    auto last_draw = Clock::now();
    auto last_status = Clock::now();
    while (!glfwWindowShouldClose(window_) && !quit_) {
      // At most 30 frames a second; while the mouse pulls, up to 60, so that a move shows soon.
      const double interval = pending_inputs_.empty() ? kFrameInterval_s : 0.5 * kFrameInterval_s;
      const double since = std::chrono::duration<double>(Clock::now() - last_draw).count();
      if (since < interval) {
        glfwWaitEventsTimeout(interval - since);
        continue;
      }
      glfwPollEvents();
      last_draw = Clock::now();
      draw();
      if (options_.status && std::chrono::duration<double>(Clock::now() - last_status).count() > 0.5) {
        write_status();
        last_status = Clock::now();
      }
    }
    if (writer_) stop_recording();
    if (options_.status) write_status();
  }

  nlohmann::json latency_json() const {
    nlohmann::json out = to_json(stats(latency_ms_));
    out["count"] = latency_ms_.size();
    return out;
  }

 private:
  static Viewer& self(GLFWwindow* w) { return *static_cast<Viewer*>(glfwGetWindowUserPointer(w)); }

  const EpisodeModel& model() const { return session_ ? session_->model() : replay_->model(); }

  // What to draw now: the session's latest tick, or the replay's frame at the scrub position.
  const ViewFrame& current() {
    if (session_) {
      frame_ = session_->latest();
      return frame_;
    }
    if (playing_) {
      const double t = play_from_s_ + play_speed_ * std::chrono::duration<double>(Clock::now() - play_wall_).count();
      replay_index_ = replay_->frame_at(t);
      if (replay_index_ + 1 >= replay_->frames()) playing_ = false;
    }
    if (!replay_frame_ || *replay_frame_ != replay_index_) {
      frame_ = replay_->frame(replay_index_, *view_);
      replay_frame_ = replay_index_;
    }
    frame_.paused = !playing_;
    frame_.speed = play_speed_;
    return frame_;
  }

  // ---- the replay's timeline: a slider along the bottom of the 3-D view ----
  cv::Rect slider() const {
    const cv::Size s = view_size();
    return {12, s.height - 30, s.width - 24, 18};
  }
  void seek(std::size_t index) {
    replay_index_ = std::min(index, replay_->frames() - 1);
    if (playing_) start_playing();
  }
  void seek_x(double x) {
    const cv::Rect bar = slider();
    const double fraction = std::clamp((x - bar.x) / std::max(1, bar.width), 0.0, 1.0);
    seek(replay_->frame_at(fraction * replay_->duration_s()));
  }
  void start_playing() {
    playing_ = true;
    play_wall_ = Clock::now();
    play_from_s_ = replay_->time_of(replay_index_);
  }
  void replay_key(int key, int mods) {
    const std::size_t step = (mods & GLFW_MOD_SHIFT) ? 30 : 1;  // shift: a second at 30 Hz
    switch (key) {
      case GLFW_KEY_SPACE:
        if (playing_) {
          playing_ = false;
        } else {
          if (replay_index_ + 1 >= replay_->frames()) replay_index_ = 0;
          start_playing();
        }
        break;
      case GLFW_KEY_RIGHT: seek(replay_index_ + step); break;
      case GLFW_KEY_LEFT: seek(replay_index_ > step ? replay_index_ - step : 0); break;
      case GLFW_KEY_HOME: seek(0); break;
      case GLFW_KEY_END: seek(replay_->frames() - 1); break;
      case GLFW_KEY_LEFT_BRACKET:
      case GLFW_KEY_RIGHT_BRACKET:
        play_speed_ = std::clamp(key == GLFW_KEY_LEFT_BRACKET ? 0.5 * play_speed_ : 2.0 * play_speed_, 0.125, 8.0);
        if (playing_) start_playing();
        break;
      default: break;
    }
  }
  void draw_slider(cv::Mat& image, const ViewFrame& frame) const {
    const cv::Rect bar = slider();
    cv::rectangle(image, bar, cv::Scalar(40, 40, 40), cv::FILLED);
    const double fraction = replay_->duration_s() > 0.0 ? frame.t_s / replay_->duration_s() : 0.0;
    cv::rectangle(image, cv::Rect(bar.x, bar.y, static_cast<int>(bar.width * fraction), bar.height), cv::Scalar(90, 160, 230), cv::FILLED);
    cv::rectangle(image, bar, cv::Scalar(200, 200, 200), 1);
  }

  cv::Size window_size() const {
    int w = 0, h = 0;
    glfwGetFramebufferSize(window_, &w, &h);
    return {std::max(w, 64), std::max(h, 64)};
  }
  // The 3-D view's part of the window (left), the column of insets (right) when shown.
  cv::Size view_size() const {
    const cv::Size s = window_size();
    return insets_ && s.width > 2 * kColumn ? cv::Size(s.width - kColumn, s.height) : s;
  }
  perception::CameraModel view_camera() const {
    const cv::Size size = view_size();
    if (orbit_.snapped) return scaled_to(scene_cameras_[*orbit_.snapped], size);
    return orbit_.camera(size);
  }
  bool in_view(double x, double y) const {
    const cv::Size s = view_size();
    return x >= 0 && y >= 0 && x < s.width && y < s.height;
  }

  // ---- input ----
  void key(int key, int mods) {
    if (replay_) replay_key(key, mods);
    const bool live = session_ != nullptr;
    switch (key) {
      case GLFW_KEY_ESCAPE:
      case GLFW_KEY_Q: quit_ = true; break;
      case GLFW_KEY_SPACE: if (live) session_->toggle_pause(); break;
      case GLFW_KEY_S: if (live) session_->step_once(); break;
      case GLFW_KEY_R: if (live) session_->reset(); break;
      case GLFW_KEY_N: if (live) session_->next_seed(); break;
      case GLFW_KEY_LEFT_BRACKET:
        speed_index_ = std::max(0, speed_index_ - 1);
        if (live) session_->set_speed(kSpeeds[speed_index_]);
        break;
      case GLFW_KEY_RIGHT_BRACKET:
        speed_index_ = std::min(static_cast<int>(std::size(kSpeeds)) - 1, speed_index_ + 1);
        if (live) session_->set_speed(kSpeeds[speed_index_]);
        break;
      case GLFW_KEY_O: if (live) session_->toggle_occluder(); break;
      case GLFW_KEY_T: show_track_ = !show_track_; break;
      case GLFW_KEY_C: show_candidates_ = !show_candidates_; break;
      case GLFW_KEY_I: insets_ = !insets_; break;
      case GLFW_KEY_H: help_ = !help_; break;
      case GLFW_KEY_P: screenshot_ = true; break;
      case GLFW_KEY_K: if (live) save(); break;
      case GLFW_KEY_V:
        if (writer_) {
          stop_recording();
        } else {
          start_recording(options_.save_dir / ("view_" + std::to_string(++recordings_) + ".mp4"));
        }
        break;
      case GLFW_KEY_0: orbit_.snapped.reset(); break;
      default:
        if (key >= GLFW_KEY_1 && key <= GLFW_KEY_9 && static_cast<std::size_t>(key - GLFW_KEY_1) < scene_cameras_.size()) {
          orbit_.snapped = static_cast<std::size_t>(key - GLFW_KEY_1);
        }
        break;
    }
  }

  void button(int button, int action, int mods) {
    double x = 0, y = 0;
    glfwGetCursorPos(window_, &x, &y);
    cursor_ = {x, y};
    if (action == GLFW_RELEASE) {
      if (button == GLFW_MOUSE_BUTTON_LEFT && grab_) {
        if (grab_->carry && grab_->target) session_->move_object(grab_->segment, *grab_->target - grab_->point);
        if (!grab_->carry) session_->release();
        grab_.reset();
      }
      mode_ = Mode::None;
      return;
    }
    if (!in_view(x, y)) return;
    if (replay_ && button == GLFW_MOUSE_BUTTON_LEFT && slider().contains(cv::Point(static_cast<int>(x), static_cast<int>(y)))) {
      mode_ = Mode::Scrub;
      seek_x(x);
      return;
    }
    if (button == GLFW_MOUSE_BUTTON_LEFT && replay_) {
      mode_ = Mode::Orbit;  // nothing to pull in a replay
      return;
    }
    if (button == GLFW_MOUSE_BUTTON_LEFT) {
      // What is under the cursor: one render with the segmentation and depth.
      const perception::CameraModel camera = view_camera();
      const physics::RenderOutput picked =
          view_->render_clean(camera, session_->latest().world, physics::RenderImages::All);
      const int u = std::clamp(static_cast<int>(x), 0, camera.K.width - 1);
      const int v = std::clamp(static_cast<int>(y), 0, camera.K.height - 1);
      const std::int32_t segment = picked.segmentation.at<std::int32_t>(v, u);
      const float depth = picked.frame.depth_m.at<float>(v, u);
      const bool object = segment >= 1 && segment < physics::segment::kFloor;
      const bool link = segment >= physics::segment::kRobotBase && segment < physics::segment::kHand;
      if (depth > 0.0f && (object || (link && !(mods & GLFW_MOD_SHIFT)))) {
        const Eigen::Vector3d point = camera.back_project_world(u, v, depth);
        grab_ = Grab{segment, point, (mods & GLFW_MOD_SHIFT) != 0, std::nullopt};
        if (!grab_->carry) session_->grab(segment, point);
        mode_ = Mode::Grab;
        return;
      }
      mode_ = Mode::Orbit;
    } else {
      mode_ = Mode::Pan;
    }
  }

  void cursor(double x, double y) {
    const Eigen::Vector2d previous = cursor_;
    cursor_ = {x, y};
    const Eigen::Vector2d d = cursor_ - previous;
    switch (mode_) {
      case Mode::Orbit:
        leave_snap();
        orbit_.yaw_rad -= 0.008 * d.x();
        orbit_.pitch_rad = std::clamp(orbit_.pitch_rad + 0.008 * d.y(), -1.45, 1.45);
        break;
      case Mode::Pan: {
        leave_snap();
        const perception::CameraModel c = view_camera();
        const double scale = orbit_.distance_m / c.K.fy;
        orbit_.target += c.T_world_cam.linear() * Eigen::Vector3d(-d.x() * scale, -d.y() * scale, 0.0);
        break;
      }
      case Mode::Grab: {
        // Pulls on the plane through the grab point facing the camera; a carried object moves on the
        // horizontal plane through it.
        const perception::CameraModel c = view_camera();
        const Ray ray = ray_through(c, x, y);
        const Eigen::Vector3d normal = grab_->carry ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d(c.T_world_cam.linear().col(2));
        if (const auto hit = hit_plane(ray, grab_->point, normal)) {
          grab_->target = *hit;
          if (!grab_->carry) session_->drag_to(*hit);
          pending_inputs_.push_back(Clock::now());
        }
        break;
      }
      case Mode::Scrub: seek_x(x); break;
      case Mode::None: break;
    }
  }

  void scroll(double dy) {
    leave_snap();
    orbit_.distance_m = std::clamp(orbit_.distance_m * std::pow(0.9, dy), 0.2, 10.0);
  }

  void leave_snap() {
    if (!orbit_.snapped) return;
    orbit_.look_from(scene_cameras_[*orbit_.snapped], table_z_);
    orbit_.snapped.reset();
  }

  // ---- drawing ----
  void draw() {
    const ViewFrame& frame = current();
    const cv::Size window = window_size();
    const perception::CameraModel camera = view_camera();
    cv::Mat image(window, CV_8UC3, cv::Scalar(20, 20, 20));
    cv::Mat view3d = view_->render_clean(camera, frame.world, physics::RenderImages::Colour).frame.rgb;
    if (frame.camera && show_candidates_) draw_overlay(view3d, camera, frame.camera->overlay, false);
    draw_grab(view3d, camera, frame);
    if (replay_) draw_slider(view3d, frame);
    view3d.copyTo(image(cv::Rect(0, 0, view3d.cols, view3d.rows)));
    if (insets_ && view3d.cols < window.width) draw_insets(image, cv::Rect(view3d.cols, 0, window.width - view3d.cols, window.height), frame);
    draw_hud(image, frame);
    if (help_) draw_help(image);

    // Into the window (rows bottom-up for OpenGL).
    cv::Mat flipped;
    cv::flip(image, flipped, 0);
    glfwMakeContextCurrent(window_);
    glViewport(0, 0, window.width, window.height);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glRasterPos2i(-1, -1);
    glDrawPixels(window.width, window.height, GL_BGR, GL_UNSIGNED_BYTE, flipped.data);
    if (screenshot_) {
      screenshot_ = false;
      cv::Mat shown(window, CV_8UC3);
      glPixelStorei(GL_PACK_ALIGNMENT, 1);
      glReadBuffer(GL_BACK);
      glReadPixels(0, 0, window.width, window.height, GL_BGR, GL_UNSIGNED_BYTE, shown.data);
      cv::flip(shown, shown, 0);
      std::filesystem::create_directories(options_.save_dir);
      const std::filesystem::path file = options_.save_dir / ("screenshot_" + std::to_string(++screenshots_) + ".png");
      try {
        physics::write_image(file, shown);
        message("screenshot " + file.string());
      } catch (const std::runtime_error& e) {
        message(e.what());
      }
    }
    glfwSwapBuffers(window_);
    const auto shown_at = Clock::now();
    for (const auto& input : pending_inputs_) latency_ms_.push_back(std::chrono::duration<double, std::milli>(shown_at - input).count());
    pending_inputs_.clear();
    ++frames_drawn_;
    draw_times_.push_back(shown_at);
    while (draw_times_.size() > 2 && std::chrono::duration<double>(draw_times_.back() - draw_times_.front()).count() > 1.0) {
      draw_times_.erase(draw_times_.begin());
    }
    if (writer_ && std::chrono::duration<double>(shown_at - last_recorded_).count() > 0.9 * kFrameInterval_s) {
      if (image.size() != writer_->size()) cv::resize(image, image, writer_->size());
      writer_->write(image);  // at the window's frames, at most 30 a second
      last_recorded_ = shown_at;
    }
  }

  void draw_grab(cv::Mat& bgr, const perception::CameraModel& camera, const ViewFrame& frame) const {
    if (!grab_ || !grab_->target) return;
    const auto pixel = [&](const Eigen::Vector3d& p) -> std::optional<cv::Point> {
      const Eigen::Vector3d c = camera.T_world_cam.inverse() * p;
      if (c.z() < 0.02) return std::nullopt;
      const Eigen::Vector2d uv = camera.project(c);
      return cv::Point(static_cast<int>(uv.x()), static_cast<int>(uv.y()));
    };
    const Eigen::Vector3d from = frame.drag_point_m.value_or(grab_->point);
    const auto a = pixel(from), b = pixel(*grab_->target);
    if (!b) return;
    const cv::Scalar colour = grab_->carry ? cv::Scalar(255, 200, 60) : cv::Scalar(60, 200, 255);
    if (a) cv::line(bgr, *a, *b, colour, 2, cv::LINE_AA);
    cv::circle(bgr, *b, 7, colour, 2, cv::LINE_AA);
  }

  void draw_insets(cv::Mat& image, cv::Rect column, const ViewFrame& frame) const {
    const int h = std::min(240, column.height / 3);
    const cv::Size panel(column.width, h);
    if (frame.camera) {
      cv::Mat tracking;
      cv::Mat rgb = frame.camera->rgb.clone();
      if (show_track_) draw_overlay(rgb, model().tracking().model, frame.camera->overlay, true);
      cv::resize(rgb, tracking, panel, 0, 0, cv::INTER_AREA);
      tracking.copyTo(image(cv::Rect(column.x, 0, panel.width, panel.height)));
      depth_panel(frame.camera->depth_m, panel).copyTo(image(cv::Rect(column.x, h, panel.width, panel.height)));
      plot_panel(frame.camera->history, frame.duration_s, panel, replay_ ? std::optional(frame.t_s) : std::nullopt).copyTo(image(cv::Rect(column.x, 2 * h, panel.width, panel.height)));
    }
    draw_label(image, "tracking camera", {column.x + 6, h - 8}, 0.42);
    draw_label(image, "depth (0-2 m)", {column.x + 6, 2 * h - 8}, 0.42);
  }

  void draw_hud(cv::Mat& image, const ViewFrame& frame) const {
    std::vector<std::string> lines;
    char text[200];
    const double fps = draw_times_.size() >= 2 ? (draw_times_.size() - 1) /
                                                      std::max(1e-9, std::chrono::duration<double>(draw_times_.back() - draw_times_.front()).count())
                                                : 0.0;
    if (replay_) {
      std::snprintf(text, sizeof text, "t = %6.2f / %.1f s   %s x%s   %.0f fps", frame.t_s, frame.duration_s,
                    frame.paused ? "paused" : "playing", format_speed(frame.speed).c_str(), fps);
    } else {
      std::snprintf(text, sizeof text, "t = %6.2f / %.1f s   seed %llu   %s   real time x%.2f   %.0f fps", frame.t_s,
                    frame.duration_s, static_cast<unsigned long long>(frame.seed),
                    frame.speed > 0.0 ? ("speed x" + format_speed(frame.speed)).c_str() : "as fast as it goes",
                    frame.real_time_factor, fps);
    }
    lines.emplace_back(text);
    if (frame.paused && !replay_) lines.emplace_back("PAUSED (space: resume, S: step)");
    if (frame.behind && !frame.paused) {
      std::snprintf(text, sizeof text, "CANNOT KEEP UP: x%.2f of the x%s asked", frame.real_time_factor, format_speed(frame.speed).c_str());
      lines.emplace_back(text);
    }
    if (frame.done && !replay_) lines.emplace_back("episode over: " + frame.outcome + "   (R: again, N: next seed)");
    if (frame.camera) {
      for (const std::string& l : frame.camera->overlay.hud.lines) lines.push_back(l);
    }
    if (frame.dragging) lines.push_back("dragging " + *frame.dragging);
    if (frame.occluder) lines.emplace_back("board in front of the tracking camera (O: away)");
    for (const std::string& m : frame.messages) lines.push_back(m);
    for (const std::string& m : messages_) lines.push_back(m);
    lines.emplace_back("H: help");
    int y = 22;
    for (const std::string& line : lines) {
      draw_label(image, line, {8, y}, 0.5);
      y += 21;
    }
  }

  void draw_help(cv::Mat& image) const {
    const auto draw = [&](const auto& lines) {
      int y = image.rows / 2 - 12 * static_cast<int>(std::size(lines));
      for (const char* line : lines) {
        draw_label(image, line, {40, y}, 0.55);
        y += 24;
      }
    };
    if (replay_) {
      draw(kReplayHelp);
    } else {
      draw(kHelp);
    }
  }

  static std::string format_speed(double speed) {
    char text[16];
    std::snprintf(text, sizeof text, speed < 1.0 ? "%.3g" : "%.0f", speed);
    return text;
  }

  // ---- files ----
  void save() {
    try {
      const std::filesystem::path file = session_->save_scene(options_.save_dir);
      std::fprintf(stderr, "[thorgrasp view] saved %s; replay: %s\n", file.string().c_str(), session_->replay_command(file).c_str());
    } catch (const std::exception& e) {
      message(std::string("cannot save: ") + e.what());
    }
  }
  void start_recording(const std::filesystem::path& file) {
    const cv::Size size = window_size();
    writer_.emplace(file, 1.0 / kFrameInterval_s, cv::Size(size.width / 2 * 2, size.height / 2 * 2));
    recording_file_ = file;
    message("recording " + file.string());
  }
  void stop_recording() {
    writer_->close();
    message("recorded " + recording_file_.string() + " (" + std::to_string(writer_->frames()) + " frames)");
    writer_.reset();
  }
  void message(std::string text) {
    std::fprintf(stderr, "[thorgrasp view] %s\n", text.c_str());
    messages_.push_back(std::move(text));
    if (messages_.size() > 3) messages_.erase(messages_.begin());
  }

  // For scripts and tests: where things are now, as a JSON file replaced atomically.
  void write_status() {
    const ViewFrame frame = current();
    const perception::CameraModel camera = view_camera();
    json status = {{"t_s", frame.t_s}, {"tick", frame.tick}, {"seed", frame.seed}, {"paused", frame.paused},
                   {"done", frame.done}, {"real_time_factor", frame.real_time_factor}, {"behind", frame.behind},
                   {"frames_drawn", frames_drawn_}, {"input_latency_ms", latency_json()},
                   {"window", {window_size().width, window_size().height}}, {"phase", frame.phase}, {"outcome", frame.outcome}};
    for (std::size_t o = 0; o < frame.world.object_poses.size(); ++o) {
      const Eigen::Vector3d p = frame.world.object_poses[o].translation();
      const Eigen::Vector3d c = camera.T_world_cam.inverse() * p;
      json object = {{"name", model().scene.objects[o].name}, {"position", vec_json(p)}};
      if (c.z() > 0.02) {
        const Eigen::Vector2d uv = camera.project(c);
        object["pixel"] = {uv.x(), uv.y()};
      }
      status["objects"].push_back(object);
    }
    const std::filesystem::path tmp = options_.status->string() + ".tmp";
    open_output(tmp, "status") << status.dump(2) << '\n';
    std::filesystem::rename(tmp, *options_.status);
  }

  enum class Mode { None, Orbit, Pan, Grab, Scrub };
  struct Grab {
    std::int32_t segment = 0;
    Eigen::Vector3d point = Eigen::Vector3d::Zero();  // where it was grabbed (world)
    bool carry = false;                               // shift: carried and put down (move_object)
    std::optional<Eigen::Vector3d> target;
  };

  ViewSession* session_ = nullptr;
  ViewReplay* replay_ = nullptr;
  const ViewOptions& options_;
  ViewFrame frame_;                            // the frame being drawn
  std::size_t replay_index_ = 0;               // the replay's frame shown
  std::optional<std::size_t> replay_frame_;    // the frame frame_ holds
  bool playing_ = false;
  double play_speed_ = 1.0, play_from_s_ = 0.0;
  Clock::time_point play_wall_;
  GLFWwindow* window_ = nullptr;
  std::optional<physics::Renderer> renderer_;
  std::optional<physics::WorldView> view_;
  std::vector<perception::CameraModel> scene_cameras_;
  Orbit orbit_;
  double table_z_ = 0.0;
  Mode mode_ = Mode::None;
  std::optional<Grab> grab_;
  Eigen::Vector2d cursor_ = Eigen::Vector2d::Zero();
  int speed_index_ = 3;
  bool show_track_ = true, show_candidates_ = true, insets_ = true, help_ = false, screenshot_ = false, quit_ = false;
  int screenshots_ = 0, recordings_ = 0;
  std::optional<VideoWriter> writer_;
  std::filesystem::path recording_file_;
  std::vector<std::string> messages_;
  std::vector<Clock::time_point> pending_inputs_, draw_times_;
  std::vector<double> latency_ms_;
  std::uint64_t frames_drawn_ = 0;
  Clock::time_point last_recorded_;
};

// GLFW for the lifetime of the viewer.
struct Glfw {
  Glfw() {
    glfwSetErrorCallback([](int code, const char* text) { std::fprintf(stderr, "[thorgrasp view] GLFW error %d: %s\n", code, text); });
    if (!glfwInit()) throw std::runtime_error("view: no display to open a window on (GLFW could not start; is DISPLAY set?)");
  }
  ~Glfw() { glfwTerminate(); }
};
}  // namespace

int run_view(const std::filesystem::path& scene_file, const ViewOptions& options) {
  const Scene scene = load_scene(scene_file, options.seed, options.randomize ? Randomize::Yes : Randomize::No);
  if (options.replay) {
    // A recorded episode: the window on the log's frames, nothing simulated.
    ViewReplay replay(scene, *options.replay);
    Glfw glfw;
    Viewer viewer(nullptr, &replay, options, "thorgrasp view: replay of " + options.replay->filename().string());
    viewer.loop();
    std::cout << json{{"replayed", options.replay->string()}, {"frames", replay.frames()}}.dump(2) << std::endl;
    return 0;
  }
  ViewSessionOptions session_options;
  session_options.paused = options.paused;
  session_options.speed = options.headless_steps ? 0.0 : options.speed;
  session_options.log = options.log;
  session_options.max_ticks = options.headless_steps;
  session_options.settings.tracker = options.tracker;
  session_options.settings.duration_s = options.duration_s;
  session_options.randomized = options.randomize;

  if (options.headless_steps) {
    // No window: the same episode, stepped as fast as it goes.
    session_options.paused = false;
    ViewSession session(scene, scene_file, session_options);
    session.start();
    session.wait_done();
    std::cout << session.summary().dump(2) << std::endl;
    return 0;
  }

  Glfw glfw;
  ViewSession session(scene, scene_file, session_options);
  json result;
  {
    Viewer viewer(&session, nullptr, options, "thorgrasp view: " + scene_file.filename().string());
    viewer.first_frame();  // the clock starts when the window shows the scene
    session.start();
    viewer.loop();
    session.stop();
    result = session.summary();
    if (result.is_null()) result = json::object();
    result["input_latency_ms"] = viewer.latency_json();
  }
  std::cout << result.dump(2) << std::endl;
  return 0;
}

}  // namespace thorgrasp::app
