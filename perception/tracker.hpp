#pragma once
// The 6-DoF object tracker interface: THOR + G-ICP and the particle-filter baseline both implement it.

#include <functional>
#include <memory>
#include <optional>
#include <opencv2/core/types.hpp>
#include <string>

#include "perception/point_cloud.hpp"
#include "perception/pose.hpp"
#include "perception/rgbd_frame.hpp"

namespace thorgrasp::perception {

/// An object found by detection: an oriented 3D box whose axes follow the box edges.
struct DetectedObject {
  Pose T_world_box = Pose::Identity();  ///< box centre; x, y, z along the box edges (z up-most)
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();  ///< edge lengths along the box axes
  PointCloud points_world;                            ///< the object's points seen by the detector
  Eigen::Vector4d support_plane{0.0, 0.0, 1.0, 0.0};  ///< the table it stands on: n.p + d = 0, n up
};

/// What the tracker reports for one frame.
struct TrackResult {
  Pose T_world_object = Pose::Identity();  ///< estimated pose of the detected box frame
  bool lost = false;                       ///< the tracker does not trust this estimate
  double score_2d = 0.0;                   ///< appearance match of the 2D tracker (0..1), 0 if none
  double fitness_rmse_m = 0.0;             ///< registration RMS distance
  double inlier_ratio = 0.0;               ///< observed points explained by the template
  cv::Rect2d box;                          ///< 2D box in the tracking image (empty if none)
  cv::Mat mask;                            ///< CV_8UC1 target mask in the tracking image (empty if none)
  int observed_points = 0;                 ///< after the voxel filter
  double ms_total = 0.0;                   ///< wall time of track()
  double ms_registration = 0.0;            ///< of which registration
  double ms_2d = 0.0;                      ///< of which the 2D tracker (THOR: Siamese matching and the template memory)
  double ms_depth_wait = 0.0;              ///< of which waiting for the depth (track_as_depth_arrives)
};

/// A 6-DoF tracker of one unknown object, fed camera frames.
class ObjectTracker {
 public:
  virtual ~ObjectTracker() = default;
  /// Starts tracking the detected object in the first tracking-camera frame.
  virtual void initialize(const RgbdFrame& frame, const DetectedObject& object) = 0;
  /// Tracks into the next frame. `guess`: the pose predicted by the kinematic map while the robot
  /// holds the object (T_world_tcp(q) * T_tcp_object), nullopt otherwise.
  virtual TrackResult track(const RgbdFrame& frame, const std::optional<Pose>& guess) = 0;
  /// track() into a frame whose depth is still being made ready (by another thread: a driver's
  /// depth processing, a filter) while its colour image already is: `frame.rgb` and `frame.camera`
  /// may be read at once, `frame.depth_m` only once `depth_ready()` has returned, which the tracker
  /// calls once. The result is track()'s on the finished frame. The default waits for the depth
  /// first; THOR + G-ICP searches the colour image meanwhile.
  virtual TrackResult track_as_depth_arrives(const RgbdFrame& frame, const std::optional<Pose>& guess,
                                             const std::function<void()>& depth_ready) {
    depth_ready();
    return track(frame, guess);
  }
  /// While lost: a new detection of the target (from the detection camera, matched to it by
  /// match_detections) to start again from. Returns the pose and clears `lost` when the tracking
  /// frame confirms it; nullopt leaves the tracker as it was. The default cannot re-acquire.
  virtual std::optional<Pose> reacquire(const RgbdFrame& frame, const DetectedObject& object) { return std::nullopt; }
  virtual std::string name() const = 0;
};

}  // namespace thorgrasp::perception
