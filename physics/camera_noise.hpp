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

/// The Gaussian images of one frame's noise. They depend on a seed and on the images' shapes alone,
/// not on what the images show, so they can be drawn ahead of the frame, on another thread.
struct NoiseFields {
  cv::Size depth_size, rgb_size;  ///< the shapes they were drawn for (empty: that image is absent)
  int rgb_channels = 0;
  cv::Mat depth_unit_normal;      ///< CV_32FC1 N(0, 1); empty without depth noise
  cv::Mat rgb_noise;              ///< CV_32FC(rgb_channels) N(0, rgb_sigma); empty without colour noise
};

/// std::bernoulli_distribution(p) on std::mt19937_64, drawn as an integer comparison (the depth
/// edges' dropout draws one per edge pixel, half of them true: a branch each would be mispredicted
/// half the time). The distribution turns one 64-bit draw u into a double in [0, 1) that never
/// decreases as u grows and says true when it is below p, so the draws that say true are those
/// below one threshold. The threshold is found by bisection on the distribution itself, fed one
/// fixed draw at a time, so that the outcomes are the standard library's whatever its arithmetic;
/// where the distribution takes other than one draw a call, or does not grow with the draw, the
/// comparison is not used and the distribution draws.
class DropoutDraw {
 public:
  explicit DropoutDraw(double p);
  /// The next outcome, and the rng's state after it, as distribution(rng) would give them.
  bool operator()(std::mt19937_64& rng) {
    if (!exact_) return distribution_(rng);
    return always_ | (rng() < threshold_);
  }
  /// Whether the comparison is used; the first draw that says false (0: none says true, unless always).
  bool exact() const { return exact_; }
  std::uint64_t threshold() const { return threshold_; }
  bool always() const { return always_; }

 private:
  std::bernoulli_distribution distribution_;
  bool exact_ = false;           ///< the comparison below is the distribution's
  bool always_ = false;          ///< every draw says true (p >= 1)
  std::uint64_t threshold_ = 0;  ///< draws below it say true
};

/// Draws the fields for images of these shapes from `seed`: the numbers of cv::RNG(seed)'s Gaussian
/// fill (its generator and ziggurat; physics/normal_stream.hpp), depth first.
NoiseFields draw_noise_fields(const NoiseModel& noise, std::uint64_t seed, cv::Size depth_size, cv::Size rgb_size,
                              int rgb_channels);

/// Adds the noise in place with fields drawn for this frame's shapes (std::invalid_argument when
/// they were drawn for others); the depth-edge dropout draws from `rng`. The same as
/// apply_depth_noise, then apply_colour_noise.
void apply_noise(const NoiseModel& noise, perception::RgbdFrame& frame, const NoiseFields& fields, std::mt19937_64& rng);

/// The depth half of apply_noise: the Gaussian depth noise and the edge dropout (the only draws
/// from `rng`). It reads and writes `depth_m` alone, so it may run beside apply_colour_noise.
void apply_depth_noise(const NoiseModel& noise, cv::Mat& depth_m, const NoiseFields& fields, std::mt19937_64& rng);

/// The colour half of apply_noise: the Gaussian colour noise, each value rounded to the nearest
/// integer (ties to even) and added, the sum saturated to 0..255 (as cv::add of the two images into
/// an 8-bit one). It reads and writes `rgb` alone.
void apply_colour_noise(const NoiseModel& noise, cv::Mat& rgb, const NoiseFields& fields);

/// Adds the noise in place; deterministic for a given rng state: the fields are drawn from seed
/// rng(), then the dropout draws from rng.
void apply_noise(const NoiseModel& noise, perception::RgbdFrame& frame, std::mt19937_64& rng);

}  // namespace thorgrasp::physics
