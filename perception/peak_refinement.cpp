#include "perception/peak_refinement.hpp"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <complex>
#include <numbers>

#include "perception/fft_correlation.hpp"

namespace thorgrasp::perception {

double parabola_offset(double left, double centre, double right) {
  const double curvature = left - 2.0 * centre + right;
  if (curvature >= 0.0) return 0.0;
  return std::clamp(0.5 * (left - right) / curvature, -0.5, 0.5);
}

// Sub-cell peak position of a map at an integer maximum
cv::Point2d refine_peak(const cv::Mat& map, cv::Point peak) {
  cv::Point2d refined(peak.x, peak.y);
  if (peak.x > 0 && peak.x + 1 < map.cols) {
    refined.x += parabola_offset(map.at<float>(peak.y, peak.x - 1), map.at<float>(peak.y, peak.x),
                                 map.at<float>(peak.y, peak.x + 1));
  }
  if (peak.y > 0 && peak.y + 1 < map.rows) {
    refined.y += parabola_offset(map.at<float>(peak.y - 1, peak.x), map.at<float>(peak.y, peak.x),
                                 map.at<float>(peak.y + 1, peak.x));
  }
  return refined;
}

double bilinear(const cv::Mat& map, double x, double y) {
  const int x0 = std::min(static_cast<int>(x), map.cols - 1), y0 = std::min(static_cast<int>(y), map.rows - 1);
  const int x1 = std::min(x0 + 1, map.cols - 1), y1 = std::min(y0 + 1, map.rows - 1);
  const double fx = x - x0, fy = y - y0;
  const double top = (1.0 - fx) * map.at<float>(y0, x0) + fx * map.at<float>(y0, x1);
  const double bottom = (1.0 - fx) * map.at<float>(y1, x0) + fx * map.at<float>(y1, x1);
  return (1.0 - fy) * top + fy * bottom;
}

// Sub-cell NCC peak near the integer `peak`: the correlation's band-limited (trigonometric)
// interpolation, evaluated from its spectrum `cross` on a grid of 1/steps_per_cell cells within
// +-range_cells, divided by the bilinearly interpolated denominator; a parabola refines the best node
cv::Point2d refine_peak_spectral(const cv::Mat& cross, const cv::Mat& window_norm, double template_norm,
                                 cv::Point peak, double range_cells, int steps_per_cell) {
  using ComplexMatrix = Eigen::Matrix<std::complex<float>, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int rows = cross.rows, cols = cross.cols;
  const int half = static_cast<int>(std::ceil(range_cells * steps_per_cell));
  const int nodes = 2 * half + 1;
  const double step = 1.0 / steps_per_cell;

  // Inverse-DFT kernels at the fractional offsets, signed frequencies (minimal-bandwidth interpolant)
  auto kernel = [&](int n, double centre) {
    ComplexMatrix E(nodes, n);
    for (int i = 0; i < nodes; ++i) {
      const double offset = centre + (i - half) * step;
      for (int k = 0; k < n; ++k) {
        const int f = k < (n + 1) / 2 ? k : k - n;
        const double phase = 2.0 * std::numbers::pi * f * offset / n;
        E(i, k) = {static_cast<float>(std::cos(phase)), static_cast<float>(std::sin(phase))};
      }
    }
    return E;
  };
  const Eigen::Map<const ComplexMatrix> X(reinterpret_cast<const std::complex<float>*>(cross.ptr<float>()), rows,
                                          cols);
  const ComplexMatrix R = kernel(rows, peak.y) * X * kernel(cols, peak.x).transpose();

  // NCC on the fine grid (valid placements only); keep the best node
  cv::Mat fine(nodes, nodes, CV_32F, cv::Scalar(-1e30f));
  cv::Point best(half, half);
  float best_value = -1e30f;
  const float scale = 1.0f / static_cast<float>(rows * cols);
  for (int i = 0; i < nodes; ++i) {
    const double y = peak.y + (i - half) * step;
    if (y < 0.0 || y > window_norm.rows - 1) continue;
    for (int j = 0; j < nodes; ++j) {
      const double x = peak.x + (j - half) * step;
      if (x < 0.0 || x > window_norm.cols - 1) continue;
      const float value = R(i, j).real() * scale /
                          static_cast<float>(bilinear(window_norm, x, y) * template_norm + kNccEpsilon);
      fine.at<float>(i, j) = value;
      if (value > best_value) {
        best_value = value;
        best = {j, i};
      }
    }
  }
  const cv::Point2d node = refine_peak(fine, best);
  return {peak.x + (node.x - half) * step, peak.y + (node.y - half) * step};
}

}  // namespace thorgrasp::perception
