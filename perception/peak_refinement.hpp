#pragma once
// Sub-cell peaks of the Siamese tracker's response (perception/siamese_tracker.cpp): a parabola
// through the samples around a maximum, and the band-limited interpolation of the correlation
// from its spectrum, normalized as an NCC.

#include <opencv2/core.hpp>

namespace thorgrasp::perception {

/// Vertex offset of the parabola through three samples around a maximum, in -0.5..0.5.
double parabola_offset(double left, double centre, double right);
/// Sub-cell peak position of a CV_32F map at an integer maximum (a parabola along each axis).
cv::Point2d refine_peak(const cv::Mat& map, cv::Point peak);
/// Bilinear interpolation of a CV_32F map at (x, y) inside it.
double bilinear(const cv::Mat& map, double x, double y);
/// Sub-cell NCC peak near the integer `peak`: the correlation's band-limited (trigonometric)
/// interpolation, evaluated from its spectrum `cross` (CV_32FC2) on a grid of 1/steps_per_cell
/// cells within +-range_cells, divided by the bilinearly interpolated denominator
/// window_norm * template_norm; a parabola refines the best node.
cv::Point2d refine_peak_spectral(const cv::Mat& cross, const cv::Mat& window_norm, double template_norm,
                                 cv::Point peak, double range_cells, int steps_per_cell);

}  // namespace thorgrasp::perception
