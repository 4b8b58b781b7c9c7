#include "physics/camera_noise.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace thorgrasp::physics {

namespace {

/// Throws unless the model's numbers are usable.
void check_model(const NoiseModel& noise) {
  const auto non_negative = [](double x) { return std::isfinite(x) && x >= 0.0; };
  if (!non_negative(noise.depth_sigma_k_per_m) || !non_negative(noise.edge_threshold_m) ||
      !non_negative(noise.rgb_sigma)) {
    throw std::invalid_argument("NoiseModel: sigmas and the edge threshold must be finite and >= 0");
  }
  if (!(noise.edge_dropout_prob >= 0.0 && noise.edge_dropout_prob <= 1.0)) {
    throw std::invalid_argument("NoiseModel: edge_dropout_prob must lie in [0, 1], got " +
                                std::to_string(noise.edge_dropout_prob));
  }
}

/// A pixel returns depth when it holds a finite positive value.
bool valid_depth(float z_m) { return std::isfinite(z_m) && z_m > 0.0f; }

/// Calls row(v) for every v in [0, rows), split over OpenCV's worker threads. Each pixel's noise is
/// a function of its index alone, so the split never changes the result.
template <typename RowFunction>
void for_each_row(int rows, const RowFunction& row) {
  cv::parallel_for_(cv::Range(0, rows), [&](const cv::Range& range) {
    for (int v = range.start; v < range.end; ++v) row(v);
  });
}

/// Edge pixels of a clean depth image: valid pixels with a 4-neighbour (inside the image) that is
/// invalid or differs by more than `threshold_m`.
cv::Mat edge_mask(const cv::Mat& depth_m, double threshold_m) {
  cv::Mat edges(depth_m.size(), CV_8UC1, cv::Scalar(0));
  const int rows = depth_m.rows;
  const int cols = depth_m.cols;
  for_each_row(rows, [&](int v) {
    const float* row = depth_m.ptr<float>(v);
    const float* up = v > 0 ? depth_m.ptr<float>(v - 1) : nullptr;
    const float* down = v + 1 < rows ? depth_m.ptr<float>(v + 1) : nullptr;
    auto* out = edges.ptr<std::uint8_t>(v);
    for (int u = 0; u < cols; ++u) {
      const float z = row[u];
      if (!valid_depth(z)) continue;
      const auto differs = [&](float n) { return !valid_depth(n) || std::abs(n - z) > threshold_m; };
      const bool edge = (u > 0 && differs(row[u - 1])) || (u + 1 < cols && differs(row[u + 1])) ||
                        (up != nullptr && differs(up[u])) || (down != nullptr && differs(down[u]));
      out[u] = edge ? 1 : 0;
    }
  });
  return edges;
}

/// 64 random bits for pixel `index` of a frame with key `key` (splitmix64's finalizer over a Weyl
/// sequence): a counter-based generator, so a pixel's noise does not depend on the pixels before it.
inline std::uint64_t pixel_bits(std::uint64_t key, std::uint64_t index) {
  std::uint64_t z = key + (index + 1) * 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

/// Standard normal quantile at probability p in (0, 1): Acklam's rational approximation (relative
/// error 1.2e-9), refined by one Halley step on erfc.
double normal_quantile(double p) {
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02, -2.759285104469687e+02,
                                 1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                                 6.680131188771972e+01,  -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                                 -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                                 3.754408661907416e+00};
  constexpr double kLow = 0.02425;
  double x = 0.0;
  if (p < kLow) {
    const double q = std::sqrt(-2.0 * std::log(p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  } else if (p <= 1.0 - kLow) {
    const double q = p - 0.5;
    const double r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  } else {
    const double q = std::sqrt(-2.0 * std::log(1.0 - p));
    x = -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  }
  const double e = 0.5 * std::erfc(-x / std::sqrt(2.0)) - p;
  const double u = e * std::sqrt(2.0 * M_PI) * std::exp(0.5 * x * x);
  return x - u / (1.0 + 0.5 * x * u);
}

/// Bits of uniform resolution per Gaussian sample.
constexpr int kQuantileBits = 16;
constexpr std::uint32_t kQuantileMask = (1u << kQuantileBits) - 1u;

/// The standard normal at the centres of 2^16 equal-probability bins: indexed by 16 uniform bits
/// it samples N(0, 1) by inversion (tails cut at the last bin's centre, 4.17 sigma).
const std::vector<float>& normal_table() {
  static const std::vector<float> table = [] {
    std::vector<float> t(std::size_t{1} << kQuantileBits);
    for (std::size_t i = 0; i < t.size(); ++i) {
      t[i] = static_cast<float>(normal_quantile((static_cast<double>(i) + 0.5) / static_cast<double>(t.size())));
    }
    return t;
  }();
  return table;
}

}  // namespace

void apply_noise(const NoiseModel& noise, perception::RgbdFrame& frame, std::mt19937_64& rng) {
  if (!noise.enabled) return;
  check_model(noise);
  const std::vector<float>& normal = normal_table();

  // One draw from the caller's stream keys the frame; every pixel's noise is a function of that key
  // and the pixel's index (so the result stays a function of the caller's rng state)
  const std::uint64_t key = rng();
  const std::uint64_t depth_key = pixel_bits(key, 0x6465707468ull);  // "depth"
  const std::uint64_t colour_key = pixel_bits(key, 0x636f6c6f7572ull);  // "colour"

  // Depth: edge pixels (found on the clean image) drop out, the others get sigma = k z^2. Bits
  // 0..15 of a pixel's draw pick its Gaussian sample, bits 16..47 decide the dropout.
  if (!frame.depth_m.empty()) {
    if (frame.depth_m.type() != CV_32FC1) throw std::invalid_argument("apply_noise: depth must be CV_32FC1");
    const cv::Mat edges = edge_mask(frame.depth_m, noise.edge_threshold_m);
    const auto k_per_m = static_cast<float>(noise.depth_sigma_k_per_m);
    // drop when the 32-bit uniform is below p 2^32 (p = 1: always, the uniform is at most 2^32 - 1)
    const auto drop_below = static_cast<std::uint64_t>(std::ldexp(noise.edge_dropout_prob, 32));
    const int cols = frame.depth_m.cols;
    for_each_row(frame.depth_m.rows, [&](int v) {
      auto* row = frame.depth_m.ptr<float>(v);
      const auto* edge_row = edges.ptr<std::uint8_t>(v);
      for (int u = 0; u < cols; ++u) {
        const float z_m = row[u];
        if (!valid_depth(z_m)) continue;
        const std::uint64_t bits = pixel_bits(depth_key, static_cast<std::uint64_t>(v) * cols + u);
        if (edge_row[u] != 0 && ((bits >> 16) & 0xFFFFFFFFull) < drop_below) {
          row[u] = 0.0f;
        } else {
          const float noisy_m = z_m + k_per_m * z_m * z_m * normal[bits & kQuantileMask];
          row[u] = noisy_m > 0.0f ? noisy_m : 0.0f;
        }
      }
    });
  }

  // Colour: independent Gaussian noise per channel (16 bits of the pixel's draw each), rounded and
  // saturated to 0..255
  if (!frame.rgb.empty() && noise.rgb_sigma > 0.0) {
    if (frame.rgb.depth() != CV_8U) throw std::invalid_argument("apply_noise: colour must be 8-bit");
    const int channels = frame.rgb.channels();
    if (channels > 4) throw std::invalid_argument("apply_noise: colour has at most 4 channels");
    // sigma times each bin's sample, rounded: adding it to an integer intensity rounds the sum the same way
    thread_local double table_sigma = -1.0;
    thread_local std::vector<std::int16_t> offsets;
    if (table_sigma != noise.rgb_sigma) {
      offsets.resize(normal.size());
      for (std::size_t i = 0; i < normal.size(); ++i) {
        offsets[i] = static_cast<std::int16_t>(std::clamp(std::lround(noise.rgb_sigma * normal[i]), -512L, 512L));
      }
      table_sigma = noise.rgb_sigma;
    }
    const std::vector<std::int16_t>& offset = offsets;  // this thread's table, for the workers too
    const int cols = frame.rgb.cols;
    for_each_row(frame.rgb.rows, [&](int v) {
      auto* row = frame.rgb.ptr<std::uint8_t>(v);
      for (int u = 0; u < cols; ++u) {
        std::uint64_t bits = pixel_bits(colour_key, static_cast<std::uint64_t>(v) * cols + u);
        for (int c = 0; c < channels; ++c, bits >>= kQuantileBits) {
          std::uint8_t& value = row[channels * u + c];
          value = static_cast<std::uint8_t>(std::clamp(value + offset[bits & kQuantileMask], 0, 255));
        }
      }
    });
  }
}

}  // namespace thorgrasp::physics
