#include "perception/detection.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <functional>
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

/// A point above the table: world position, footprint on the table, height, depth along the
/// camera's optical axis and its pixel's colour in the hue plane (see hue_plane).
struct TablePoint {
  Eigen::Vector3d p_world;
  Eigen::Vector2d xy_m;
  double height_m = 0.0;
  float depth_m = 0.0f;
  Eigen::Vector2f colour_ab = Eigen::Vector2f::Zero();
};

/// Colour in the hue plane (8-bit units): a = R - (G + B) / 2, b = sqrt(3) / 2 (G - B). Its angle
/// is the hue and its length the chroma; scaling the colour (matte shading) keeps the angle, adding
/// white (a highlight) keeps the vector, so one object's faces share a hue however they are lit.
Eigen::Vector2f hue_plane(const cv::Vec3b& bgr) {
  const float b = bgr[0], g = bgr[1], r = bgr[2];
  return {r - 0.5f * (g + b), 0.8660254f * (g - b)};
}

/// The points of every `stride`-th pixel more than config.min_height_m above the table, but for
/// the `excluded` ones; colours from the frame's rgb where it matches the depth image.
std::vector<TablePoint> points_above(const RgbdFrame& frame, const TablePlane& plane, const TableFrame& table,
                                     const DetectionConfig& config,
                                     const std::function<bool(const Eigen::Vector3d&)>& excluded) {
  std::vector<TablePoint> above;
  const cv::Mat& depth = frame.depth_m;
  if (depth.empty() || depth.type() != CV_32FC1) return above;
  const bool coloured = frame.rgb.type() == CV_8UC3 && frame.rgb.size() == depth.size();
  const int step = std::max(1, config.pixel_stride);
  for (int r = 0; r < depth.rows; r += step) {
    const float* row = depth.ptr<float>(r);
    for (int c = 0; c < depth.cols; c += step) {
      if (!valid_depth(row[c])) continue;
      const Eigen::Vector3d p = frame.camera.back_project_world(c, r, row[c]);
      const double height_m = plane.height_m(p);
      if (height_m <= config.min_height_m || (excluded && excluded(p))) continue;
      TablePoint point{p, table.footprint(p), height_m, row[c], Eigen::Vector2f::Zero()};
      if (coloured) point.colour_ab = hue_plane(frame.rgb.at<cv::Vec3b>(r, c));
      above.push_back(point);
    }
  }
  return above;
}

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

/// One cell of a cluster's footprint height map.
struct HeightCell {
  float top_m = 0.0f;                                 ///< height of the cell's highest point
  Eigen::Vector2f hue = Eigen::Vector2f::Zero();      ///< unit hue of its top-most points; zero: none
  int region = -1;                                    ///< region of the growing, then its root
  int next = -1;                                      ///< next cell of the same region (a linked list)
  bool occupied = false;
};

/// A region of the height map while it is grown and folded.
struct Region {
  int parent = -1;      ///< -1 for a root, else the region it was folded into
  int head = -1;        ///< first and last cell of its list
  int tail = -1;
  int cells = 0;
  int interior = 0;     ///< cells whose 8 neighbours all lie in the region
  Eigen::Vector2f hue_sum = Eigen::Vector2f::Zero();  ///< sum of its cells' unit hues
  bool object = false;  ///< enough interior area to be an object of its own
};

/// Reused buffers of split_cluster (sized for the largest cluster so far).
struct SplitWorkspace {
  std::vector<HeightCell> cells;
  std::vector<int> point_cell;  ///< cell of each point of the cluster
  std::vector<int> queue;
  std::vector<Region> regions;
  std::vector<int> border;      ///< cell pairs shared with each region, while one region folds
};

/// The sample spacing at which a cell keeps at least one point: cells are this many spacings wide.
constexpr double kCellPerSampleSpacing = 1.2;

/// Unit hue of a hue-plane colour, zero when its chroma is below `min_chroma` (grey or dark).
Eigen::Vector2f unit_hue(const Eigen::Vector2f& ab, float min_chroma) {
  const float chroma = ab.norm();
  return chroma >= min_chroma && chroma > 0.0f ? Eigen::Vector2f(ab / chroma) : Eigen::Vector2f::Zero();
}

/// Whether a unit hue (zero: none) and a region's summed hue agree within cos_step.
bool hue_alike(const Eigen::Vector2f& hue, const Eigen::Vector2f& region_sum, float cos_step) {
  const float norm = region_sum.norm();
  if (hue.isZero() || norm < 1e-6f) return true;
  return hue.dot(region_sum) >= cos_step * norm;
}

/// The objects of one footprint cluster, split on the height map of its footprint (see the header):
/// region growing over 8-neighbour cells joined by small height steps and a like hue, folding of
/// the regions with too little interior area into their neighbours, and the points of border cells
/// given to the adjacent region they resemble most. One part, `cluster` as it is, when the cluster
/// holds at most one object.
std::vector<std::vector<int>> split_cluster(const std::vector<TablePoint>& points, const std::vector<int>& cluster,
                                            double sample_spacing_per_depth, const DetectionConfig& config,
                                            SplitWorkspace& ws) {
  // Cell size: the setting, widened where the samples are sparser than it
  float max_depth_m = 0.0f;
  Eigen::Vector2d lo = points[cluster[0]].xy_m, hi = lo;
  for (const int i : cluster) {
    max_depth_m = std::max(max_depth_m, points[i].depth_m);
    lo = lo.cwiseMin(points[i].xy_m);
    hi = hi.cwiseMax(points[i].xy_m);
  }
  const double cell_m =
      std::max(config.split_cell_m, kCellPerSampleSpacing * sample_spacing_per_depth * static_cast<double>(max_depth_m));
  const int nx = static_cast<int>((hi.x() - lo.x()) / cell_m) + 1;
  const int ny = static_cast<int>((hi.y() - lo.y()) / cell_m) + 1;
  ws.cells.assign(static_cast<std::size_t>(nx) * ny, HeightCell{});
  auto& cells = ws.cells;

  // Top of each cell: its highest point
  ws.point_cell.resize(cluster.size());
  for (std::size_t k = 0; k < cluster.size(); ++k) {
    const TablePoint& p = points[cluster[k]];
    const int ix = std::min(nx - 1, static_cast<int>((p.xy_m.x() - lo.x()) / cell_m));
    const int iy = std::min(ny - 1, static_cast<int>((p.xy_m.y() - lo.y()) / cell_m));
    const int c = iy * nx + ix;
    ws.point_cell[k] = c;
    const auto h = static_cast<float>(p.height_m);
    if (!cells[c].occupied || h > cells[c].top_m) cells[c].top_m = h;
    cells[c].occupied = true;
  }

  // Hue of each cell: the mean colour of its top-most points (within a third of the height step
  // of its top, so that a side face's colour under a rim does not mix in), when chromatic enough
  const auto band_m = static_cast<float>(config.split_height_step_m / 3.0);
  const auto min_chroma = static_cast<float>(config.split_min_chroma);
  std::vector<int>& top_points = ws.queue;  // borrowed until the growing: top-most points per cell
  top_points.assign(cells.size(), 0);
  for (std::size_t k = 0; k < cluster.size(); ++k) {
    const TablePoint& p = points[cluster[k]];
    HeightCell& cell = cells[ws.point_cell[k]];
    if (static_cast<float>(p.height_m) < cell.top_m - band_m) continue;
    cell.hue += p.colour_ab;
    ++top_points[ws.point_cell[k]];
  }
  for (std::size_t c = 0; c < cells.size(); ++c) {
    if (!cells[c].occupied) continue;
    cells[c].hue = unit_hue(cells[c].hue / static_cast<float>(top_points[c]), min_chroma);
  }

  // Region growing: 8-neighbours join when their tops differ less than the step and their hue
  // agrees with the region's (compared with the region, not the neighbour, so that a chain of
  // cells mixing two colours cannot carry one object's region into the other)
  const auto step_m = static_cast<float>(config.split_height_step_m);
  const auto cos_step = static_cast<float>(std::cos(config.split_hue_step_rad));
  auto& regions = ws.regions;
  regions.clear();
  const auto neighbour = [&](int c, int dx, int dy) {
    const int x = c % nx + dx, y = c / nx + dy;
    return x < 0 || y < 0 || x >= nx || y >= ny || !cells[y * nx + x].occupied ? -1 : y * nx + x;
  };
  for (int seed = 0; seed < static_cast<int>(cells.size()); ++seed) {
    if (!cells[seed].occupied || cells[seed].region >= 0) continue;
    const int id = static_cast<int>(regions.size());
    Region& region = regions.emplace_back();
    ws.queue.assign(1, seed);
    cells[seed].region = id;
    for (std::size_t head = 0; head < ws.queue.size(); ++head) {
      const int c = ws.queue[head];
      region.hue_sum += cells[c].hue;
      ++region.cells;
      cells[c].next = region.head;  // prepend to the region's list
      if (region.head < 0) region.tail = c;
      region.head = c;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int n = neighbour(c, dx, dy);
          if (n < 0 || cells[n].region >= 0) continue;
          if (std::abs(cells[n].top_m - cells[c].top_m) >= step_m) continue;
          if (!hue_alike(cells[n].hue, region.hue_sum, cos_step)) continue;
          cells[n].region = id;
          ws.queue.push_back(n);
        }
      }
    }
  }
  if (regions.size() < 2) return {cluster};

  // Root of a region after folding (regions fold into roots only; folds are few)
  const auto root = [&](int r) {
    while (regions[r].parent >= 0) r = regions[r].parent;
    return r;
  };
  // Interior area: cells whose 8 neighbours all lie in the same root region
  const auto count_interior = [&](int r) {
    int interior = 0;
    for (int c = regions[r].head; c >= 0; c = cells[c].next) {
      bool inside = true;
      for (int dy = -1; dy <= 1 && inside; ++dy) {
        for (int dx = -1; dx <= 1 && inside; ++dx) {
          const int n = neighbour(c, dx, dy);
          inside = n >= 0 && root(cells[n].region) == r;
        }
      }
      interior += inside;
    }
    return interior;
  };
  const double cell_area_m2 = cell_m * cell_m;
  int objects = 0;
  for (int r = 0; r < static_cast<int>(regions.size()); ++r) {
    regions[r].interior = count_interior(r);
    regions[r].object = regions[r].interior * cell_area_m2 >= config.split_min_region_area_m2;
    objects += regions[r].object;
  }
  if (objects < 2) return {cluster};

  // Fold the smallest region that is no object into the root it shares the longest border with
  // (or, isolated, the root of the nearest cell), until only objects remain
  ws.border.assign(regions.size(), 0);
  for (int roots = static_cast<int>(regions.size()); roots > 1;) {
    int small = -1;
    for (int r = 0; r < static_cast<int>(regions.size()); ++r) {
      if (regions[r].parent < 0 && !regions[r].object && (small < 0 || regions[r].cells < regions[small].cells)) small = r;
    }
    if (small < 0) break;
    int into = -1;
    for (int c = regions[small].head; c >= 0; c = cells[c].next) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int n = neighbour(c, dx, dy);
          if (n < 0) continue;
          const int q = root(cells[n].region);
          if (q == small) continue;
          ++ws.border[q];
          if (into < 0 || ws.border[q] > ws.border[into]) into = q;
        }
      }
    }
    std::fill(ws.border.begin(), ws.border.end(), 0);
    if (into < 0) {
      long best_sq = std::numeric_limits<long>::max();
      for (int c = regions[small].head; c >= 0; c = cells[c].next) {
        for (int n = 0; n < static_cast<int>(cells.size()); ++n) {
          if (!cells[n].occupied || root(cells[n].region) == small) continue;
          const long dx = n % nx - c % nx, dy = n / nx - c / nx;
          if (dx * dx + dy * dy < best_sq) {
            best_sq = dx * dx + dy * dy;
            into = root(cells[n].region);
          }
        }
      }
    }
    Region& target = regions[into];
    Region& folded = regions[small];
    folded.parent = into;
    cells[target.tail].next = folded.head;  // splice the lists
    target.tail = folded.tail;
    target.cells += folded.cells;
    target.hue_sum += folded.hue_sum;
    --roots;
    // Two fragments together may make an object
    if (!target.object) {
      target.interior = count_interior(into);
      target.object = target.interior * cell_area_m2 >= config.split_min_region_area_m2;
    }
  }

  // One part per remaining root, numbered in the order of the cluster's points
  for (HeightCell& cell : cells) {
    if (cell.occupied) cell.region = root(cell.region);
  }
  std::vector<int>& part_of_root = ws.border;  // reused: -1 until the root is met
  std::fill(part_of_root.begin(), part_of_root.end(), -1);
  std::vector<std::vector<int>> parts;
  for (std::size_t k = 0; k < cluster.size(); ++k) {
    const TablePoint& p = points[cluster[k]];
    const int c = ws.point_cell[k];
    int region = cells[c].region;

    // A point of a border cell goes to the adjacent cell whose top is nearest its height, among
    // those of a region of its hue when that is known
    bool border = false;
    for (int dy = -1; dy <= 1 && !border; ++dy) {
      for (int dx = -1; dx <= 1 && !border; ++dx) {
        const int n = neighbour(c, dx, dy);
        border = n >= 0 && cells[n].region != region;
      }
    }
    if (border) {
      const Eigen::Vector2f hue = unit_hue(p.colour_ab, min_chroma);
      float best_cost = std::numeric_limits<float>::infinity();
      bool best_alike = false;
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dx = -1; dx <= 1; ++dx) {
          const int n = neighbour(c, dx, dy);
          if (n < 0) continue;
          const bool alike = hue_alike(hue, regions[cells[n].region].hue_sum, cos_step);
          const float cost = std::abs(cells[n].top_m - static_cast<float>(p.height_m));
          if ((alike && !best_alike) || (alike == best_alike && cost < best_cost)) {
            best_cost = cost;
            best_alike = alike;
            region = cells[n].region;
          }
        }
      }
    }
    if (part_of_root[region] < 0) {
      part_of_root[region] = static_cast<int>(parts.size());
      parts.emplace_back();
    }
    parts[part_of_root[region]].push_back(cluster[k]);
  }
  return parts;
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
  return detect_objects(top_down, config, {});
}

std::vector<DetectedObject> detect_objects(const RgbdFrame& top_down, const DetectionConfig& config,
                                           const std::function<bool(const Eigen::Vector3d& p_world)>& excluded) {
  // Table plane first: everything on or below it is background
  const auto plane = estimate_table_plane(top_down, config);
  if (!plane) return {};

  // Points above the table by more than the minimum height, in table coordinates, but the excluded
  const TableFrame table(*plane);
  const std::vector<TablePoint> above = points_above(top_down, *plane, table, config, excluded);

  // Cluster the footprints, split each into the objects that touch within it, and fit one box per
  // large enough part
  const double spacing_per_depth = std::max(1, config.pixel_stride) / top_down.camera.K.fx;
  SplitWorkspace workspace;
  std::vector<DetectedObject> objects;
  for (const auto& cluster : footprint_clusters(above, config.cluster_distance_m)) {
    if (static_cast<int>(cluster.size()) < config.min_cluster_points) continue;
    const auto parts = config.split_touching ? split_cluster(above, cluster, spacing_per_depth, config, workspace)
                                             : std::vector<std::vector<int>>{cluster};
    for (const auto& part : parts) {
      if (static_cast<int>(part.size()) < config.min_cluster_points) continue;
      if (auto box = fit_box(above, part, table, config)) objects.push_back(std::move(*box));
    }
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

std::vector<std::size_t> match_detections(const std::vector<DetectedObject>& detected, const Eigen::Vector3d& size_m,
                                          const Eigen::Vector3d& near_world, double size_tolerance, double size_floor_m) {
  const auto sorted = [](Eigen::Vector3d v) {
    std::sort(v.data(), v.data() + 3);
    return v;
  };
  const Eigen::Vector3d target = sorted(size_m);
  std::vector<std::pair<double, std::size_t>> matches;  // (distance, index)
  for (std::size_t i = 0; i < detected.size(); ++i) {
    const Eigen::Vector3d size = sorted(detected[i].size_m);
    bool same = true;
    for (int k = 0; k < 3; ++k) same = same && std::abs(size[k] - target[k]) <= std::max(size_tolerance * target[k], size_floor_m);
    if (same) matches.emplace_back((detected[i].T_world_box.translation() - near_world).norm(), i);
  }
  std::sort(matches.begin(), matches.end());
  std::vector<std::size_t> nearest_first;
  for (const auto& [distance, i] : matches) nearest_first.push_back(i);
  return nearest_first;
}

}  // namespace thorgrasp::perception
