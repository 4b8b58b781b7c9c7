#include "physics/normal_stream.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <opencv2/core.hpp>
#include <random>
#include <vector>

namespace thorgrasp::physics {
namespace {

constexpr std::uint64_t kGeneratorModulus = (4164903690ull << 32) - 1;  // the generator's fixed point

// Fills of these lengths and deviations from one cv::RNG(seed), as the camera noise draws them:
// the variates of every fill, then the generator's state
struct Reference {
  std::vector<std::vector<float>> fills;
  std::uint64_t state;
};

Reference opencv_fills(std::uint64_t seed, const std::vector<std::pair<int, float>>& fills) {
  Reference reference;
  cv::RNG rng(seed);
  for (const auto& [n, sigma] : fills) {
    cv::Mat m(1, n, CV_32FC1);
    rng.fill(m, cv::RNG::NORMAL, 0.0, static_cast<double>(sigma));
    reference.fills.emplace_back(m.ptr<float>(), m.ptr<float>() + n);
  }
  reference.state = rng.state;
  return reference;
}

void expect_the_stream_of(std::uint64_t seed, const std::vector<std::pair<int, float>>& fills) {
  const Reference reference = opencv_fills(seed, fills);
  NormalStream stream(seed);
  for (std::size_t k = 0; k < fills.size(); ++k) {
    std::vector<float> ours(static_cast<std::size_t>(fills[k].first));
    stream.fill(ours.data(), ours.size(), fills[k].second);
    ASSERT_EQ(0, std::memcmp(ours.data(), reference.fills[k].data(), ours.size() * sizeof(float)))
        << "seed " << seed << ", fill " << k << " of " << fills[k].first;
  }
  EXPECT_EQ(reference.state, stream.state()) << "seed " << seed;
}

TEST(NormalStream, ItIsOpenCvsGaussianFillBitForBit) {
  // Lengths that end inside and across the stream's blocks of states, one fill after another
  std::mt19937_64 rng(7);
  for (int trial = 0; trial < 60; ++trial) {
    std::vector<std::pair<int, float>> fills;
    for (int k = 0; k < 3; ++k) fills.emplace_back(1 + static_cast<int>(rng() % 20000), k == 1 ? 1.0f : 2.5f);
    expect_the_stream_of(rng(), fills);
  }
}

TEST(NormalStream, AFramesFieldsAreOpenCvsFromEverySeed) {
  // A 640 x 480 depth field and its colour field: 1.2 million variates, some 900 of them in the tail
  for (const std::uint64_t seed : std::vector<std::uint64_t>{1, 0x9e3779b97f4a7c15}) expect_the_stream_of(seed, {{640 * 480, 1.0f}, {3 * 640 * 480, 2.0f}});
  // The seeds cv::RNG treats apart: 0 (it starts from 2^32 - 1), the fixed point p, and states above p
  for (const std::uint64_t seed : std::vector<std::uint64_t>{0, kGeneratorModulus, kGeneratorModulus + 1, ~std::uint64_t{0}}) {
    expect_the_stream_of(seed, {{5000, 1.0f}, {3000, 3.0f}});
  }
}

TEST(NormalStream, TheVariatesAreStandardNormal) {
  // Mean, variance and the share beyond 3 sigma of 2 million variates, each within 5 standard errors
  NormalStream stream(42);
  std::vector<float> x(2'000'000);
  stream.fill(x.data(), x.size(), 1.0f);
  double sum = 0.0, squares = 0.0;
  std::size_t beyond3 = 0;
  for (const float v : x) {
    sum += v;
    squares += static_cast<double>(v) * v;
    beyond3 += std::abs(v) > 3.0f;
  }
  const double n = static_cast<double>(x.size());
  EXPECT_NEAR(sum / n, 0.0, 5.0 / std::sqrt(n));
  EXPECT_NEAR(squares / n, 1.0, 5.0 * std::sqrt(2.0 / n));
  const double p3 = 0.0026997960632601866;  // P(|X| > 3)
  EXPECT_NEAR(static_cast<double>(beyond3) / n, p3, 5.0 * std::sqrt(p3 * (1.0 - p3) / n));
}

}  // namespace
}  // namespace thorgrasp::physics
