#include "perception/point_cloud.hpp"

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <stdexcept>

namespace thorgrasp::perception {

namespace {

// A grid of cells over a cloud, about the cube root of its size on the longest side. A point's k
// nearest are among the points of the cells within a cube around its own cell; the cube grows until
// the k-th of them is nearer than any point outside it can be (r cell sides, for a cube reaching r
// cells beyond the point's own).
class NearestNeighbours {
 public:
  NearestNeighbours(const PointCloud& points, std::size_t k) : points_(points), k_(k) {
    Eigen::Vector3d low = points.front(), high = points.front();
    for (const Eigen::Vector3d& p : points) {
      low = low.cwiseMin(p);
      high = high.cwiseMax(p);
    }
    const double extent = (high - low).maxCoeff();
    const int per_axis = std::max(1, static_cast<int>(std::cbrt(static_cast<double>(points.size()))));
    side_ = extent > 0.0 ? extent / per_axis : 1.0;
    low_ = low;
    for (int a = 0; a < 3; ++a) dims_[a] = static_cast<int>(std::floor((high[a] - low[a]) / side_)) + 1;
    // The points by cell (a counting sort), each cell's in index order
    cell_of_.resize(points.size());
    start_.assign(static_cast<std::size_t>(dims_[0]) * dims_[1] * dims_[2] + 1, 0);
    for (std::size_t i = 0; i < points.size(); ++i) ++start_[(cell_of_[i] = flat(cell(points[i]))) + 1];
    for (std::size_t c = 1; c < start_.size(); ++c) start_[c] += start_[c - 1];
    members_.resize(points.size());
    std::vector<int> next(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < points.size(); ++i) members_[static_cast<std::size_t>(next[cell_of_[i]]++)] = static_cast<int>(i);
  }

  /// The k nearest of point i, into `out` as (squared distance, index), in that order.
  void of(std::size_t i, std::vector<std::pair<double, int>>& out) const {
    const Eigen::Vector3d& p = points_[i];
    const std::array<int, 3> c = cell(p);
    const int widest = std::max({dims_[0], dims_[1], dims_[2]});
    for (int r = 1;; ++r) {
      out.clear();
      for (int z = std::max(0, c[2] - r); z <= std::min(dims_[2] - 1, c[2] + r); ++z) {
        for (int y = std::max(0, c[1] - r); y <= std::min(dims_[1] - 1, c[1] + r); ++y) {
          for (int x = std::max(0, c[0] - r); x <= std::min(dims_[0] - 1, c[0] + r); ++x) {
            const std::size_t f = flat({x, y, z});
            for (int m = start_[f]; m < start_[f + 1]; ++m) {
              const int j = members_[static_cast<std::size_t>(m)];
              out.emplace_back((points_[static_cast<std::size_t>(j)] - p).squaredNorm(), j);
            }
          }
        }
      }
      const bool everything = r >= widest;  // the cube holds the whole grid
      if (out.size() < k_ && !everything) continue;
      const std::size_t k = std::min(k_, out.size());
      std::partial_sort(out.begin(), out.begin() + static_cast<std::ptrdiff_t>(k), out.end());
      // Outside the cube every point is at least r sides away (less a nanometre for rounding)
      const double reach = r * side_ - 1e-9;
      if (everything || (reach > 0.0 && out[k - 1].first < reach * reach)) {
        out.resize(k);
        return;
      }
    }
  }

 private:
  std::array<int, 3> cell(const Eigen::Vector3d& p) const {
    std::array<int, 3> c{};
    for (int a = 0; a < 3; ++a) c[a] = std::clamp(static_cast<int>(std::floor((p[a] - low_[a]) / side_)), 0, dims_[a] - 1);
    return c;
  }
  std::size_t flat(const std::array<int, 3>& c) const {
    return (static_cast<std::size_t>(c[2]) * dims_[1] + c[1]) * dims_[0] + c[0];
  }

  const PointCloud& points_;
  std::size_t k_;
  Eigen::Vector3d low_;
  double side_ = 1.0;
  std::array<int, 3> dims_{1, 1, 1};
  std::vector<std::size_t> cell_of_;
  std::vector<int> start_, members_;
};

}  // namespace

std::vector<std::vector<int>> nearest_neighbours(const PointCloud& points, int k) {
  for (const Eigen::Vector3d& p : points) {
    if (!p.allFinite()) throw std::invalid_argument("nearest_neighbours: the points must be finite");
  }
  std::vector<std::vector<int>> nearest(points.size());
  if (points.empty() || k <= 0) return nearest;
  const NearestNeighbours grid(points, std::min(points.size(), static_cast<std::size_t>(k)));
  std::vector<std::pair<double, int>> found;
  for (std::size_t i = 0; i < points.size(); ++i) {
    grid.of(i, found);
    nearest[i].reserve(found.size());
    for (const auto& [distance, j] : found) nearest[i].push_back(j);
  }
  return nearest;
}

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
