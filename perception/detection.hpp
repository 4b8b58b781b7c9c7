#pragma once
// Initialization by detection (paper, 6-DoF Tracking, step 1): objects standing on the table are
// found in the depth image of a top-down camera as clusters of the points above the table plane,
// each reported as an oriented 3D box standing on the table. Clusters are Euclidean in the points'
// footprints (their projections onto the table), so that side faces seen at grazing angles stay
// with their object; things stacked or hanging above one another form one cluster.
//
// Objects that touch, or stand closer than the cluster distance, share a footprint cluster; each
// cluster is split on a height map of its footprint (cells of split_cell_m keeping the highest
// point and the hue of the top-most points): neighbouring cells join while their tops differ less
// than split_height_step_m and their hue stays within split_hue_step_rad of the region's, so a
// lying cylinder's smoothly curved top stays whole while a step between two tops, or a change of
// colour, parts them. Regions with too little interior area (a steep rim, the sparse side bands,
// the cells along a border) fold into the neighbour they share the longest border with, and the
// points of border cells go to the adjacent region they resemble most. Objects of the same height
// (within the step) and of the same hue, or grey / dark ones (no hue), that touch stay one box.
//
// Box convention: z = table normal (up), x along the longer horizontal edge of the footprint,
// y = z cross x (right-handed); the sign of x is chosen so that x points along +world x (yaw in
// (-90, 90] degrees for a level table). T_world_box sits at the box centre; the box's bottom face
// is the table plane (also returned as DetectedObject::support_plane) and its top is a high
// percentile of the object's heights. The horizontal extent is that of the sampled points: exact
// for edges oblique to the pixel grid, up to one sample spacing short for edges along it.

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <optional>
#include <opencv2/core/types.hpp>
#include <vector>

#include "perception/camera_model.hpp"
#include "perception/rgbd_frame.hpp"
#include "perception/tracker.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// A plane n . p = offset_m with unit normal n pointing up (towards the camera).
struct TablePlane {
  Eigen::Vector3d normal_world = Eigen::Vector3d::UnitZ();
  double offset_m = 0.0;
  double inlier_ratio = 0.0;  ///< share of the sampled points on the plane (1 for a known height)
  bool from_ransac = false;   ///< false: the known height was used

  /// Signed height of a world point above the plane (m).
  double height_m(const Eigen::Vector3d& p_world) const { return normal_world.dot(p_world) - offset_m; }
};

/// The table plane seen by the top-down camera, following config.plane_source: RANSAC, falling
/// back to the known height when the fit fails or disagrees with it; nullopt when neither exists.
std::optional<TablePlane> estimate_table_plane(const RgbdFrame& top_down, const DetectionConfig& config);

/// Objects standing on the table in the top-down frame, largest cluster first.
/// Empty when no table plane is found.
std::vector<DetectedObject> detect_objects(const RgbdFrame& top_down, const DetectionConfig& config = {});

/// The same, without the points for which `excluded(p_world)` is true (the robots' own links, say):
/// they are dropped before clustering and never join an object. An empty function excludes nothing.
std::vector<DetectedObject> detect_objects(const RgbdFrame& top_down, const DetectionConfig& config,
                                           const std::function<bool(const Eigen::Vector3d& p_world)>& excluded);

/// Which detections may be an object of edge lengths `size_m` last seen near `near_world`: those
/// whose edge lengths, sorted (an object that fell over shows them in another order), each lie
/// within max(size_tolerance x the target's, size_floor_m) of the target's; nearest first. Empty
/// when none qualifies. Nothing but the detections and the target's own description.
std::vector<std::size_t> match_detections(const std::vector<DetectedObject>& detected, const Eigen::Vector3d& size_m,
                                          const Eigen::Vector3d& near_world, double size_tolerance, double size_floor_m);

/// Bounding rectangle of the box's 8 corners projected into `tracking_camera`, clipped to the
/// image; empty when the box is entirely behind the camera or outside the image. Edges follow
/// OpenCV's pixel-edge convention (pixel (c, r) spans [c, c + 1) x [r, r + 1)), so cropping with
/// it keeps the pixels whose centres the box covers. Parts behind the camera are clipped away.
cv::Rect2d project_box(const DetectedObject& object, const CameraModel& tracking_camera);

}  // namespace thorgrasp::perception
