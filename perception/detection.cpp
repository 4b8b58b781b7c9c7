#include "perception/detection.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <random>
#include <unordered_map>
#include <utility>
#include <vector>

namespace thorgrasp::perception {

namespace {

/// A pixel returns depth when it holds a finite positive value.
bool valid_depth(float z_m) { return std::isfinite(z_m) && z_m > 0.0f; }

/// World points of every `stride`-th pixel with valid depth.
std::vector<Eigen::Vector3d> back_project_all(const RgbdFrame& frame, int stride) {
  std::vector<Eigen::Vector3d> points;
  const cv::Mat& depth = frame.depth_m;
  if (depth.empty() || depth.type() != CV_32FC1) return points;
  const int step = std::max(1, stride);
  points.reserve(static_cast<std::size_t>(depth.rows / step + 1) * (depth.cols / step + 1));
  for (int r = 0; r < depth.rows; r += step) {
    const float* row = depth.ptr<float>(r);
    for (int c = 0; c < depth.cols; c += step) {
      if (!valid_depth(row[c])) continue;
      points.push_back(frame.camera.back_project_world(c, r, row[c]));
    }
  }
  return points;
}

/// Least-squares plane through the points (centroid and smallest principal axis), normal towards `eye`.
TablePlane fit_plane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& eye_world) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) cov += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d n = eig.eigenvectors().col(0).normalized();
  if (n.dot(eye_world - mean) < 0.0) n = -n;
  TablePlane plane;
  plane.normal_world = n;
  plane.offset_m = n.dot(mean);
  plane.from_ransac = true;
  return plane;
}

/// Points of `points` within `distance_m` of the plane.
std::vector<Eigen::Vector3d> plane_inliers(const std::vector<Eigen::Vector3d>& points, const TablePlane& plane,
                                           double distance_m) {
  std::vector<Eigen::Vector3d> inliers;
  for (const auto& p : points) {
    if (std::abs(plane.height_m(p)) < distance_m) inliers.push_back(p);
  }
  return inliers;
}

/// RANSAC plane with the most support, refined by least squares on its inliers; nullopt if none.
std::optional<TablePlane> ransac_plane(const RgbdFrame& frame, const DetectionConfig& config) {
  // Sample the depth image sparsely: the table covers most of it
  const std::vector<Eigen::Vector3d> points = back_project_all(frame, config.ransac_pixel_stride);
  if (points.size() < 3) return std::nullopt;
  const Eigen::Vector3d eye = frame.camera.T_world_cam.translation();

  // Hypotheses from three random points; keep the one with the most inliers
  std::mt19937_64 rng(config.ransac_seed);
  std::uniform_int_distribution<std::size_t> pick(0, points.size() - 1);
  std::size_t best_count = 0;
  TablePlane best;
  for (int it = 0; it < config.ransac_iterations; ++it) {
    const Eigen::Vector3d& a = points[pick(rng)];
    const Eigen::Vector3d& b = points[pick(rng)];
    const Eigen::Vector3d& c = points[pick(rng)];
    const Eigen::Vector3d cross = (b - a).cross(c - a);
    if (cross.norm() < 1e-9) continue;
    TablePlane h;
    h.normal_world = cross.normalized();
    if (h.normal_world.dot(eye - a) < 0.0) h.normal_world = -h.normal_world;
    h.offset_m = h.normal_world.dot(a);
    std::size_t count = 0;
    for (const auto& p : points) count += std::abs(h.height_m(p)) < config.plane_inlier_distance_m;
    if (count > best_count) {
      best_count = count;
      best = h;
    }
  }
  if (best_count < 3) return std::nullopt;

  // Refine on the inliers twice (the second pass uses the refined plane's inliers)
  for (int pass = 0; pass < 2; ++pass) {
    const auto inliers = plane_inliers(points, best, config.plane_inlier_distance_m);
    if (inliers.size() < 3) return std::nullopt;
    best = fit_plane(inliers, eye);
    best.inlier_ratio = static_cast<double>(inliers.size()) / static_cast<double>(points.size());
  }
  best.inlier_ratio =
      static_cast<double>(plane_inliers(points, best, config.plane_inlier_distance_m).size()) /
      static_cast<double>(points.size());
  return best;
}

/// The horizontal plane z = table_z_m.
TablePlane known_plane(double table_z_m) {
  TablePlane plane;
  plane.normal_world = Eigen::Vector3d::UnitZ();
  plane.offset_m = table_z_m;
  plane.inlier_ratio = 1.0;
  plane.from_ransac = false;
  return plane;
}

/// Whether a fitted plane agrees with the known table height (at the point under the camera).
bool agrees_with_height(const TablePlane& plane, const Eigen::Vector3d& eye_world, double table_z_m,
                        const DetectionConfig& config) {
  const double cos_tilt = plane.normal_world.dot(Eigen::Vector3d::UnitZ());
  if (cos_tilt < std::cos(config.table_check_angle_rad)) return false;
  const double plane_z_under_eye =
      (plane.offset_m - plane.normal_world.x() * eye_world.x() - plane.normal_world.y() * eye_world.y()) /
      plane.normal_world.z();
  return std::abs(plane_z_under_eye - table_z_m) < config.table_check_distance_m;
}

/// An orthonormal frame on the table plane: e1 is world x projected onto the table, e2 = n x e1.
struct TableFrame {
  Eigen::Vector3d e1;
  Eigen::Vector3d e2;
  Eigen::Vector3d n;
  double offset_m = 0.0;

  explicit TableFrame(const TablePlane& plane) : n(plane.normal_world), offset_m(plane.offset_m) {
    e1 = Eigen::Vector3d::UnitX() - n.x() * n;
    if (e1.norm() < 1e-6) e1 = n.unitOrthogonal();
    e1.normalize();
    e2 = n.cross(e1);
  }
  /// Footprint coordinates of a world point (m along e1, e2).
  Eigen::Vector2d footprint(const Eigen::Vector3d& p_world) const { return {e1.dot(p_world), e2.dot(p_world)}; }
  /// World point at footprint coordinates `xy_m` and `height_m` above the table.
  Eigen::Vector3d to_world(const Eigen::Vector2d& xy_m, double height_m) const {
    return (offset_m + height_m) * n + xy_m.x() * e1 + xy_m.y() * e2;
  }
};

/// A point above the table: world position, footprint on the table, height.
struct TablePoint {
  Eigen::Vector3d p_world;
  Eigen::Vector2d xy_m;
  double height_m = 0.0;
};

/// Integer cell of a footprint point in a grid of edge `cell_m`, offset by (dx, dy), packed into one key.
std::int64_t cell_key(const Eigen::Vector2d& xy_m, double cell_m, int dx = 0, int dy = 0) {
  const auto ix = static_cast<std::int64_t>(std::floor(xy_m.x() / cell_m)) + dx;
  const auto iy = static_cast<std::int64_t>(std::floor(xy_m.y() / cell_m)) + dy;
  constexpr std::int64_t kSpan = std::int64_t{1} << 31;
  return (ix + kSpan / 2) * kSpan + (iy + kSpan / 2);
}

/// Euclidean clusters of the footprints: points linked by chains of neighbours closer than
/// `distance_m` on the table. Clustering the footprint keeps an object's side faces, which a
/// top-down camera sees at grazing angles as sparse bands, with its top. A hash grid with cells of
/// that size limits the search to the 9 surrounding cells; assigned points leave their cell so that
/// each is compared only while it is unassigned.
std::vector<std::vector<int>> footprint_clusters(const std::vector<TablePoint>& points, double distance_m) {
  // Bucket the points by cell
  std::unordered_map<std::int64_t, std::vector<int>> grid;
  for (int i = 0; i < static_cast<int>(points.size()); ++i) grid[cell_key(points[i].xy_m, distance_m)].push_back(i);

  // Flood fill from each unassigned point
  const double distance_sq = distance_m * distance_m;
  std::vector<char> assigned(points.size(), 0);
  std::vector<std::vector<int>> clusters;
  for (int seed = 0; seed < static_cast<int>(points.size()); ++seed) {
    if (assigned[seed]) continue;
    std::vector<int> cluster{seed};
    assigned[seed] = 1;
    for (std::size_t head = 0; head < cluster.size(); ++head) {
      const Eigen::Vector2d xy = points[cluster[head]].xy_m;
      for (int dx = -1; dx <= 1; ++dx) {
        for (int dy = -1; dy <= 1; ++dy) {
          const auto cell = grid.find(cell_key(xy, distance_m, dx, dy));
          if (cell == grid.end()) continue;
          auto& members = cell->second;
          for (std::size_t k = 0; k < members.size();) {
            const int j = members[k];
            const bool take = !assigned[j] && (points[j].xy_m - xy).squaredNorm() < distance_sq;
            if (take) {
              assigned[j] = 1;
              cluster.push_back(j);
            }
            if (assigned[j]) {
              members[k] = members.back();
              members.pop_back();
            } else {
              ++k;
            }
          }
        }
      }
    }
    clusters.push_back(std::move(cluster));
  }
  return clusters;
}

/// Value at quantile `q` (0..1) of `values` (reordered).
double quantile(std::vector<double>& values, double q) {
  const auto index = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(values.size() - 1));
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(index), values.end());
  return values[index];
}

/// The box of one cluster standing on the table (see the header for the axis convention), or
/// nullopt when it is larger than an object may be. Its horizontal extent is that of the sampled
/// points: exact for edges oblique to the pixel grid, up to one sample spacing short for aligned ones.
std::optional<DetectedObject> fit_box(const std::vector<TablePoint>& points, const std::vector<int>& cluster,
                                      const TableFrame& table, const DetectionConfig& config) {
  // Footprints relative to the cluster mean (float precision for OpenCV) and heights
  Eigen::Vector2d mean_xy = Eigen::Vector2d::Zero();
  for (const int i : cluster) mean_xy += points[i].xy_m;
  mean_xy /= static_cast<double>(cluster.size());
  std::vector<cv::Point2f> footprint;
  std::vector<double> heights_m;
  footprint.reserve(cluster.size());
  for (const int i : cluster) {
    const Eigen::Vector2d xy = points[i].xy_m - mean_xy;
    footprint.emplace_back(static_cast<float>(xy.x()), static_cast<float>(xy.y()));
    heights_m.push_back(points[i].height_m);
  }

  // Top: a high percentile of the heights, so that single noisy points do not raise the box
  const double top_m = quantile(heights_m, config.top_percentile);

  // Minimum-area rectangle of the footprint: its longer and shorter edge directions
  const cv::RotatedRect rect = cv::minAreaRect(footprint);
  std::array<cv::Point2f, 4> corners;
  rect.points(corners.data());
  const Eigen::Vector2d edge_a(corners[1].x - corners[0].x, corners[1].y - corners[0].y);
  const Eigen::Vector2d edge_b(corners[2].x - corners[1].x, corners[2].y - corners[1].y);
  const bool a_longer = edge_a.norm() >= edge_b.norm();
  const double long_m = (a_longer ? edge_a : edge_b).norm();
  const double short_m = (a_longer ? edge_b : edge_a).norm();
  const Eigen::Vector2d u_long =
      long_m > 1e-9 ? Eigen::Vector2d((a_longer ? edge_a : edge_b) / long_m) : Eigen::Vector2d::UnitX();

  // x along the long edge, pointing along +world x; y completes the right-handed frame with z up
  Eigen::Vector3d x_axis = table.e1 * u_long.x() + table.e2 * u_long.y();
  if (std::abs(x_axis.x()) > 1e-9 ? x_axis.x() < 0.0 : x_axis.y() < 0.0) x_axis = -x_axis;

  DetectedObject object;
  object.size_m = {long_m, short_m, top_m};
  if (object.size_m.maxCoeff() > config.max_object_size_m || top_m <= 0.0) return std::nullopt;
  object.T_world_box.linear().col(0) = x_axis;
  object.T_world_box.linear().col(1) = table.n.cross(x_axis);
  object.T_world_box.linear().col(2) = table.n;
  const Eigen::Vector2d centre_xy = mean_xy + Eigen::Vector2d(rect.center.x, rect.center.y);
  object.T_world_box.translation() = table.to_world(centre_xy, 0.5 * top_m);
  object.support_plane << table.n, -table.offset_m;  // n.p + d = 0 with d = -offset
  object.points_world.reserve(cluster.size());
  for (const int i : cluster) object.points_world.push_back(points[i].p_world);
  return object;
}

}  // namespace

std::optional<TablePlane> estimate_table_plane(const RgbdFrame& top_down, const DetectionConfig& config) {
  // A known height is used as it is
  if (config.plane_source == TablePlaneSource::KnownHeight) {
    if (!config.table_z_m) return std::nullopt;
    return known_plane(*config.table_z_m);
  }

  // RANSAC, accepted when it explains enough points and agrees with the known height (if any)
  const auto fitted = ransac_plane(top_down, config);
  const Eigen::Vector3d eye = top_down.camera.T_world_cam.translation();
  const bool enough = fitted && fitted->inlier_ratio >= config.min_plane_inlier_ratio;
  if (enough && (!config.table_z_m || agrees_with_height(*fitted, eye, *config.table_z_m, config))) return fitted;
  if (config.table_z_m) return known_plane(*config.table_z_m);
  return std::nullopt;
}

std::vector<DetectedObject> detect_objects(const RgbdFrame& top_down, const DetectionConfig& config) {
  // Table plane first: everything on or below it is background
  const auto plane = estimate_table_plane(top_down, config);
  if (!plane) return {};

  // Points above the table by more than the minimum height, in table coordinates
  const TableFrame table(*plane);
  std::vector<TablePoint> above;
  for (const auto& p : back_project_all(top_down, config.pixel_stride)) {
    const double height_m = plane->height_m(p);
    if (height_m > config.min_height_m) above.push_back({p, table.footprint(p), height_m});
  }

  // Cluster the footprints and fit one box per large enough cluster
  std::vector<DetectedObject> objects;
  for (const auto& cluster : footprint_clusters(above, config.cluster_distance_m)) {
    if (static_cast<int>(cluster.size()) < config.min_cluster_points) continue;
    if (auto box = fit_box(above, cluster, table, config)) objects.push_back(std::move(*box));
  }

  // Largest first; ties keep the clustering order, which follows the image rows
  std::stable_sort(objects.begin(), objects.end(), [](const DetectedObject& a, const DetectedObject& b) {
    return a.points_world.size() > b.points_world.size();
  });
  return objects;
}

cv::Rect2d project_box(const DetectedObject& object, const CameraModel& tracking_camera) {
  // Corners in the camera frame; corner i has bit k set where it lies on the + side of axis k
  constexpr double kNearM = 1e-3;
  const Pose T_cam_box = tracking_camera.T_world_cam.inverse() * object.T_world_box;
  std::array<Eigen::Vector3d, 8> corners;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d sign((i & 1) ? 1.0 : -1.0, (i & 2) ? 1.0 : -1.0, (i & 4) ? 1.0 : -1.0);
    corners[i] = T_cam_box * (0.5 * object.size_m.cwiseProduct(sign));
  }

  // Project the corners in front of the camera and, for edges crossing the near plane, the crossing
  double u_min = std::numeric_limits<double>::infinity();
  double v_min = u_min;
  double u_max = -u_min;
  double v_max = -u_min;
  const auto add = [&](const Eigen::Vector3d& p_cam) {
    const Eigen::Vector2d uv = tracking_camera.project(p_cam);
    u_min = std::min(u_min, uv.x());
    u_max = std::max(u_max, uv.x());
    v_min = std::min(v_min, uv.y());
    v_max = std::max(v_max, uv.y());
  };
  for (int i = 0; i < 8; ++i) {
    if (corners[i].z() >= kNearM) add(corners[i]);
    for (int axis = 0; axis < 3; ++axis) {
      const int j = i | (1 << axis);
      if (j == i) continue;
      const Eigen::Vector3d& a = corners[i];
      const Eigen::Vector3d& b = corners[j];
      if ((a.z() < kNearM) == (b.z() < kNearM)) continue;
      const double t = (kNearM - a.z()) / (b.z() - a.z());
      add(a + t * (b - a));
    }
  }
  if (!(u_min <= u_max)) return {};

  // Pixel-centre coordinates to pixel edges, clipped to the image
  const double x0 = std::clamp(u_min + 0.5, 0.0, static_cast<double>(tracking_camera.K.width));
  const double x1 = std::clamp(u_max + 0.5, 0.0, static_cast<double>(tracking_camera.K.width));
  const double y0 = std::clamp(v_min + 0.5, 0.0, static_cast<double>(tracking_camera.K.height));
  const double y1 = std::clamp(v_max + 0.5, 0.0, static_cast<double>(tracking_camera.K.height));
  if (x1 <= x0 || y1 <= y0) return {};
  return {x0, y0, x1 - x0, y1 - y0};
}

std::optional<std::size_t> match_detection(const std::vector<DetectedObject>& detected, const Eigen::Vector3d& size_m,
                                           const Eigen::Vector3d& near_world, double size_tolerance, double size_floor_m) {
  const auto sorted = [](Eigen::Vector3d v) {
    std::sort(v.data(), v.data() + 3);
    return v;
  };
  const Eigen::Vector3d target = sorted(size_m);
  std::optional<std::size_t> best;
  double best_distance = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < detected.size(); ++i) {
    const Eigen::Vector3d size = sorted(detected[i].size_m);
    bool same = true;
    for (int k = 0; k < 3; ++k) same = same && std::abs(size[k] - target[k]) <= std::max(size_tolerance * target[k], size_floor_m);
    const double distance = (detected[i].T_world_box.translation() - near_world).norm();
    if (same && distance < best_distance) {
      best = i;
      best_distance = distance;
    }
  }
  return best;
}

}  // namespace thorgrasp::perception
