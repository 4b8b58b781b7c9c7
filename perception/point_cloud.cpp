#include "perception/point_cloud.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace thorgrasp::perception {

PointCloud back_project(const cv::Mat& depth_m, const cv::Mat& mask, const CameraModel& camera, int stride) {
  // Check the inputs: float depth, a byte mask of the same size, a positive stride
  if (depth_m.type() != CV_32FC1) throw std::invalid_argument("back_project: depth must be CV_32FC1");
  if (mask.type() != CV_8UC1 || mask.size() != depth_m.size()) {
    throw std::invalid_argument("back_project: mask must be CV_8UC1 and of the depth image's size");
  }
  if (stride < 1) throw std::invalid_argument("back_project: stride must be >= 1");

  // Lift every selected pixel with a valid depth into the world, row by row, reading only the
  // mask's bounding box (on the stride's grid from pixel (0, 0))
  PointCloud points_world;
  const cv::Rect box = cv::boundingRect(mask);
  const auto first_on_grid = [stride](int from) { return (from + stride - 1) / stride * stride; };
  for (int v = first_on_grid(box.y); v < box.y + box.height; v += stride) {
    const float* depth_row = depth_m.ptr<float>(v);
    const std::uint8_t* mask_row = mask.ptr<std::uint8_t>(v);
    for (int u = first_on_grid(box.x); u < box.x + box.width; u += stride) {
      const float z_m = depth_row[u];
      if (mask_row[u] == 0 || !std::isfinite(z_m) || z_m <= 0.0f) continue;
      points_world.push_back(camera.back_project_world(u, v, z_m));
    }
  }
  return points_world;
}

}  // namespace thorgrasp::perception
