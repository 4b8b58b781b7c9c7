#pragma once
// THOR + G-ICP: the paper's 6-DoF tracker of unknown objects.
//
// Per frame: Siamese 2D tracking with the THOR template memory -> target mask from depth and
// colour -> back-projection of the masked depth -> voxel filter -> Generalized-ICP of the template
// cloud (taken at initialization, its unseen back completed by a half turn) onto the observation,
// starting from the constant-velocity prediction or the kinematic-map pose the caller passes while
// the robot holds the object. A fit is trusted when it is close, explains the observation and puts
// no template point where the camera sees free space. When the prediction fails: the last pose, the
// 2D box's centre, then G-ICP from the rotations of the box frame (docs/tracking.md, steps 5-9).

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "perception/features.hpp"
#include "perception/registration.hpp"
#include "perception/siamese_tracker.hpp"
#include "perception/target_mask.hpp"
#include "perception/thor_memory.hpp"
#include "perception/tracker.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// The THOR + G-ICP tracker (settings: ThorGicpConfig in perception/tracker_config.hpp). The
/// feature extractor defaults to GradientColourFeatures with config.features.
class ThorGicpTracker final : public ObjectTracker {
 public:
  explicit ThorGicpTracker(ThorGicpConfig config = {}, std::unique_ptr<FeatureExtractor> features = nullptr);
  ~ThorGicpTracker() override;
  void initialize(const RgbdFrame& frame, const DetectedObject& object) override;
  TrackResult track(const RgbdFrame& frame, const std::optional<Pose>& guess) override;
  /// The prediction and the 2D search of the colour image, then (the depth ready) the registration.
  TrackResult track_as_depth_arrives(const RgbdFrame& frame, const std::optional<Pose>& guess,
                                     const std::function<void()>& depth_ready) override;
  /// The hypotheses of the lost-track recovery around the detected box, confirmed in the tracking frame.
  std::optional<Pose> reacquire(const RgbdFrame& frame, const DetectedObject& object) override;
  std::string name() const override { return "thor-gicp"; }

  const PointCloud& template_cloud() const { return template_object_; }  ///< in the object frame

 private:
  // One registration attempt from a prior pose: mask, points, G-ICP; trusted when the fit is good.
  struct Attempt {
    TrackResult result;
    bool trusted = false;
    double see_through = 1.0;  ///< see_through_fraction of the registered pose
    double cost = 1e9;         ///< lower is better: rmse, unexplained points and see-through, each scaled
    /// Projector onto the rotation axes (world) the fit barely constrains; none when too little was visible to tell.
    std::optional<Eigen::Matrix3d> unchecked_turns;
  };
  Attempt register_frame(const RgbdFrame& frame, const cv::Rect2d& box, const Pose& prior, double score) const;
  // Registers an observed cloud from `start` and judges the fit (trust, cost).
  Attempt register_points(const RgbdFrame& frame, const PointCloud& observed, const Pose& start) const;
  // Along translation directions the visible surface does not constrain (two planes, a cylinder's
  // axis), moves the pose so that the visible, unoccluded template centroid meets the observation's;
  // about rotation axes it does not show, keeps the last pose's turn. `unchecked_turns` (when enough
  // was visible) gets the projector onto the rotation axes below unchecked_turn_eigenvalue.
  Pose hold_free_directions(const RgbdFrame& frame, const PointCloud& observed, const Pose& T,
                            std::optional<Eigen::Matrix3d>& unchecked_turns) const;
  // Re-acquisition: a colour mask independent of the prediction, G-ICP from the 24 rotations of the
  // box frame composed with the prediction, each centred on the observation; the best fit wins.
  Attempt recover(const RgbdFrame& frame, const cv::Rect2d& box, const Pose& prior, double score) const;
  // recover(), then the usual mask and fit from its winner: the refined fit when trusted, else the winner.
  Attempt recover_refined(const RgbdFrame& frame, const cv::Rect2d& box, const Pose& prior, double score) const;

  ThorGicpConfig config_;
  std::unique_ptr<SiameseTracker> siamese_;
  std::unique_ptr<Registration> registration_;
  ColourModel colour_;
  PointCloud template_object_;
  std::vector<Eigen::Vector3d> template_normals_;  // unit normals of the template points, object frame
  Eigen::Vector3d template_min_, template_max_;  // bounds of the template in the object frame
  Eigen::Vector4d table_plane_{0, 0, 1, 0};
  Pose T_world_object_ = Pose::Identity();
  Pose T_world_object_previous_ = Pose::Identity();
  Eigen::Matrix3d unchecked_turns_ = Eigen::Matrix3d::Zero();  // of the last trusted fit: not extrapolated
  int bad_frames_ = 0;
  bool lost_ = false;
};

}  // namespace thorgrasp::perception
