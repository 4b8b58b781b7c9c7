// The project's own Generalized-ICP (Segal, Haehnel, Thrun 2009), built for a fixed template.
//
// Internally the observation is aligned onto the template: every observed point looks up its
// nearest template point in a grid precomputed once per template, so the per-frame work is one pass
// for the observation's covariances and a few Levenberg-Marquardt passes of O(1) lookups. The
// result is inverted at the end. This direction is also the right one under occlusion: an observed
// point always has a partner on the template, whereas template points hidden in the frame have none.
// `pair_both_ways` adds the template points' nearest observed points (a grid of the observation
// per align): less sampling bias, three times the time, and weaker under heavy occlusion.

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>
#include <unordered_map>
#include <vector>

#include "perception/registration.hpp"

namespace thorgrasp::perception {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Squared distance from a point to an axis-aligned box (0 inside)
double min_distance2_to_box(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return (lo - p).cwiseMax(p - hi).cwiseMax(0.0).squaredNorm();
}

// Squared distance from a point to the farthest corner of an axis-aligned box
double max_distance2_to_box(const Eigen::Vector3d& p, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  return (p - lo).cwiseAbs().cwiseMax((p - hi).cwiseAbs()).squaredNorm();
}

// Bounding box of a cloud's finite points (a point at the origin if there are none)
std::pair<Eigen::Vector3d, Eigen::Vector3d> bounds_of(const PointCloud& points) {
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const Eigen::Vector3d& p : points) {
    if (!p.allFinite()) continue;
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  if (!(lo.array() <= hi.array()).all()) return {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
  return {lo, hi};
}

// The index arithmetic of a dense grid of cubic cells covering a box
struct GridFrame {
  Eigen::Vector3d origin_m = Eigen::Vector3d::Zero();
  double cell_m = 1.0;
  double inverse_cell = 1.0;  ///< 1 / cell_m
  Eigen::Vector3i dims = Eigen::Vector3i::Zero();

  // A grid over [lo, hi] with cells of at least `cell_m`, enlarged until at most `max_cells` cells
  static GridFrame covering(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double cell_m, double max_cells) {
    GridFrame frame;
    frame.origin_m = lo;
    const Eigen::Vector3d extent_m = (hi - lo).cwiseMax(0.0);
    for (;; cell_m *= 1.25) {
      const Eigen::Vector3d cells = (extent_m / cell_m).array().floor() + 1.0;
      if (cells.prod() <= max_cells) {
        frame.cell_m = cell_m;
        frame.inverse_cell = 1.0 / cell_m;
        frame.dims = cells.cast<int>();
        return frame;
      }
    }
  }
  int cells() const { return dims.prod(); }
  // Cell coordinates of a point; false when it lies outside the grid (or is not finite)
  bool coords(const Eigen::Vector3d& p, Eigen::Vector3i& c) const {
    const Eigen::Vector3d f = (p - origin_m) * inverse_cell;
    const bool inside = f.x() >= 0.0 && f.y() >= 0.0 && f.z() >= 0.0 && f.x() < dims.x() && f.y() < dims.y() &&
                        f.z() < dims.z();
    if (!inside) return false;
    c = f.cast<int>();  // truncation is floor for f >= 0
    return true;
  }
  int index(const Eigen::Vector3i& c) const { return (c.z() * dims.y() + c.y()) * dims.x() + c.x(); }
  Eigen::Vector3d corner_m(const Eigen::Vector3i& c) const { return origin_m + c.cast<double>() * cell_m; }
};

// Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix: the eigenvalue in closed
// form (Smith 1961), the vector as the longest cross product of two rows of A - lambda I. Zero when
// A is a multiple of the identity (no least direction).
Eigen::Vector3d least_eigenvector(const Eigen::Matrix3d& A) {
  // Eigenvalues q + 2 p cos(phi + 2 pi j / 3), with A = q I + B, p^2 = |B|^2 / 6, cos(3 phi) = det(B) / (2 p^3)
  const double q = A.trace() / 3.0;
  const double b00 = A(0, 0) - q, b11 = A(1, 1) - q, b22 = A(2, 2) - q;
  const double b01 = A(0, 1), b02 = A(0, 2), b12 = A(1, 2);
  const double p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (b01 * b01 + b02 * b02 + b12 * b12)) / 6.0;
  const double p = std::sqrt(p2);
  if (!(p > 1e-12 * std::abs(q)) || !std::isfinite(p)) return Eigen::Vector3d::Zero();
  const double det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02);
  const double phi = std::acos(std::clamp(det / (2.0 * p2 * p), -1.0, 1.0)) / 3.0;
  const double lambda_min = q + 2.0 * p * std::cos(phi + 2.0 * std::numbers::pi / 3.0);

  // Null vector of A - lambda_min I; if its rank is 1, any direction normal to its rows
  const Eigen::Matrix3d C = A - lambda_min * Eigen::Matrix3d::Identity();
  const Eigen::Vector3d r0 = C.row(0), r1 = C.row(1), r2 = C.row(2);
  const Eigen::Vector3d candidates[3] = {r0.cross(r1), r0.cross(r2), r1.cross(r2)};
  int best = 0;
  for (int i = 1; i < 3; ++i) {
    if (candidates[i].squaredNorm() > candidates[best].squaredNorm()) best = i;
  }
  const double scale2 = C.squaredNorm();
  const double best2 = candidates[best].squaredNorm();
  if (best2 > 1e-20 * scale2 * scale2) return candidates[best] / std::sqrt(best2);
  const Eigen::Vector3d longest = r0.squaredNorm() >= r1.squaredNorm() ? (r0.squaredNorm() >= r2.squaredNorm() ? r0 : r2)
                                                                       : (r1.squaredNorm() >= r2.squaredNorm() ? r1 : r2);
  return longest.unitOrthogonal();
}

// One neighbour found by a search: squared distance and index into NeighborGrid's binned points
struct Neighbor {
  double distance2_m2;
  int index;
  bool operator<(const Neighbor& other) const { return distance2_m2 < other.distance2_m2; }
};

// A cloud binned into the cells of a dense grid (a counting sort), for neighbourhood searches
class NeighborGrid {
 public:
  /// Bins the finite points of `points` into cells of edge `cell_m` (enlarged if the grid gets huge).
  void build(const PointCloud& points, double cell_m) {
    const auto [lo, hi] = bounds_of(points);
    frame_ = GridFrame::covering(lo, hi, cell_m, kMaxCells);
    // Count the points per cell, then place them cell by cell
    cell_begin_.assign(frame_.cells() + 1, 0);
    cell_of_point_.resize(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      Eigen::Vector3i c;
      cell_of_point_[i] = frame_.coords(points[i], c) ? frame_.index(c) : -1;
      if (cell_of_point_[i] >= 0) ++cell_begin_[cell_of_point_[i] + 1];
    }
    for (int c = 0; c < frame_.cells(); ++c) cell_begin_[c + 1] += cell_begin_[c];
    binned_.resize(cell_begin_.back());
    input_index_.resize(cell_begin_.back());
    fill_.assign(cell_begin_.begin(), cell_begin_.end() - 1);
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (cell_of_point_[i] < 0) continue;
      const int slot = fill_[cell_of_point_[i]]++;
      binned_[slot] = points[i];
      input_index_[slot] = static_cast<int>(i);
    }
  }

  /// The min(k, all) points nearest to `query` (itself included if it is one of the points), exactly:
  /// rings of cells around the query's cell are searched until the k-th lies within the covered ball.
  void nearest(const Eigen::Vector3d& query, int k, std::vector<Neighbor>& found) const {
    found.clear();
    Eigen::Vector3i centre;
    if (!frame_.coords(query, centre)) return;
    const Eigen::Vector3d in_cell_m = query - frame_.corner_m(centre);
    const double face_m = std::min(in_cell_m.minCoeff(), frame_.cell_m - in_cell_m.maxCoeff());
    for (int ring = 0;; ++ring) {
      // Collect the points of the cells at Chebyshev distance `ring` (a shell of the cube)
      visit_shell(centre, ring, [&](int first, int last) {
        for (int i = first; i < last; ++i) found.push_back({(binned_[i] - query).squaredNorm(), i});
      });
      const Eigen::Vector3i from = (centre.array() - ring).max(0);
      const Eigen::Vector3i to = (centre.array() + ring).min(frame_.dims.array() - 1);
      // Keep the k nearest; stop once the k-th lies inside the ball the rings have covered
      if (static_cast<int>(found.size()) >= k) {
        std::nth_element(found.begin(), found.begin() + (k - 1), found.end());
        found.resize(k);
        const double covered_m = face_m + ring * frame_.cell_m;
        if (found.back().distance2_m2 <= covered_m * covered_m) return;
      }
      if ((from.array() == 0).all() && (to.array() == frame_.dims.array() - 1).all()) return;
    }
  }

  /// Calls visit(input index, count, covariance) for every binned point with the number and the
  /// covariance of the points within `radius_m` of it (itself included). Requires radius_m <= the
  /// cell edge, so that the 27 cells around a point's cell hold its neighbourhood: they are gathered
  /// once per cell, and the moments are summed four points at a time in float, about the point.
  template <typename Visit>
  void for_each_radius_covariance(double radius_m, Visit&& visit) {
    using Lane = Eigen::Array4f;
    const float radius2 = static_cast<float>(radius_m * radius_m);
    for (int z = 0; z < frame_.dims.z(); ++z) {
      for (int y = 0; y < frame_.dims.y(); ++y) {
        for (int x = 0; x < frame_.dims.x(); ++x) {
          const int cell = frame_.index({x, y, z});
          if (cell_begin_[cell] == cell_begin_[cell + 1]) continue;
          const Eigen::Vector3i centre(x, y, z);
          const Eigen::Vector3d corner = frame_.corner_m(centre);
          gather_block(centre, corner);
          for (int i = cell_begin_[cell]; i < cell_begin_[cell + 1]; ++i) {
            // Zeroth, first and second moments of the offsets d = p - q of the points within the radius
            const Eigen::Vector3f q = (binned_[i] - corner).cast<float>();
            Lane n = Lane::Zero(), sx = n, sy = n, sz = n, sxx = n, sxy = n, sxz = n, syy = n, syz = n, szz = n;
            for (std::size_t j = 0; j < block_x_.size(); j += 4) {
              const Lane dx = Eigen::Map<const Lane>(&block_x_[j]) - q.x();
              const Lane dy = Eigen::Map<const Lane>(&block_y_[j]) - q.y();
              const Lane dz = Eigen::Map<const Lane>(&block_z_[j]) - q.z();
              const Lane w = (dx * dx + dy * dy + dz * dz <= radius2).select(Lane::Ones(), Lane::Zero());
              const Lane wx = w * dx, wy = w * dy, wz = w * dz;
              n += w;
              sx += wx;
              sy += wy;
              sz += wz;
              sxx += wx * dx;
              sxy += wx * dy;
              sxz += wx * dz;
              syy += wy * dy;
              syz += wy * dz;
              szz += wz * dz;
            }
            // Covariance = E[d d^T] - E[d] E[d]^T
            const double count = n.sum();
            const Eigen::Vector3d mean = Eigen::Vector3d(sx.sum(), sy.sum(), sz.sum()) / count;
            Eigen::Matrix3d covariance;
            covariance << sxx.sum(), sxy.sum(), sxz.sum(), sxy.sum(), syy.sum(), syz.sum(), sxz.sum(), syz.sum(), szz.sum();
            covariance = covariance / count - mean * mean.transpose();
            visit(input_index_[i], static_cast<int>(count), covariance);
          }
        }
      }
    }
  }

  /// The binned index of the point nearest to `query` within `radius_m` (of equally near ones the
  /// first found), or -1: rings of cells around the query's cell (which may lie off the grid) until
  /// the nearest so far lies within the ball they cover, or that ball holds the radius.
  int nearest_within(const Eigen::Vector3d& query, double radius_m) const {
    const Eigen::Vector3d f = (query - frame_.origin_m) * frame_.inverse_cell;
    const double reach = radius_m * frame_.inverse_cell + 1.0;  // in cells
    if (!f.allFinite() || (f.array() < -reach).any() || (f.array() >= frame_.dims.cast<double>().array() + reach).any()) return -1;
    const Eigen::Vector3i centre = f.array().floor().cast<int>();
    const Eigen::Vector3d in_cell = f - centre.cast<double>();
    const double face_m = frame_.cell_m * std::min(in_cell.minCoeff(), 1.0 - in_cell.maxCoeff());
    int best = -1;
    double best2 = radius_m * radius_m;
    for (int ring = 0;; ++ring) {
      visit_shell(centre, ring, [&](int first, int last) {
        for (int i = first; i < last; ++i) {
          const double d2 = (binned_[i] - query).squaredNorm();
          if (d2 < best2 || (d2 == best2 && best < 0)) {
            best2 = d2;
            best = i;
          }
        }
      });
      const double covered_m = face_m + ring * frame_.cell_m;
      if ((best >= 0 && best2 <= covered_m * covered_m) || covered_m >= radius_m) return best;
    }
  }

  const Eigen::Vector3d& binned_point(int i) const { return binned_[i]; }
  int input_index(int binned) const { return input_index_[binned]; }

 private:
  static constexpr double kMaxCells = 1 << 20;  ///< bound on the grid's cells (memory and clearing time)

  // Fills the block buffers with the points of the 3 x 3 x 3 cells around `centre`, relative to
  // `corner`, padded to a multiple of 4 with points far away
  void gather_block(const Eigen::Vector3i& centre, const Eigen::Vector3d& corner) {
    block_x_.clear();
    block_y_.clear();
    block_z_.clear();
    const Eigen::Vector3i from = (centre.array() - 1).max(0);
    const Eigen::Vector3i to = (centre.array() + 1).min(frame_.dims.array() - 1);
    for (int z = from.z(); z <= to.z(); ++z) {
      for (int y = from.y(); y <= to.y(); ++y) {
        // A row of cells is contiguous in the binned order
        const int first = cell_begin_[frame_.index({from.x(), y, z})];
        const int last = cell_begin_[frame_.index({to.x(), y, z}) + 1];
        for (int i = first; i < last; ++i) {
          const Eigen::Vector3d p = binned_[i] - corner;
          block_x_.push_back(static_cast<float>(p.x()));
          block_y_.push_back(static_cast<float>(p.y()));
          block_z_.push_back(static_cast<float>(p.z()));
        }
      }
    }
    while (block_x_.size() % 4 != 0) {
      block_x_.push_back(std::numeric_limits<float>::max());
      block_y_.push_back(0.0f);
      block_z_.push_back(0.0f);
    }
  }

  // Calls visit(first, last) with the binned range of each run of cells at Chebyshev distance
  // `ring` from cell `centre` (which may lie off the grid) that lies on the grid: the shell of the
  // cube, row by row (a row of cells is contiguous in the binned order), in z, y, x order
  template <typename Visit>
  void visit_shell(const Eigen::Vector3i& centre, int ring, Visit&& visit) const {
    const auto row = [&](int x0, int x1, int y, int z) {
      x0 = std::max(x0, 0);
      x1 = std::min(x1, frame_.dims.x() - 1);
      if (x0 > x1 || y < 0 || z < 0 || y >= frame_.dims.y() || z >= frame_.dims.z()) return;
      visit(cell_begin_[frame_.index({x0, y, z})], cell_begin_[frame_.index({x1, y, z}) + 1]);
    };
    for (int z = centre.z() - ring; z <= centre.z() + ring; ++z) {
      for (int y = centre.y() - ring; y <= centre.y() + ring; ++y) {
        if (std::abs(z - centre.z()) == ring || std::abs(y - centre.y()) == ring) {
          row(centre.x() - ring, centre.x() + ring, y, z);
        } else {
          row(centre.x() - ring, centre.x() - ring, y, z);
          row(centre.x() + ring, centre.x() + ring, y, z);
        }
      }
    }
  }

  GridFrame frame_;
  std::vector<int> cell_begin_;
  std::vector<Eigen::Vector3d> binned_;
  std::vector<int> input_index_;  ///< input index of each binned point
  // Scratch kept between calls to avoid reallocation
  std::vector<int> cell_of_point_, fill_;
  std::vector<float> block_x_, block_y_, block_z_;
};

// The normal of GICP's plane-like covariance (the direction of least spread of a neighbourhood), or
// zero, standing for an isotropic covariance, when fewer than 3 points define no plane
Eigen::Vector3d plane_normal(int count, const Eigen::Matrix3d& covariance) {
  return count >= 3 ? least_eigenvector(covariance) : Eigen::Vector3d::Zero();
}

// The exact nearest template point within a maximum distance, in O(1): a dense grid over the
// template's box grown by that distance, whose every cell lists the template points that can be the
// nearest one for some query inside the cell. Point p is listed for cell B when
//   dist(p, B) <= min(max_distance, min over q of maxdist(q, B)):
// a query x in B has its nearest point within maxdist(q, B) of itself for any q. The lists are
// made coarse to fine: a block of cells is halved along every axis longer than one cell, and a
// child block's list is a subset of its parent's. A cell's list is made when a query first falls
// into it (its blocks' lists kept for the cells beside it): an episode's queries fall into a few
// per cent of the cells, those near the object's surface. Not to be queried from two threads at
// once (the first query of a cell writes its list).
class NearestLookup {
 public:
  void build(const PointCloud& points, double cell_m, double max_distance_m) {
    points_ = points;
    max_distance2_m2_ = max_distance_m * max_distance_m;
    const auto [lo, hi] = bounds_of(points_);
    frame_ = GridFrame::covering(lo.array() - max_distance_m, hi.array() + max_distance_m, cell_m, kMaxCells);
    cell_first_.assign(frame_.cells(), kNotMade);
    cell_count_.assign(frame_.cells(), 0);
    cell_candidates_.clear();
    blocks_.clear();
    all_.resize(points_.size());
    for (std::size_t i = 0; i < points_.size(); ++i) all_[i] = static_cast<int>(i);
  }

  /// Index of the point nearest to `query` if it lies within the maximum distance, else -1.
  int nearest(const Eigen::Vector3d& query, double& distance2_m2) const {
    Eigen::Vector3i c;
    if (!frame_.coords(query, c)) return -1;
    const int cell = frame_.index(c);
    if (cell_first_[cell] == kNotMade) make_cell(c, cell);
    int best = -1;
    double best2 = max_distance2_m2_;
    const int* candidate = cell_candidates_.data() + cell_first_[cell];
    for (const int* end = candidate + cell_count_[cell]; candidate != end; ++candidate) {
      const double d2 = (points_[*candidate] - query).squaredNorm();
      if (d2 <= best2) {
        best2 = d2;
        best = *candidate;
      }
    }
    distance2_m2 = best2;
    return best;
  }

  const PointCloud& points() const { return points_; }

 private:
  static constexpr double kMaxCells = 1 << 22;       ///< bound on the grid's cells (16 MB of offsets)
  static constexpr std::size_t kCompetitors = 8;  ///< points a candidate is tested against per cell
  static constexpr int kNotMade = -1;

  // The list of cell c: down from the whole grid through the blocks that hold it, each block's list
  // made from its parent's (and kept) unless it was made before
  void make_cell(const Eigen::Vector3i& c, int cell) const {
    Eigen::Vector3i from = Eigen::Vector3i::Zero(), to = frame_.dims;
    const std::vector<int>* parent = &all_;
    for (std::uint64_t level = 0;; ++level) {
      const Eigen::Vector3i size = to - from;
      if (size.maxCoeff() == 1) {
        const std::vector<int> list = block_list(from, to, *parent);
        cell_first_[cell] = static_cast<int>(cell_candidates_.size());
        cell_count_[cell] = static_cast<int>(list.size());
        cell_candidates_.insert(cell_candidates_.end(), list.begin(), list.end());
        return;
      }
      const std::uint64_t key = level * static_cast<std::uint64_t>(frame_.cells()) + static_cast<std::uint64_t>(frame_.index(from));
      auto found = blocks_.find(key);
      if (found == blocks_.end()) found = blocks_.emplace(key, block_list(from, to, *parent)).first;
      parent = &found->second;
      // The half along each axis longer than one cell that holds c
      const Eigen::Vector3i mid = from + size / 2;
      for (int axis = 0; axis < 3; ++axis) {
        if (size[axis] <= 1) continue;
        if (c[axis] < mid[axis]) {
          to[axis] = mid[axis];
        } else {
          from[axis] = mid[axis];
        }
      }
    }
  }

  // The candidates of the block of cells [from, to) among its parent's
  std::vector<int> block_list(const Eigen::Vector3i& from, const Eigen::Vector3i& to, const std::vector<int>& parent) const {
    const Eigen::Vector3d lo = frame_.corner_m(from);
    const Eigen::Vector3d hi = frame_.corner_m(to);
    // Bound the distance from any query in the block to its nearest point; keep the points within it
    double bound2 = max_distance2_m2_;
    for (const int i : parent) bound2 = std::min(bound2, max_distance2_to_box(points_[i], lo, hi));
    std::vector<int>& within = within_;
    within.clear();
    for (const int i : parent) {
      if (min_distance2_to_box(points_[i], lo, hi) <= bound2) within.push_back(i);
    }
    std::vector<int> list;
    if (within.empty()) return list;

    // Of those, keep the points that can beat the ones nearest to the block's centre somewhere in it
    const Eigen::Vector3d centre = 0.5 * (lo + hi);
    competitors_.assign(within.begin(), within.end());
    if (competitors_.size() > kCompetitors) {
      const auto nearer = [&](int a, int b) { return (points_[a] - centre).squaredNorm() < (points_[b] - centre).squaredNorm(); };
      std::nth_element(competitors_.begin(), competitors_.begin() + kCompetitors, competitors_.end(), nearer);
      competitors_.resize(kCompetitors);
    }
    for (const int i : within) {
      if (may_be_nearest_in_box(i, competitors_, lo, hi)) list.push_back(i);
    }
    return list;
  }

  // Whether point i can be nearer than each competitor q somewhere in the box: the box must reach
  // each half-space |x - p_i| <= |x - q|, i.e. 2 x.(q - p_i) <= |q|^2 - |p_i|^2 at the corner that
  // minimises x.(q - p_i). Necessary for being the nearest somewhere in the box, so no true candidate
  // is dropped; a few extra may stay.
  bool may_be_nearest_in_box(int i, const std::vector<int>& competitors, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) const {
    const Eigen::Vector3d& p = points_[i];
    for (const int j : competitors) {
      const Eigen::Vector3d q_minus_p = points_[j] - p;
      if (j == i || q_minus_p.squaredNorm() == 0.0) continue;
      const Eigen::Vector3d corner = (q_minus_p.array() > 0.0).select(lo, hi);
      if (2.0 * corner.dot(q_minus_p) > points_[j].squaredNorm() - p.squaredNorm()) return false;
    }
    return true;
  }

  PointCloud points_;
  double max_distance2_m2_ = 0.0;
  GridFrame frame_;
  std::vector<int> all_;  ///< every point: the whole grid's parent list
  // Made as queries come: each cell's list as a span of cell_candidates_, the blocks' lists
  mutable std::vector<int> cell_first_, cell_count_;
  mutable std::vector<int> cell_candidates_;
  mutable std::unordered_map<std::uint64_t, std::vector<int>> blocks_;  ///< by (level, first cell)
  mutable std::vector<int> within_, competitors_;                        ///< scratch
};

// exp of a twist (rotation w, translation v) on SE(3)
Pose se3_exp(const Vector6d& twist) {
  const Eigen::Vector3d w = twist.head<3>();
  const Eigen::Vector3d v = twist.tail<3>();
  Eigen::Matrix3d W;
  W << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
  // Rodrigues' coefficients, by their series near zero angle
  const double theta = w.norm();
  const double theta2 = theta * theta;
  const bool small = theta < 1e-5;
  const double a = small ? 1.0 - theta2 / 6.0 : std::sin(theta) / theta;
  const double b = small ? 0.5 - theta2 / 24.0 : (1.0 - std::cos(theta)) / theta2;
  const double c = small ? 1.0 / 6.0 - theta2 / 120.0 : (1.0 - a) / theta2;
  Pose T = Pose::Identity();
  T.linear() = Eigen::Matrix3d::Identity() + a * W + b * W * W;
  T.translation() = (Eigen::Matrix3d::Identity() + b * W + c * W * W) * v;
  return T;
}

// The fast backend (see the file comment)
class FastGicp final : public Registration {
 public:
  explicit FastGicp(const RegistrationSetting& setting) : setting_(setting) {}

  void set_template(const PointCloud& template_object) override {
    PointCloud points;
    for (const Eigen::Vector3d& p : template_object) {
      if (p.allFinite()) points.push_back(p);
    }
    template_normals_.clear();
    if (points.size() < kMinPoints) return;

    // Exact k nearest neighbours of every template point (a grid of about twice the point spacing)
    const auto [lo, hi] = bounds_of(points);
    const Eigen::Vector3d extent_m = hi - lo;
    const double largest_face_m2 = std::max({extent_m.x() * extent_m.y(), extent_m.y() * extent_m.z(), extent_m.x() * extent_m.z()});
    NeighborGrid grid;
    grid.build(points, std::max(2.0 * std::sqrt(largest_face_m2 / points.size()), 1e-4));
    const int k = std::max(setting_.covariance_neighbors, 3);
    std::vector<double> nearest_m, kth_m;
    std::vector<Neighbor> neighbors;
    template_normals_.reserve(points.size());
    for (const Eigen::Vector3d& p : points) {
      // Normal of the neighbourhood; distances to the nearest other point and to the k-th
      grid.nearest(p, k, neighbors);
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (const Neighbor& n : neighbors) mean += grid.binned_point(n.index);
      mean /= static_cast<double>(neighbors.size());
      Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
      double nearest2 = std::numeric_limits<double>::infinity(), kth2 = 0.0;
      for (const Neighbor& n : neighbors) {
        const Eigen::Vector3d d = grid.binned_point(n.index) - mean;
        covariance.noalias() += d * d.transpose() / static_cast<double>(neighbors.size());
        if (n.distance2_m2 > 0.0) nearest2 = std::min(nearest2, n.distance2_m2);
        kth2 = std::max(kth2, n.distance2_m2);
      }
      template_normals_.push_back(plane_normal(static_cast<int>(neighbors.size()), covariance));
      if (std::isfinite(nearest2)) nearest_m.push_back(std::sqrt(nearest2));
      kth_m.push_back(std::sqrt(kth2));
    }

    // Observed points get the covariance of the points within the template's median k-th neighbour
    // distance: k neighbours where the observation is as dense as the template
    const auto median = [](std::vector<double>& v) {
      if (v.empty()) return 0.0;
      std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
      return v[v.size() / 2];
    };
    observation_radius_m_ = std::max(median(kth_m), 1e-4);

    // The nearest-template-point lookup, with cells of about the point spacing
    const double spacing_m = std::max(median(nearest_m), 1e-4);
    lookup_.build(points, kLookupCellPerSpacing * spacing_m, setting_.max_correspondence_distance_m);
    pairing_cell_m_ = kLookupCellPerSpacing * spacing_m;
  }

  RegistrationResult align(const PointCloud& observed_world, const Pose& guess) override {
    RegistrationResult result;
    result.T_world_template = guess;
    if (template_normals_.empty() || observed_world.size() < kMinPoints) return result;

    // Observation covariances from the points within the radius, found in a grid of that cell size
    observed_grid_.build(observed_world, observation_radius_m_);
    observed_normals_.assign(observed_world.size(), Eigen::Vector3d::Zero());
    observed_grid_.for_each_radius_covariance(observation_radius_m_, [&](int i, int count, const Eigen::Matrix3d& covariance) {
      observed_normals_[i] = plane_normal(count, covariance);
    });
    // With pairs both ways, the template points' nearest observed points, from cells of about the
    // point spacing
    if (setting_.pair_both_ways) observed_pairing_grid_.build(observed_world, pairing_cell_m_);

    // Levenberg-Marquardt on T_template_world with left-multiplied updates exp(delta) * T. Each pass
    // pairs the points at the current pose and linearizes there. A pose whose cost rose is dropped
    // and the step retried from the last accepted pose at ~1/1000 of its length: near the optimum a
    // rise means the pose is at the resolution of its correspondences (steps switch pairs back and
    // forth), and the short retry then meets the update criterion; far from it, the damping falls
    // tenfold with every accepted step.
    Pose T = guess.inverse();
    Pose T_accepted = T;
    System accepted;
    double lambda = kMinDamping;
    for (int iteration = 1; iteration <= setting_.max_iterations; ++iteration) {
      result.iterations = iteration;
      const System current = linearize(observed_world, T);
      if (current.pairs < kMinPoints) return finish(result, observed_world, T_accepted);
      if (current.cost > accepted.cost) {
        lambda = std::max(10.0 * lambda, kRejectDamping);
      } else {
        T_accepted = T;
        accepted = current;
        lambda = std::max(0.1 * lambda, kMinDamping);
      }

      // Marquardt-damped step (the floor keeps unobservable directions, e.g. a cylinder's spin, still)
      Matrix6d A = accepted.H;
      A.diagonal() += lambda * accepted.H.diagonal();
      A.diagonal().array() += kMinDamping * std::max(accepted.H.diagonal().maxCoeff(), 1e-12);
      const Vector6d delta = A.ldlt().solve(-accepted.g);
      if (!delta.allFinite()) return finish(result, observed_world, T_accepted);
      T = se3_exp(delta) * T_accepted;
      if (delta.head<3>().norm() < setting_.rotation_eps_rad && delta.tail<3>().norm() < setting_.translation_eps_m) {
        result.converged = true;
        break;
      }
    }
    return finish(result, observed_world, T);
  }

  std::string name() const override { return "fast_gicp"; }

 private:
  static constexpr std::size_t kMinPoints = 6;           ///< fewer points (or pairs) cannot fix 6 DoF
  static constexpr double kLookupCellPerSpacing = 1.0;   ///< lookup cell edge / template point spacing
  static constexpr double kMinDamping = 1e-9;            ///< Marquardt damping of an accepted step (~Gauss-Newton)
  static constexpr double kRejectDamping = 1000.0;       ///< damping after a rejected step (~1/1000 of it)

  // The Gauss-Newton system of the GICP cost at one pose, with the cost and the number of pairs
  struct System {
    Matrix6d H = Matrix6d::Zero();
    Vector6d g = Vector6d::Zero();
    double cost = std::numeric_limits<double>::infinity();
    std::size_t pairs = 0;
  };

  // The system at T_template_world, from the pairs of each observed point y = T q with its nearest
  // template point p (within the maximum correspondence distance) and, with `pair_both_ways`, of
  // each template point with its nearest observed point (within the observation's covariance
  // radius, so that template points far from everything seen stay unpaired). One way only, the
  // pose keeps that direction's sampling bias, which the other direction's offsets mostly cancel
  // (docs/tracking.md, "Registration backends"). Every pair has residual d = p - y, Jacobian J = [[y]x, -I] for exp(delta) * T, weight
  // W = (C_t + R C_s R^T)^-1, so that H = sum J^T W J = [[Y^T W Y, Y W], [(Y W)^T, W]] with
  // Y = [y]x, and g = sum J^T W d = [(W d) x y; -W d]. With plane-like covariances
  // C = I - b n n^T (b = 1 - eps), C_t + R C_s R^T = 2 I - b (n n^T + m m^T), m = R n_s, whose
  // inverse follows from Woodbury's identity on the span of n and m:
  //   W = I/2 + (b/4) [n m] S^-1 [n m]^T,  S = I - (b/2) [n m]^T [n m]  (2 x 2).
  // A zero normal stands for an isotropic covariance (C = I). `pairs` counts the observed points paired.
  System linearize(const PointCloud& observed_world, const Pose& T) const {
    System system;
    system.cost = 0.0;
    const Eigen::Matrix3d R = T.linear();
    const double b = 1.0 - setting_.plane_epsilon;
    const double k = 0.5 * b;
    const PointCloud& template_points = lookup_.points();
    Eigen::Matrix3d sum_W = Eigen::Matrix3d::Zero(), sum_YW = Eigen::Matrix3d::Zero(), sum_YtWY = Eigen::Matrix3d::Zero();
    // Adds the pair of observed point i (at y = T q_i) and template point j
    const auto add_pair = [&](std::size_t i, const Eigen::Vector3d& y, int j) {
      const Eigen::Vector3d d = template_points[j] - y;
      const Eigen::Vector3d& n = template_normals_[j];
      const Eigen::Vector3d m = R * observed_normals_[i];

      // Closed-form weight W = I/2 + P n^T + Q m^T, with [P Q] = [n m] (b/4) S^-1
      const double nn = n.squaredNorm(), mm = m.squaredNorm(), c = n.dot(m);
      const double s00 = 1.0 - k * nn, s11 = 1.0 - k * mm, s01 = -k * c;
      const double scale = 0.25 * b / (s00 * s11 - s01 * s01);
      const Eigen::Vector3d P = scale * (s11 * n - s01 * m);
      const Eigen::Vector3d Q = scale * (s00 * m - s01 * n);
      Eigen::Matrix3d W = P * n.transpose() + Q * m.transpose();
      W.diagonal().array() += 0.5;

      // Blocks of J^T W J: Y W column by column (y x W_j), Y^T W Y row by row (y x (Y W)_r)
      Eigen::Matrix3d YW, YtWY;
      for (int col = 0; col < 3; ++col) YW.col(col) = y.cross(W.col(col));
      for (int row = 0; row < 3; ++row) YtWY.row(row) = y.cross(YW.row(row).transpose()).transpose();
      sum_W += W;
      sum_YW += YW;
      sum_YtWY += YtWY;
      const Eigen::Vector3d Wd = W * d;
      system.g.head<3>() += Wd.cross(y);
      system.g.tail<3>() -= Wd;
      system.cost += d.dot(Wd);
    };
    for (std::size_t i = 0; i < observed_world.size(); ++i) {
      const Eigen::Vector3d y = T * observed_world[i];
      double distance2_m2 = 0.0;
      const int j = lookup_.nearest(y, distance2_m2);
      if (j < 0) continue;
      ++system.pairs;
      add_pair(i, y, j);
    }
    if (!setting_.pair_both_ways) {
      system.H << sum_YtWY, sum_YW, sum_YW.transpose(), sum_W;
      return system;
    }
    const Pose T_world_template = T.inverse();
    for (std::size_t j = 0; j < template_points.size(); ++j) {
      const int binned = observed_pairing_grid_.nearest_within(T_world_template * template_points[j], observation_radius_m_);
      if (binned < 0) continue;
      const std::size_t i = static_cast<std::size_t>(observed_pairing_grid_.input_index(binned));
      add_pair(i, T * observed_world[i], static_cast<int>(j));
    }
    system.H << sum_YtWY, sum_YW, sum_YW.transpose(), sum_W;
    return system;
  }

  // Fills the result at T_template_world: the pose and the inlier statistics of the observed points
  RegistrationResult& finish(RegistrationResult& result, const PointCloud& observed_world, const Pose& T) const {
    result.T_world_template = T.inverse();
    double sum_distance2_m2 = 0.0;
    for (const Eigen::Vector3d& p : observed_world) {
      double distance2_m2 = 0.0;
      if (lookup_.nearest(T * p, distance2_m2) < 0) continue;
      ++result.num_inliers;
      sum_distance2_m2 += distance2_m2;
    }
    result.inlier_ratio = static_cast<double>(result.num_inliers) / static_cast<double>(observed_world.size());
    result.rmse_m = result.num_inliers > 0 ? std::sqrt(sum_distance2_m2 / result.num_inliers) : 0.0;
    return result;
  }

  RegistrationSetting setting_;
  NearestLookup lookup_;                           ///< the template (object frame) and its lookup grid
  std::vector<Eigen::Vector3d> template_normals_;  ///< per template point; zero = isotropic
  double observation_radius_m_ = 0.01;
  double pairing_cell_m_ = 0.005;  ///< cell edge of observed_pairing_grid_ (the template's point spacing)
  // Per-align scratch, kept to avoid reallocation
  NeighborGrid observed_grid_;          ///< cells of the covariance radius
  NeighborGrid observed_pairing_grid_;  ///< with pairs both ways: cells of about the template's point spacing
  std::vector<Eigen::Vector3d> observed_normals_;
};

}  // namespace

std::unique_ptr<Registration> make_fast_gicp(const RegistrationSetting& setting) {
  return std::make_unique<FastGicp>(setting);
}

}  // namespace thorgrasp::perception
