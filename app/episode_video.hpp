#pragma once
// The video of an episode: at every tracking-camera frame, the tracking view beside the overview,
// with the tracker's box, mask and axes, the grasp candidates and a HUD (README, "Command line").
//
// The episode's thread only gathers what a frame shows (a snapshot of the world's poses, the
// tracking image, the overlays' inputs, the HUD's text) and hands it over; a worker thread with
// its own EGL context renders the overview, draws and encodes. The video reads the episode and
// never writes to it, so an episode is the same with and without it; the frames are written in
// order, so the file is the same whatever the threads' timing.

#include <condition_variable>
#include <deque>
#include <exception>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <thread>
#include <vector>

#include "app/episode.hpp"
#include "app/metrics.hpp"
#include "app/video.hpp"

namespace thorgrasp::app {

/// What a frame's overlays show, gathered on the episode's thread from the episode as it is at the
/// frame (the video and the viewer draw it): the HUD's lines, the grasp candidates of the robots
/// approaching, the tracker's box, mask and estimated and true poses.
struct FrameOverlay {
  Hud hud;
  struct Candidates {
    std::vector<CandidateMarker> markers;
    int chosen = -1;
    std::vector<Eigen::Vector3d> path_world;  ///< the TCP along the backstepping path T (q0 -> q*)
  };
  std::vector<Candidates> candidates;  ///< of the robots approaching a grasp
  struct Track {
    perception::TrackResult result;  ///< with its own copy of the mask
    Eigen::Isometry3d T_world_estimate, T_world_true;
  };
  std::optional<Track> track;
  std::vector<perception::OrientedBox> obstacles;   ///< the obstacle map as the robots believe it
};
FrameOverlay gather_overlay(const Episode& episode, const SensedFrame& frame);

/// Draws the overlay's candidates and track into a camera's image (the tracker's box and mask only
/// when the camera is the tracking camera).
void draw_overlay(cv::Mat& bgr, const perception::CameraModel& camera, const FrameOverlay& overlay, bool tracking_camera);

/// The same camera with its image scaled to `size` (pixel centres map onto pixel centres), so that
/// a view is rendered at the size it is shown at instead of being resized.
perception::CameraModel scaled_to(perception::CameraModel camera, cv::Size size);

class EpisodeVideo : public EpisodeSubscriber {
 public:
  /// Opens the MP4 for the model's tracking camera rate and panel size. Throws std::runtime_error
  /// naming the file when no codec can write it.
  EpisodeVideo(const std::filesystem::path& file, const EpisodeModel& model);
  /// Finishes the video (errors are lost here: call finish() to hear of them).
  ~EpisodeVideo() override;
  EpisodeVideo(const EpisodeVideo&) = delete;
  EpisodeVideo& operator=(const EpisodeVideo&) = delete;

  /// Starts the worker on the first reset (its renderer uploads the world's meshes).
  void on_reset(const Episode& episode) override;
  void on_frame(const Episode& episode, const SensedFrame& frame) override;

  /// Waits until every frame handed over is written and closes the file; rethrows the worker's
  /// error, if it had one. Later frames are refused.
  void finish();
  /// {"file", "codec", "frames"} for the summary (after finish()).
  nlohmann::json summary() const;
  /// Wall times (ms) per frame: `overview_render` and `video_encode` (overlays, panel, encoder) on
  /// the worker, `video_handover` on the episode's thread (gathering, and waiting when the worker
  /// is behind). After finish().
  nlohmann::json stage_times() const;

 private:
  /// Everything one frame of the video shows, gathered on the episode's thread.
  struct Job {
    physics::WorldSnapshot world;
    cv::Mat tracking_view;  ///< the tracking camera's image (a copy)
    FrameOverlay overlay;
  };

  void work(const physics::World& world);  // the worker thread's body
  void draw(physics::WorldView& view, Job& job);

  static constexpr std::size_t kQueueCapacity = 3;
  std::filesystem::path file_;
  VideoWriter writer_;
  perception::CameraModel tracking_camera_, overview_camera_;  ///< the overview at the panel's size
  std::thread worker_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<Job> queue_;
  bool ready_ = false, closing_ = false, finished_ = false;
  std::exception_ptr error_;
  StageTimes worker_times_;    ///< written by the worker only
  StageTimes handover_times_;  ///< written by the episode's thread only
};

}  // namespace thorgrasp::app
