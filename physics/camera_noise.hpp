#pragma once
// Sensor noise of a simulated RGB-D camera (applied after rendering).

#include <cstdint>
#include <opencv2/core/mat.hpp>
#include <random>

#include "perception/rgbd_frame.hpp"

namespace thorgrasp::physics {

/// Noise model of a structured-light / stereo depth camera (D415-like by default when enabled).
struct NoiseModel {
  bool enabled = false;               ///< false = a perfect camera
  double depth_sigma_k_per_m = 0.0015;  ///< depth noise sigma = k * z^2 (m), k in 1/m
  double edge_threshold_m = 0.02;     ///< a pixel is at a depth edge when a 4-neighbour differs by more
  double edge_dropout_prob = 0.5;     ///< probability that an edge pixel returns no depth
  double rgb_sigma = 2.0;             ///< Gaussian colour noise sigma (8-bit intensity units)
};

/// Adds the noise in place; deterministic for a given rng state.
void apply_noise(const NoiseModel& noise, perception::RgbdFrame& frame, std::mt19937_64& rng);

}  // namespace thorgrasp::physics
