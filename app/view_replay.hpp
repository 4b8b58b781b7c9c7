#pragma once
// `thorgrasp view SCENE --replay run.jsonl`: a recorded episode (the log of `run --log` or
// `view --log`) shown frame by frame without simulating. The world's poses come from the log (the
// objects' true poses, each robot's measured joint angles and gripper width, through the
// simulator's own kinematics); the tracking camera's view is rendered from them without noise; the
// tracker's pose, the followed grasp candidate and the phase are the logged ones.

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "app/view_session.hpp"
#include "perception/obstacle_map.hpp"
#include "physics/world.hpp"

namespace thorgrasp::app {

class ViewReplay {
 public:
  /// Reads the log. Throws std::invalid_argument naming the file and line when a line is not a
  /// frame of this scene (not JSON, a key missing, other objects or robots than the scene's).
  ViewReplay(const Scene& scene, const std::filesystem::path& log);
  ~ViewReplay();

  std::size_t frames() const { return frames_.size(); }
  double time_of(std::size_t frame) const { return frames_.at(frame).t_s; }
  double duration_s() const { return frames_.back().t_s; }
  const EpisodeModel& model() const { return *model_; }
  const physics::World& world() const { return *world_; }
  /// The frame closest to t (the last one at or before it).
  std::size_t frame_at(double t_s) const;
  /// Frame `frame` as the window draws it; the tracking camera's image is rendered with `view`.
  ViewFrame frame(std::size_t frame, physics::WorldView& view);

 private:
  struct Frame {
    double t_s = 0.0;
    std::vector<Eigen::Isometry3d> objects;
    std::vector<Eigen::VectorXd> q;
    std::vector<double> gripper_width_m;
    std::vector<std::string> phases;               ///< per robot, "" for a scripted one
    std::vector<std::optional<Eigen::Isometry3d>> followed;  ///< per robot: the followed candidate's TCP
    std::vector<std::string> active_events;
    std::vector<perception::OrientedBox> obstacles;  ///< the obstacle map as the robots believed it
    std::optional<Eigen::Isometry3d> tracked;      ///< the tracker's estimate
    bool lost = false;
    double score = 0.0, rmse_m = 0.0;
    std::string tracker;
  };
  std::filesystem::path log_;
  std::unique_ptr<EpisodeModel> model_;
  std::unique_ptr<physics::World> world_;   ///< the simulator's kinematics of the robots
  std::vector<Frame> frames_;
  std::vector<ViewCameraFrame::Sample> history_;
};

}  // namespace thorgrasp::app
