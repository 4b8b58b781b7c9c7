#include "physics/camera_noise.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <emmintrin.h>
#include <limits>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>

#include "physics/normal_stream.hpp"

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

/// A pixel returns depth when it holds a finite positive value (NaN fails both comparisons; no
/// branch, so that the loops below vectorize).
inline bool valid_depth(float z_m) { return (z_m > 0.0f) & (z_m <= std::numeric_limits<float>::max()); }

/// Edge pixels of a clean depth image: valid pixels with a 4-neighbour (inside the image) that is
/// invalid or differs by more than `threshold_m`. The difference is compared in float with the
/// largest float not above the threshold, which decides as the comparison in double does.
cv::Mat edge_mask(const cv::Mat& depth_m, double threshold_m) {
  cv::Mat edges(depth_m.size(), CV_8UC1, cv::Scalar(0));
  const int rows = depth_m.rows;
  const int cols = depth_m.cols;
  float threshold = static_cast<float>(threshold_m);
  if (static_cast<double>(threshold) > threshold_m) threshold = std::nextafter(threshold, -std::numeric_limits<float>::infinity());
  const auto differs = [threshold](float n, float z) { return !valid_depth(n) | (std::abs(n - z) > threshold); };
  for (int v = 0; v < rows; ++v) {
    // A missing neighbour row (or column) is the pixel's own: a valid pixel does not differ from itself
    const float* row = depth_m.ptr<float>(v);
    const float* up = depth_m.ptr<float>(v > 0 ? v - 1 : v);
    const float* down = depth_m.ptr<float>(v + 1 < rows ? v + 1 : v);
    auto* out = edges.ptr<std::uint8_t>(v);
    for (int u = 1; u + 1 < cols; ++u) {
      const float z = row[u];
      const bool edge = differs(row[u - 1], z) | differs(row[u + 1], z) | differs(up[u], z) | differs(down[u], z);
      out[u] = static_cast<std::uint8_t>(valid_depth(z) & edge);
    }
    for (const int u : {0, cols - 1}) {
      const float z = row[u];
      const bool edge = differs(row[u > 0 ? u - 1 : u], z) | differs(row[u + 1 < cols ? u + 1 : u], z) |
                        differs(up[u], z) | differs(down[u], z);
      out[u] = static_cast<std::uint8_t>(valid_depth(z) & edge);
    }
  }
  return edges;
}

/// pixels[i] = saturate(pixels[i] + round(noise[i])), the noise rounded to the nearest integer
/// (ties to even) and the sum saturated to 0..255: what cv::add of an 8-bit and a float image into
/// an 8-bit one computes (it rounds the float operand to int first), sixteen values at a time.
void add_rounded_noise(std::uint8_t* pixels, const float* noise, std::size_t n) {
  std::size_t i = 0;
  const __m128i zero = _mm_setzero_si128();
  for (; i + 16 <= n; i += 16) {
    // cvtps rounds as the MXCSR says: to nearest, ties to even (the default, as cvRound assumes)
    const __m128i n0 = _mm_cvtps_epi32(_mm_loadu_ps(noise + i));
    const __m128i n1 = _mm_cvtps_epi32(_mm_loadu_ps(noise + i + 4));
    const __m128i n2 = _mm_cvtps_epi32(_mm_loadu_ps(noise + i + 8));
    const __m128i n3 = _mm_cvtps_epi32(_mm_loadu_ps(noise + i + 12));
    const __m128i p = _mm_loadu_si128(reinterpret_cast<const __m128i*>(pixels + i));
    const __m128i lo = _mm_unpacklo_epi8(p, zero), hi = _mm_unpackhi_epi8(p, zero);
    const __m128i s0 = _mm_add_epi32(_mm_unpacklo_epi16(lo, zero), n0);
    const __m128i s1 = _mm_add_epi32(_mm_unpackhi_epi16(lo, zero), n1);
    const __m128i s2 = _mm_add_epi32(_mm_unpacklo_epi16(hi, zero), n2);
    const __m128i s3 = _mm_add_epi32(_mm_unpackhi_epi16(hi, zero), n3);
    // Saturating packs: int32 -> int16 -> uint8 clamps each sum to 0..255
    const __m128i out = _mm_packus_epi16(_mm_packs_epi32(s0, s1), _mm_packs_epi32(s2, s3));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(pixels + i), out);
  }
  for (; i < n; ++i) {
    const int sum = static_cast<int>(pixels[i]) + _mm_cvtss_si32(_mm_set_ss(noise[i]));
    pixels[i] = static_cast<std::uint8_t>(std::clamp(sum, 0, 255));
  }
}

}  // namespace

DropoutDraw::DropoutDraw(double p) : distribution_(p) {
  // A generator that returns the same draw every time, counting its calls
  struct Fixed {
    using result_type = std::uint64_t;
    static constexpr result_type min() { return std::mt19937_64::min(); }
    static constexpr result_type max() { return std::mt19937_64::max(); }
    result_type value;
    int calls = 0;
    result_type operator()() {
      ++calls;
      return value;
    }
  };
  bool one_draw = true;
  const auto says_true = [&](std::uint64_t u) {
    Fixed fixed{u};
    const bool drop = distribution_(fixed);
    one_draw = one_draw && fixed.calls == 1;
    return drop;
  };
  const bool low = says_true(std::mt19937_64::min()), high = says_true(std::mt19937_64::max());
  if (!one_draw || (!low && high)) return;  // not one draw a call, or not growing with the draw
  exact_ = true;
  if (high) {
    always_ = true;
    return;
  }
  if (!low) return;  // threshold 0: no draw says true
  // The smallest draw that says false lies in (lo, hi]
  std::uint64_t lo = std::mt19937_64::min(), hi = std::mt19937_64::max();
  while (hi - lo > 1) {
    const std::uint64_t mid = lo + (hi - lo) / 2;
    (says_true(mid) ? lo : hi) = mid;
  }
  exact_ = one_draw;
  threshold_ = hi;
}

NoiseFields draw_noise_fields(const NoiseModel& noise, std::uint64_t seed, cv::Size depth_size, cv::Size rgb_size,
                              int rgb_channels) {
  check_model(noise);
  NoiseFields fields{depth_size, rgb_size, rgb_channels, {}, {}};
  // Depth first, then colour, from one generator: the order is part of the result. The numbers
  // are those of cv::RNG(seed).fill(NORMAL), drawn faster (physics/normal_stream.hpp)
  NormalStream gaussian(seed);
  if (!depth_size.empty() && noise.depth_sigma_k_per_m > 0.0) {
    fields.depth_unit_normal.create(depth_size, CV_32FC1);
    gaussian.fill(fields.depth_unit_normal.ptr<float>(), fields.depth_unit_normal.total(), 1.0f);
  }
  if (!rgb_size.empty() && noise.rgb_sigma > 0.0) {
    fields.rgb_noise.create(rgb_size, CV_MAKETYPE(CV_32F, rgb_channels));
    gaussian.fill(fields.rgb_noise.ptr<float>(), fields.rgb_noise.total() * static_cast<std::size_t>(rgb_channels),
                  static_cast<float>(noise.rgb_sigma));
  }
  return fields;
}

void apply_noise(const NoiseModel& noise, perception::RgbdFrame& frame, std::mt19937_64& rng) {
  if (!noise.enabled) return;
  check_model(noise);
  const std::uint64_t seed = rng();
  apply_noise(noise, frame, draw_noise_fields(noise, seed, frame.depth_m.size(), frame.rgb.size(), frame.rgb.channels()), rng);
}

void apply_noise(const NoiseModel& noise, perception::RgbdFrame& frame, const NoiseFields& fields, std::mt19937_64& rng) {
  if (!noise.enabled) return;
  // Both shapes checked before either image changes
  if (fields.depth_size != frame.depth_m.size() || fields.rgb_size != frame.rgb.size() ||
      (!frame.rgb.empty() && fields.rgb_channels != frame.rgb.channels())) {
    throw std::invalid_argument("apply_noise: the noise fields were drawn for images of another shape");
  }
  apply_depth_noise(noise, frame.depth_m, fields, rng);
  apply_colour_noise(noise, frame.rgb, fields);
}

void apply_depth_noise(const NoiseModel& noise, cv::Mat& depth_m, const NoiseFields& fields, std::mt19937_64& rng) {
  if (!noise.enabled) return;
  check_model(noise);
  if (fields.depth_size != depth_m.size()) {
    throw std::invalid_argument("apply_noise: the noise fields were drawn for images of another shape");
  }
  if (depth_m.empty()) return;
  if (depth_m.type() != CV_32FC1) throw std::invalid_argument("apply_noise: depth must be CV_32FC1");

  // Edge pixels (found on the clean image) drop out, the others get sigma = k z^2. Per row: the
  // noise on every valid pixel, then the dropouts of its edge pixels in order (the dropout draws
  // from rng once per edge pixel, row by row, as the image is read)
  const cv::Mat edges = edge_mask(depth_m, noise.edge_threshold_m);
  const bool add_noise = !fields.depth_unit_normal.empty();
  DropoutDraw drop(noise.edge_dropout_prob);
  const auto k_per_m = static_cast<float>(noise.depth_sigma_k_per_m);
  const int cols = depth_m.cols;
  for (int v = 0; v < depth_m.rows; ++v) {
    auto* row = depth_m.ptr<float>(v);
    const auto* edge_row = edges.ptr<std::uint8_t>(v);
    if (add_noise) {
      const auto* normal_row = fields.depth_unit_normal.ptr<float>(v);
      for (int u = 0; u < cols; ++u) {
        const float z_m = row[u];
        const float noisy_m = z_m + k_per_m * z_m * z_m * normal_row[u];
        const float clipped_m = noisy_m > 0.0f ? noisy_m : 0.0f;
        row[u] = valid_depth(z_m) ? clipped_m : z_m;
      }
    }
    // Edge pixels are few and come in runs: the mask (0 or 1 a byte) read eight bytes at a time,
    // each edge pixel in order, and dropped without a branch (half of them drop): the depth's bits
    // kept or cleared to +0
    const auto drop_pixel = [&](int u) {
      std::uint32_t bits;
      std::memcpy(&bits, &row[u], sizeof bits);
      bits &= drop(rng) ? 0u : ~0u;
      std::memcpy(&row[u], &bits, sizeof bits);
    };
    static_assert(std::endian::native == std::endian::little, "the mask's words are read lowest byte first");
    int u = 0;
    for (; u + 8 <= cols; u += 8) {
      std::uint64_t word;
      std::memcpy(&word, edge_row + u, sizeof word);
      while (word != 0) {
        drop_pixel(u + (std::countr_zero(word) >> 3));  // little-endian: the lowest byte first
        word &= word - 1;
      }
    }
    for (; u < cols; ++u) {
      if (edge_row[u] != 0) drop_pixel(u);
    }
  }
}

void apply_colour_noise(const NoiseModel& noise, cv::Mat& rgb, const NoiseFields& fields) {
  if (!noise.enabled) return;
  check_model(noise);
  if (fields.rgb_size != rgb.size() || (!rgb.empty() && fields.rgb_channels != rgb.channels())) {
    throw std::invalid_argument("apply_noise: the noise fields were drawn for images of another shape");
  }
  if (fields.rgb_noise.empty()) return;
  if (rgb.depth() != CV_8U) throw std::invalid_argument("apply_noise: colour must be 8-bit");
  const std::size_t per_row = static_cast<std::size_t>(rgb.cols) * static_cast<std::size_t>(rgb.channels());
  for (int v = 0; v < rgb.rows; ++v) add_rounded_noise(rgb.ptr<std::uint8_t>(v), fields.rgb_noise.ptr<float>(v), per_row);
}

}  // namespace thorgrasp::physics
