#pragma once
// Point clouds as the tracker uses them (PCL types stay inside the files that adapt PCL).

#include <Eigen/Core>
#include <opencv2/core/mat.hpp>
#include <vector>

#include "perception/camera_model.hpp"

namespace thorgrasp::perception {

/// 3D points in metres, in the frame their user states (world or object).
using PointCloud = std::vector<Eigen::Vector3d>;

/// World points of the pixels where `mask` (CV_8UC1, nonzero = use) is set and depth is valid,
/// taking every `stride`-th pixel in both directions. Depth 0 or non-finite is skipped.
PointCloud back_project(const cv::Mat& depth_m, const cv::Mat& mask, const CameraModel& camera, int stride = 1);

/// Centroid of each occupied cubic voxel of edge `leaf_m` (PCL's VoxelGrid behaviour), in a
/// deterministic order. Points with non-finite coordinates are dropped.
PointCloud voxel_filter(const PointCloud& points, double leaf_m);

/// The indices of the `k` nearest points of each point (itself among them, at distance 0), nearest
/// first, equal distances by index: the first k of all points sorted by (squared distance, index),
/// found in a grid around each point. Every point when the cloud has fewer than `k`. Throws
/// std::invalid_argument for a non-finite point.
std::vector<std::vector<int>> nearest_neighbours(const PointCloud& points, int k);

}  // namespace thorgrasp::perception
