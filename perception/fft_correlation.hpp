#pragma once
// The Siamese tracker's correlation in the Fourier domain (perception/siamese_tracker.cpp): feature
// maps with their channels packed in complex pairs, so that one spectrum product per pair sums the
// per-channel correlations.

#include <opencv2/core.hpp>
#include <vector>

namespace thorgrasp::perception {

/// Guards the NCC denominator on flat (featureless) windows.
inline constexpr double kNccEpsilon = 1e-6;

/// Spectra of a CV_32FC(n) feature map with its channels packed in pairs: plane k holds channel
/// 2k as the real and channel 2k + 1 as the imaginary part, zero-padded (bottom/right) to
/// `fft_size`. For two such packings S, T: Re IDFT(sum_k S_k conj(T_k)) = sum_c corr(t_c, s_c)
/// (the cross terms are imaginary).
std::vector<cv::Mat> packed_spectra(const cv::Mat& features, cv::Size fft_size);

}  // namespace thorgrasp::perception
