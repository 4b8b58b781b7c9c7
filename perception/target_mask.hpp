#pragma once
// The target mask inside the tracked box: keeps the target, drops occluders in front of it, the
// table under it and the background behind it (the role of SiamMask's mask branch in the paper).

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <opencv2/core/types.hpp>

#include "perception/point_cloud.hpp"
#include "perception/rgbd_frame.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// Depth of the template surface as the camera would see it at `T_world_object`, inside `roi`
/// (CV_32FC1, 0 where the template does not project).
cv::Mat predict_depth(const PointCloud& template_object, const Pose& T_world_object, const CameraModel& camera,
                      const cv::Rect& roi, const MaskConfig& config);

/// Share of the template's points at `T_world_object` where the camera sees more than `band_m`
/// behind them: where the object would be, the depth image shows what lies beyond it (free space).
/// The nearest valid depth within `window_px` of the point's pixel counts, so that a pose a few
/// pixels off at the silhouette is not judged by the background. An occluder in front or the
/// object's own front hiding a point never counts against a pose. Points outside the image or
/// without any depth in their window are not counted; 0 when none is.
double see_through_fraction(const PointCloud& template_object, const Pose& T_world_object, const RgbdFrame& frame,
                            double band_m, int window_px = 0);

/// A colour model of the target against its surroundings (a quantised BGR likelihood ratio).
class ColourModel {
 public:
  /// Learns from the target's pixels (mask nonzero) against the other pixels of `region`. The
  /// background has a prior of one count per bin; the target, only the neighbour spread.
  void learn(const cv::Mat& bgr, const cv::Mat& target_mask, const cv::Rect& region, int bins,
             double neighbour_weight = 0.0);
  /// Likelihood ratio target/background of each pixel of `roi` (CV_32FC1).
  cv::Mat ratio(const cv::Mat& bgr, const cv::Rect& roi) const;
  bool empty() const { return target_.empty(); }

 private:
  cv::Mat target_, background_;  // normalised histograms, bins^3
  int bins_ = 12;
};

/// The target mask over the whole image (CV_8UC1, 255 = target), set only inside `box`.
/// `table_plane` (n, d with n.p + d = 0, n up) removes the support surface.
cv::Mat target_mask(const RgbdFrame& frame, const cv::Rect2d& box, const cv::Mat& predicted_depth_roi,
                    const cv::Rect& roi, const ColourModel& colour, const Eigen::Vector4d& table_plane,
                    const MaskConfig& config);

}  // namespace thorgrasp::perception
