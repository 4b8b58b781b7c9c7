#pragma once
// MP4 export of an episode: the tracking camera beside an overview camera, with a HUD.

#include <filesystem>
#include <memory>
#include <opencv2/core/mat.hpp>
#include <string>
#include <vector>

#include "perception/camera_model.hpp"
#include "perception/tracker.hpp"
#include "physics/media.hpp"

namespace thorgrasp::app {

/// How the MP4 is encoded (x264's preset and rate factor, the encoder's threads).
using VideoSettings = physics::VideoEncoding;

/// Writes frames to an MP4 with libavformat / libavcodec (through the media plugin,
/// physics/media.hpp): H.264 through libx264 ('avc1'), else MPEG-4 part 2 ('mp4v').
class VideoWriter {
 public:
  /// Opens the file. Throws std::runtime_error naming the file when it cannot be written (no
  /// encoder, an odd size, an unwritable path).
  VideoWriter(const std::filesystem::path& file, double fps, cv::Size size, const VideoSettings& settings = {});
  VideoWriter(VideoWriter&&) noexcept;
  VideoWriter& operator=(VideoWriter&&) noexcept;
  ~VideoWriter();
  void write(const cv::Mat& bgr);
  /// Finishes the file (also done on destruction); later writes are refused.
  void close();
  const std::string& codec() const { return codec_; }
  int frames() const { return frames_; }
  cv::Size size() const { return size_; }

 private:
  cv::Size size_;
  std::unique_ptr<physics::VideoEncoder> encoder_;
  std::string codec_;
  int frames_ = 0;
};

/// The HUD's text lines, drawn top-left over the panel.
struct Hud {
  double time_s = 0.0;
  std::vector<std::string> lines;
};

/// White text on a black box, its baseline at `origin`.
void draw_label(cv::Mat& image, const std::string& text, cv::Point origin, double scale = 0.5);

/// Tracking view (left) and overview (right, scaled to fill `size`), each labelled, with the HUD on top.
cv::Mat compose_panel(const cv::Mat& tracking_bgr, const cv::Mat& overview_bgr, const Hud& hud, cv::Size size);

/// Draws the tracker's view into a tracking-camera image: the mask (tinted), the 2D box, the
/// estimated pose axes (thick) over the true ones (thin), both of length `axis_m`.
void draw_tracking(cv::Mat& bgr, const perception::TrackResult& result, const perception::CameraModel& camera,
                   const Eigen::Isometry3d& T_world_estimate, const Eigen::Isometry3d& T_world_true, double axis_m);

/// Draws grasp candidates as ghost TCP frames (thin axes, greyed when infeasible) and the followed
/// one as thick axes with a ring; `chosen` < 0 when none is followed.
struct CandidateMarker {
  Eigen::Isometry3d T_world_tcp = Eigen::Isometry3d::Identity();
  bool feasible = false;
};
void draw_candidates(cv::Mat& bgr, const perception::CameraModel& camera, const std::vector<CandidateMarker>& candidates,
                     int chosen, double axis_m);
/// Draws a world polyline (the TCP along the backstepping path T) as a thin cyan line.
void draw_path(cv::Mat& bgr, const perception::CameraModel& camera, const std::vector<Eigen::Vector3d>& points_world);
/// Draws an oriented box's 12 edges (an obstacle as the robot believes it) as thin magenta lines;
/// edges are clipped at the camera's near plane.
void draw_wire_box(cv::Mat& bgr, const perception::CameraModel& camera, const Eigen::Isometry3d& T_world_box,
                   const Eigen::Vector3d& size_m);

}  // namespace thorgrasp::app
