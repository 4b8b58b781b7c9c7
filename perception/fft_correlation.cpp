#include "perception/fft_correlation.hpp"

namespace thorgrasp::perception {

std::vector<cv::Mat> packed_spectra(const cv::Mat& features, cv::Size fft_size) {
  const int channels = features.channels();
  const int pairs = (channels + 1) / 2;
  std::vector<cv::Mat> planes(static_cast<std::size_t>(pairs));
  for (int k = 0; k < pairs; ++k) {
    cv::Mat& plane = planes[static_cast<std::size_t>(k)];
    plane.create(fft_size, CV_32FC2);
    plane.setTo(cv::Scalar::all(0.0));
    const int re = 2 * k, im = 2 * k + 1;
    for (int y = 0; y < features.rows; ++y) {
      const float* f = features.ptr<float>(y);
      float* z = plane.ptr<float>(y);
      for (int x = 0; x < features.cols; ++x, f += channels) {
        z[2 * x] = f[re];
        z[2 * x + 1] = im < channels ? f[im] : 0.0f;
      }
    }
    cv::dft(plane, plane);
  }
  return planes;
}

}  // namespace thorgrasp::perception
