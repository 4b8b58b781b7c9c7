#include "physics/camera_noise.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <utility>
#include <opencv2/core.hpp>

namespace thorgrasp::physics {
namespace {

// A frame of constant depth and colour
perception::RgbdFrame flat_frame(float depth_m, std::uint8_t gray = 128, int width = 640, int height = 480) {
  perception::RgbdFrame frame;
  frame.depth_m = cv::Mat(height, width, CV_32FC1, cv::Scalar(depth_m));
  frame.rgb = cv::Mat(height, width, CV_8UC3, cv::Scalar(gray, gray, gray));
  return frame;
}

// A deep copy, so that in-place noise leaves the original alone
perception::RgbdFrame deep_copy(const perception::RgbdFrame& frame) {
  perception::RgbdFrame copy = frame;
  copy.depth_m = frame.depth_m.clone();
  copy.rgb = frame.rgb.clone();
  return copy;
}

// True when two images have the same size, type and bytes
bool bitwise_equal(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  for (int r = 0; r < a.rows; ++r) {
    if (std::memcmp(a.ptr(r), b.ptr(r), a.cols * a.elemSize()) != 0) return false;
  }
  return true;
}

// The depth noise as its definition reads, one pixel at a time: the edge mask of the clean image
// (a valid pixel with a 4-neighbour that is invalid or differs by more than the threshold, compared
// in double), then per valid pixel in row order a dropout draw where it is an edge, else k z^2 noise
void reference_depth_noise(const NoiseModel& noise, cv::Mat& depth_m, const cv::Mat& unit_normal, std::mt19937_64& rng) {
  const auto valid = [](float z) { return std::isfinite(z) && z > 0.0f; };
  const cv::Mat clean = depth_m.clone();
  std::bernoulli_distribution drop(noise.edge_dropout_prob);
  for (int v = 0; v < clean.rows; ++v) {
    for (int u = 0; u < clean.cols; ++u) {
      const float z = clean.at<float>(v, u);
      if (!valid(z)) continue;
      bool edge = false;
      for (const auto& [dv, du] : {std::pair{0, -1}, std::pair{0, 1}, std::pair{-1, 0}, std::pair{1, 0}}) {
        if (v + dv < 0 || v + dv >= clean.rows || u + du < 0 || u + du >= clean.cols) continue;
        const float n = clean.at<float>(v + dv, u + du);
        edge = edge || !valid(n) || std::abs(n - z) > noise.edge_threshold_m;
      }
      if (edge && drop(rng)) {
        depth_m.at<float>(v, u) = 0.0f;
      } else if (!unit_normal.empty()) {
        const float noisy = z + static_cast<float>(noise.depth_sigma_k_per_m) * z * z * unit_normal.at<float>(v, u);
        depth_m.at<float>(v, u) = noisy > 0.0f ? noisy : 0.0f;
      }
    }
  }
}

// The noise model's depth is bit for bit that of its definition, pixel by pixel, on images with
// holes, NaN and infinite depths, steps just below and above the edge threshold (0.02 m is not a
// float) and noise large enough to push points behind the camera, down to a single column, with
// dropout probabilities from 0 to 1
TEST(CameraNoise, TheDepthIsThatOfThePlainPixelLoop) {
  std::mt19937_64 scene_rng(17);
  std::uniform_real_distribution<float> depth(0.3f, 2.0f);
  std::uniform_int_distribution<int> kind(0, 19);
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(37, 23), cv::Size(1, 9), cv::Size(9, 1)}) {
    // The dropout's probabilities: the default, the extremes and their neighbours, others
    for (const auto& [k_per_m, dropout] : {std::pair{0.0015, 0.5}, std::pair{0.0, 0.5}, std::pair{0.8, 0.5}, std::pair{0.0015, 0.0},
                                           std::pair{0.0015, 1.0}, std::pair{0.0015, 1e-12}, std::pair{0.0015, 1.0 - 1e-12},
                                           std::pair{0.0015, 0.3}, std::pair{0.0015, 0.999}}) {
      NoiseModel noise;
      noise.enabled = true;
      noise.edge_dropout_prob = dropout;
      noise.depth_sigma_k_per_m = k_per_m;
      noise.rgb_sigma = 0.0;
      perception::RgbdFrame frame;
      frame.depth_m.create(size, CV_32FC1);
      for (int v = 0; v < size.height; ++v) {
        for (int u = 0; u < size.width; ++u) {
          float z = u > 0 ? frame.depth_m.at<float>(v, u - 1) : depth(scene_rng);
          switch (kind(scene_rng)) {
            case 0: z = 0.0f; break;
            case 1: z = std::numeric_limits<float>::quiet_NaN(); break;
            case 2: z = std::numeric_limits<float>::infinity(); break;
            case 3: z = -0.5f; break;
            case 4: z = depth(scene_rng); break;
            case 5: z = (std::isfinite(z) && z > 0.0f ? z : 1.0f) + 0.0199999f; break;
            case 6: z = (std::isfinite(z) && z > 0.0f ? z : 1.0f) + 0.0200001f; break;
            default: if (!(std::isfinite(z) && z > 0.0f)) z = depth(scene_rng); break;
          }
          frame.depth_m.at<float>(v, u) = z;
        }
      }
      const NoiseFields fields = draw_noise_fields(noise, 99, size, cv::Size(), 3);
      perception::RgbdFrame noisy = deep_copy(frame);
      std::mt19937_64 rng(5), reference_rng(5);
      apply_noise(noise, noisy, fields, rng);
      cv::Mat expected = frame.depth_m.clone();
      reference_depth_noise(noise, expected, fields.depth_unit_normal, reference_rng);
      EXPECT_TRUE(bitwise_equal(noisy.depth_m, expected)) << size << " k " << k_per_m << " dropout " << dropout;
      EXPECT_EQ(rng, reference_rng) << "as many dropout draws";
    }
  }
}

// A generator that returns one fixed draw
struct FixedDraw {
  using result_type = std::uint64_t;
  static constexpr result_type min() { return std::mt19937_64::min(); }
  static constexpr result_type max() { return std::mt19937_64::max(); }
  result_type value;
  result_type operator()() const { return value; }
};

// The dropout's comparison is std::bernoulli_distribution's outcome: at the threshold's two sides
// the distribution itself says true just below and false at it, and over a million draws of a
// real generator both say the same each time and leave it in the same state
TEST(CameraNoise, TheDropoutDrawIsTheBernoulliDistributions) {
  for (const double p : {0.5, 0.3, 1e-12, 1.0 - 1e-12, 0.999, 1.0 / 3.0, 0.0, 1.0}) {
    DropoutDraw draw(p);
    std::bernoulli_distribution reference(p);
    ASSERT_TRUE(draw.exact()) << p;
    if (draw.always()) {
      EXPECT_EQ(p, 1.0);
    } else if (draw.threshold() == 0) {
      FixedDraw lowest{0};
      EXPECT_FALSE(reference(lowest)) << p;
    } else {
      FixedDraw below{draw.threshold() - 1}, at{draw.threshold()};
      EXPECT_TRUE(reference(below)) << p;
      EXPECT_FALSE(reference(at)) << p;
    }
    std::mt19937_64 rng(static_cast<std::uint64_t>(p * 1e6) + 3), reference_rng = rng;
    int differ = 0, trues = 0;
    for (int i = 0; i < 1'000'000; ++i) {
      const bool a = draw(rng);
      differ += a != reference(reference_rng);
      trues += a;
    }
    EXPECT_EQ(differ, 0) << p;
    EXPECT_EQ(rng, reference_rng) << p;
    EXPECT_NEAR(trues / 1e6, p, 0.002) << p;
  }
}

// Disabled noise leaves the frame bitwise unchanged and consumes no randomness
TEST(CameraNoise, DisabledLeavesTheFrameUnchanged) {
  NoiseModel noise;
  noise.enabled = false;
  noise.depth_sigma_k_per_m = 0.01;
  noise.rgb_sigma = 10.0;
  perception::RgbdFrame clean = flat_frame(1.0f);
  clean.depth_m(cv::Rect(100, 100, 50, 50)).setTo(0.0f);
  clean.depth_m(cv::Rect(300, 200, 80, 60)).setTo(0.7f);
  perception::RgbdFrame frame = deep_copy(clean);
  std::mt19937_64 rng(7);
  const std::mt19937_64 rng_before = rng;
  apply_noise(noise, frame, rng);
  EXPECT_TRUE(bitwise_equal(frame.depth_m, clean.depth_m));
  EXPECT_TRUE(bitwise_equal(frame.rgb, clean.rgb));
  EXPECT_EQ(rng, rng_before);
}

// Depth noise sigma = k z^2: at z = 1.2 m the std of (noisy - clean) matches within 10%, mean ~ 0
TEST(CameraNoise, DepthNoiseStdFollowsKTimesZSquared) {
  NoiseModel noise;
  noise.enabled = true;
  noise.depth_sigma_k_per_m = 0.002;
  noise.rgb_sigma = 0.0;
  const float z_m = 1.2f;
  perception::RgbdFrame frame = flat_frame(z_m);
  std::mt19937_64 rng(42);
  apply_noise(noise, frame, rng);
  cv::Mat diff_m = frame.depth_m - z_m;
  cv::Scalar mean_m;
  cv::Scalar std_m;
  cv::meanStdDev(diff_m, mean_m, std_m);
  const double expected_m = noise.depth_sigma_k_per_m * z_m * z_m;
  EXPECT_NEAR(std_m[0], expected_m, 0.1 * expected_m);
  EXPECT_NEAR(mean_m[0], 0.0, 0.05 * expected_m);
  EXPECT_EQ(cv::countNonZero(frame.depth_m == 0.0f), 0) << "a flat image has no edges to drop";
}

// Invalid pixels stay 0 (no noise is added to "no return")
TEST(CameraNoise, InvalidPixelsStayInvalid) {
  NoiseModel noise;
  noise.enabled = true;
  perception::RgbdFrame frame = flat_frame(0.0f);
  std::mt19937_64 rng(1);
  apply_noise(noise, frame, rng);
  EXPECT_EQ(cv::countNonZero(frame.depth_m), 0);
}

// A depth step drops the two columns beside it at the set rate; pixels away from it never drop
TEST(CameraNoise, EdgePixelsDropAtTheSetRate) {
  NoiseModel noise;
  noise.enabled = true;
  noise.depth_sigma_k_per_m = 0.0015;
  noise.edge_threshold_m = 0.02;
  noise.edge_dropout_prob = 0.3;
  noise.rgb_sigma = 0.0;
  perception::RgbdFrame frame = flat_frame(1.0f);
  const int step_col = 320;
  frame.depth_m.colRange(step_col, frame.depth_m.cols).setTo(1.5f);
  const int hole_row = 100;
  const int hole_col = 100;
  frame.depth_m.at<float>(hole_row, hole_col) = 0.0f;

  std::mt19937_64 rng(3);
  apply_noise(noise, frame, rng);

  // Count drops on the edge columns and anywhere else
  const cv::Mat dropped = frame.depth_m == 0.0f;
  const int edge_drops = cv::countNonZero(dropped.colRange(step_col - 1, step_col + 1));
  const int edge_pixels = 2 * frame.depth_m.rows;
  const double rate = static_cast<double>(edge_drops) / edge_pixels;
  EXPECT_NEAR(rate, noise.edge_dropout_prob, 0.05);
  const int hole_neighbour_drops = dropped.at<std::uint8_t>(hole_row - 1, hole_col) / 255 +
                                   dropped.at<std::uint8_t>(hole_row + 1, hole_col) / 255 +
                                   dropped.at<std::uint8_t>(hole_row, hole_col - 1) / 255 +
                                   dropped.at<std::uint8_t>(hole_row, hole_col + 1) / 255;
  const int all_drops = cv::countNonZero(dropped);
  EXPECT_EQ(all_drops, edge_drops + 1 + hole_neighbour_drops) << "only edge pixels may drop";
}

// Every pixel at a depth edge drops when the probability is 1, none when it is 0
TEST(CameraNoise, DropoutProbabilityExtremes) {
  NoiseModel noise;
  noise.enabled = true;
  noise.depth_sigma_k_per_m = 0.0;
  perception::RgbdFrame base = flat_frame(1.0f, 128, 64, 48);
  base.depth_m.colRange(32, 64).setTo(2.0f);

  noise.edge_dropout_prob = 1.0;
  perception::RgbdFrame all = deep_copy(base);
  std::mt19937_64 rng(5);
  apply_noise(noise, all, rng);
  EXPECT_EQ(cv::countNonZero(all.depth_m == 0.0f), 2 * 48);

  noise.edge_dropout_prob = 0.0;
  perception::RgbdFrame none = deep_copy(base);
  apply_noise(noise, none, rng);
  EXPECT_TRUE(bitwise_equal(none.depth_m, base.depth_m));
}

// Colour noise: per-channel std = rgb_sigma within 10%, saturated at the ends of the range
TEST(CameraNoise, ColourNoiseStdAndSaturation) {
  NoiseModel noise;
  noise.enabled = true;
  noise.rgb_sigma = 4.0;
  perception::RgbdFrame frame = flat_frame(1.0f, 128);
  std::mt19937_64 rng(11);
  apply_noise(noise, frame, rng);
  cv::Mat diff;
  frame.rgb.convertTo(diff, CV_64FC3);
  diff -= cv::Scalar(128, 128, 128);
  cv::Scalar mean;
  cv::Scalar std_dev;
  cv::meanStdDev(diff, mean, std_dev);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(std_dev[c], noise.rgb_sigma, 0.1 * noise.rgb_sigma);
    EXPECT_NEAR(mean[c], 0.0, 0.1);
  }

  // White stays within 0..255 and never wraps around to dark values
  perception::RgbdFrame white = flat_frame(1.0f, 255);
  apply_noise(noise, white, rng);
  double min_value = 0.0;
  cv::minMaxLoc(white.rgb.reshape(1), &min_value);
  EXPECT_GT(min_value, 200.0);
}

// The colour noise is what cv::add of the image and the float field into an 8-bit image makes
// (the field rounded to int, ties to even, then a saturated sum), byte for byte: on random
// colours with the extremes 0 and 255, fields holding exact halves (the ties), values far beyond
// the range, and rows whose length is no multiple of the sixteen values done at once, also in an
// image that is a view into a wider one
TEST(CameraNoise, TheColourIsThatOfOpenCvsAdd) {
  NoiseModel noise;
  noise.enabled = true;
  std::mt19937_64 rng(5);
  for (const auto& [width, height] : {std::pair{640, 480}, std::pair{37, 5}, std::pair{1, 3}, std::pair{5, 1}}) {
    for (const double sigma : {2.0, 40.0, 1e6}) {
      cv::Mat wide(height, width + 3, CV_8UC3);
      cv::randu(wide, 0, 256);
      for (int v = 0; v < height; ++v) wide.ptr<std::uint8_t>(v)[0] = v % 2 ? 255 : 0;
      const cv::Mat image = wide.colRange(1, width + 1);  // rows not contiguous
      NoiseFields fields{{width, height}, image.size(), 3, {}, cv::Mat(height, width, CV_32FC3)};
      std::normal_distribution<float> gaussian(0.0f, static_cast<float>(sigma));
      auto* f = fields.rgb_noise.ptr<float>();
      for (std::size_t i = 0; i < fields.rgb_noise.total() * 3; ++i) {
        // every fifth value an exact half (the ties), the others Gaussian
        f[i] = i % 5 == 0 ? static_cast<float>(static_cast<int>(i % 11) - 5) + 0.5f : gaussian(rng);
      }
      cv::Mat expected;
      cv::add(image, fields.rgb_noise, expected, cv::noArray(), CV_8UC3);
      cv::Mat noisy = image.clone();
      cv::Mat in_place = wide.clone().colRange(1, width + 1);
      apply_colour_noise(noise, noisy, fields);
      apply_colour_noise(noise, in_place, fields);
      EXPECT_TRUE(bitwise_equal(noisy, expected)) << width << " x " << height << ", sigma " << sigma;
      EXPECT_TRUE(bitwise_equal(in_place, expected)) << width << " x " << height << ", sigma " << sigma << " (a view)";
    }
  }
}

// Same seed, same noise; another seed, other noise
TEST(CameraNoise, DeterministicForAGivenRng) {
  NoiseModel noise;
  noise.enabled = true;
  perception::RgbdFrame clean = flat_frame(0.8f);
  clean.depth_m.rowRange(200, 480).setTo(1.1f);
  perception::RgbdFrame a = deep_copy(clean);
  perception::RgbdFrame b = deep_copy(clean);
  perception::RgbdFrame c = deep_copy(clean);
  std::mt19937_64 rng_a(99);
  std::mt19937_64 rng_b(99);
  std::mt19937_64 rng_c(100);
  apply_noise(noise, a, rng_a);
  apply_noise(noise, b, rng_b);
  apply_noise(noise, c, rng_c);
  EXPECT_TRUE(bitwise_equal(a.depth_m, b.depth_m));
  EXPECT_TRUE(bitwise_equal(a.rgb, b.rgb));
  EXPECT_FALSE(bitwise_equal(a.depth_m, c.depth_m));
  EXPECT_FALSE(bitwise_equal(a.rgb, c.rgb));
}

}  // namespace
}  // namespace thorgrasp::physics
