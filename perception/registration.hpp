#pragma once
// Rigid registration of the fixed template cloud onto an observed cloud (Generalized-ICP).

#include <memory>
#include <string>

#include "perception/point_cloud.hpp"
#include "perception/pose.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// What one alignment returned.
struct RegistrationResult {
  Pose T_world_template = Pose::Identity();  ///< maps template (object-frame) points into the world
  bool converged = false;
  int iterations = 0;
  int num_inliers = 0;        ///< observed points with a template partner within the distance
  double inlier_ratio = 0.0;  ///< num_inliers / observed points
  double rmse_m = 0.0;        ///< point-to-point RMS distance of the inlier pairs
};

/// A registration backend holding the (fixed) template cloud.
class Registration {
 public:
  virtual ~Registration() = default;
  /// Sets the template cloud, in the object frame; precomputes what the backend can.
  virtual void set_template(const PointCloud& template_object) = 0;
  /// Aligns the template onto `observed_world`, starting from `guess`.
  virtual RegistrationResult align(const PointCloud& observed_world, const Pose& guess) = 0;
  virtual std::string name() const = 0;
};

/// The project's own GICP: fixed template (lookup grid + covariances computed once), Gauss-Newton
/// on SE(3) with the plane-to-plane GICP cost. The default backend.
std::unique_ptr<Registration> make_fast_gicp(const RegistrationSetting& setting = {});

/// pcl::GeneralizedIterativeClosestPoint, tuned for 0.1 m objects (see docs/tracking.md).
/// The reference backend.
std::unique_ptr<Registration> make_pcl_gicp(const RegistrationSetting& setting = {});

}  // namespace thorgrasp::perception
