#include "physics/normal_stream.hpp"

#include <algorithm>
#include <cfloat>
#include <cmath>

namespace thorgrasp::physics {

namespace {

constexpr std::uint64_t kMultiplier = 4164903690u;                  // a, cv::RNG's CV_RNG_COEFF
constexpr std::uint64_t kModulus = (kMultiplier << 32) - 1;         // p = a 2^32 - 1
constexpr std::uint64_t kZeroSeedState = 0xffffffffu;               // what cv::RNG(0) starts from
constexpr float kInverse32 = 2.3283064365386962890625e-10f;         // 2^-32: a draw to [0, 1)
constexpr float kTailStart = 3.442620f;                             // r, where the base strip's tail begins

/// One step of the multiply-with-carry generator.
inline std::uint64_t step(std::uint64_t s) {
  return static_cast<std::uint64_t>(static_cast<std::uint32_t>(s)) * kMultiplier + (s >> 32);
}

__extension__ typedef unsigned __int128 Uint128;

std::uint64_t multiply_mod(std::uint64_t x, std::uint64_t y) {
  return static_cast<std::uint64_t>(static_cast<Uint128>(x) * y % kModulus);
}

/// a^e mod p.
std::uint64_t power_mod(std::uint64_t e) {
  std::uint64_t result = 1, base = kMultiplier;
  for (; e != 0; e >>= 1, base = multiply_mod(base, base)) {
    if (e & 1) result = multiply_mod(result, base);
  }
  return result;
}

/// The ziggurat's 128 strips (Marsaglia & Tsang 2000, section 4, with their constants for the
/// normal density: the rightmost strip's x, r = 3.442619855899, and each strip's area
/// v = 9.91256303526217e-3): kn compares a signed 32-bit draw for the strip's quick accept, wn
/// scales it to x, fn is the density at the strips' edges.
struct Ziggurat {
  std::array<std::uint32_t, 128> kn{};
  std::array<float, 128> wn{}, fn{};

  Ziggurat() {
    const double m1 = 2147483648.0;  // 2^31
    const double v = 9.91256303526217e-3;
    double d = 3.442619855899, t = d;
    const double q = v / std::exp(-0.5 * d * d);
    kn[0] = static_cast<std::uint32_t>((d / q) * m1);
    kn[1] = 0;
    wn[0] = static_cast<float>(q / m1);
    wn[127] = static_cast<float>(d / m1);
    fn[0] = 1.0f;
    fn[127] = static_cast<float>(std::exp(-0.5 * d * d));
    for (int i = 126; i >= 1; --i) {
      d = std::sqrt(-2.0 * std::log(v / d + std::exp(-0.5 * d * d)));
      kn[i + 1] = static_cast<std::uint32_t>((d / t) * m1);
      t = d;
      fn[i] = static_cast<float>(std::exp(-0.5 * d * d));
      wn[i] = static_cast<float>(d / m1);
    }
  }
};

const Ziggurat& ziggurat() {
  static const Ziggurat tables;
  return tables;
}

}  // namespace

NormalStream::NormalStream(std::uint64_t seed) : first_(seed != 0 ? seed : kZeroSeedState) {}

std::uint64_t NormalStream::state() const {
  return position_ == kBlock ? first_ : states_[position_];
}

// The block's states in their order of use; lane j computes steps j kLaneSteps .. (j + 1) kLaneSteps - 1,
// the lanes side by side.
void NormalStream::refill() {
  static const std::array<std::uint64_t, kLanes> jumps = [] {
    std::array<std::uint64_t, kLanes> a{};
    for (std::size_t j = 0; j < kLanes; ++j) a[j] = power_mod(j * kLaneSteps);
    return a;
  }();
  std::array<std::uint64_t, kLanes> lane{};
  lane[0] = first_;  // as it is: a state straight from a seed may lie above p
  if (first_ % kModulus == 0) {
    // The generator's fixed point (a seed of p): every state is p, which the jumps (mod p) miss
    for (std::size_t j = 1; j < kLanes; ++j) lane[j] = first_;
  } else {
    // After one step every state lies in [1, p - 1], where it is a^k s mod p
    for (std::size_t j = 1; j < kLanes; ++j) lane[j] = multiply_mod(first_ % kModulus, jumps[j]);
  }
  for (std::size_t t = 0; t < kLaneSteps; ++t) {
    for (std::size_t j = 0; j < kLanes; ++j) {
      states_[j * kLaneSteps + t] = lane[j];
      lane[j] = step(lane[j]);
    }
  }
  first_ = lane[kLanes - 1];
  position_ = 0;
}

void NormalStream::fill(float* out, std::size_t n, float scale) {
  const Ziggurat& z = ziggurat();
  std::size_t i = 0;
  while (i < n) {
    if (position_ == kBlock) refill();
    // Straight from the block while it holds the two draws a strip's test takes (the quick
    // accept one, the wedge two); the tail, and a test across the block's end, take the whole
    // way (rejected_draw)
    std::size_t p = position_;
    for (;;) {
      // A run of quick accepts (inside the strip's rectangle: most draws end there), one counter
      if (p + 1 >= kBlock) break;
      const std::size_t m = std::min(n - i, kBlock - 1 - p);
      const std::uint64_t* states = &states_[p];
      float* run = out + i;
      std::size_t k = 0;
      for (; k < m; ++k) {
        const auto hz = static_cast<std::int32_t>(states[k]);
        const int iz = hz & 127;
        const std::uint32_t magnitude = hz < 0 ? 0u - static_cast<std::uint32_t>(hz) : static_cast<std::uint32_t>(hz);
        if (magnitude >= z.kn[iz]) break;
        run[k] = static_cast<float>(hz) * z.wn[iz] * scale + 0.0f;
      }
      i += k;
      p += k;
      if (k == m) break;  // the fill is done or the block nearly used
      // The wedge of strip iz: accepted under the density, else the sample begins again
      const auto hz = static_cast<std::int32_t>(states_[p]);
      const int iz = hz & 127;
      if (iz == 0) break;
      const float x = static_cast<float>(hz) * z.wn[iz];
      const float y = static_cast<float>(static_cast<std::uint32_t>(states_[p + 1])) * kInverse32;
      p += 2;
      if (z.fn[iz] + y * (z.fn[iz - 1] - z.fn[iz]) < std::exp(-0.5 * x * x)) out[i++] = x * scale + 0.0f;
    }
    position_ = p;
    if (i < n && position_ < kBlock) out[i++] = rejected_draw() * scale + 0.0f;
  }
}

float NormalStream::rejected_draw() {
  const Ziggurat& z = ziggurat();
  for (;;) {
    const auto hz = static_cast<std::int32_t>(next());
    const int iz = hz & 127;
    float x = static_cast<float>(hz) * z.wn[iz];
    const std::uint32_t magnitude = hz < 0 ? 0u - static_cast<std::uint32_t>(hz) : static_cast<std::uint32_t>(hz);
    if (magnitude < z.kn[iz]) return x;  // inside the strip's rectangle: most draws end here
    if (iz == 0) {
      // The base strip's tail beyond r, by Marsaglia's exponential rejection
      float y;
      do {
        x = static_cast<float>(next()) * kInverse32;
        y = static_cast<float>(next()) * kInverse32;
        x = static_cast<float>(-std::log(x + FLT_MIN) * 0.2904764);  // 0.2904764 = 1 / r
        y = -std::log(y + FLT_MIN);
      } while (y + y < x * x);
      return hz > 0 ? kTailStart + x : -kTailStart - x;
    }
    // The wedge of strip iz: accept under the density
    const float y = static_cast<float>(next()) * kInverse32;
    if (z.fn[iz] + y * (z.fn[iz - 1] - z.fn[iz]) < std::exp(-0.5 * x * x)) return x;
  }
}

}  // namespace thorgrasp::physics
