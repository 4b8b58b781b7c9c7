#pragma once
// Standard normal variates in bulk, the very numbers of cv::RNG's Gaussian fill, faster.
//
// cv::RNG is Marsaglia's multiply-with-carry generator, s' = a (s mod 2^32) + floor(s / 2^32) with
// a = 4164903690, and its Gaussian fill turns the generator's 32-bit outputs into N(0, 1) with the
// ziggurat of Marsaglia & Tsang (2000, "The Ziggurat Method for Generating Random Variables"),
// 128 strips. One step of the generator is a dependent 64-bit multiply and add: in cv::RNG a fill
// is one long chain of them beside the ziggurat's tests. The generator is a multiplicative
// congruential one in disguise: s' = a s (mod p) with p = a 2^32 - 1, so the state k steps on is
// a^k s mod p. NormalStream uses that to compute blocks of states in eight independent lanes, then
// runs the ziggurat over them in order (about 20 % faster than cv::RNG here: docs/performance.md,
// session 24). The numbers, their order and the generator's state after them are cv::RNG's (tested
// bit for bit against it): the camera images stay what they were.

#include <array>
#include <cstddef>
#include <cstdint>

namespace thorgrasp::physics {

class NormalStream {
 public:
  /// The stream of cv::RNG(seed) (a seed of 0 starts, as there, from 2^32 - 1).
  explicit NormalStream(std::uint64_t seed);

  /// n variates, each times `scale` (plus 0, as cv::RNG::fill with mean 0 and that deviation).
  void fill(float* out, std::size_t n, float scale);

  /// The generator's state: cv::RNG::state after the same fills.
  std::uint64_t state() const;

 private:
  static constexpr std::size_t kLanes = 8;
  static constexpr std::size_t kLaneSteps = 256;
  static constexpr std::size_t kBlock = kLanes * kLaneSteps;

  /// The next 32-bit output of the generator (and one step on).
  std::uint32_t next() {
    if (position_ == kBlock) refill();
    return static_cast<std::uint32_t>(states_[position_++]);
  }
  void refill();
  /// One variate whose first draw the quick accept rejects, from that draw on.
  float rejected_draw();

  std::uint64_t first_;  ///< the state of the block after the current one
  std::array<std::uint64_t, kBlock> states_{};
  std::size_t position_ = kBlock;  ///< the next state of the block to use
};

}  // namespace thorgrasp::physics
