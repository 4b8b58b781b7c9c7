#include "perception/features.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace thorgrasp::perception {

namespace {

constexpr int kStripRows = 16;  // rows of gradients computed at once (keeps temporaries small)

// Bilinear pooling of a pixel onto cell centres: the lower of its two nearest cells, and the upper's weight
struct CellWeight {
  int lower = 0;
  float upper_weight = 0.0f;
};

// Pooling weights of every pixel along one axis (cell centres at cell * i + (cell - 1) / 2)
std::vector<CellWeight> cell_weights(int pixels, int cell_size_px) {
  std::vector<CellWeight> w(static_cast<std::size_t>(pixels));
  for (int p = 0; p < pixels; ++p) {
    const double f = (p + 0.5) / cell_size_px - 0.5;
    const double lower = std::floor(f);
    w[static_cast<std::size_t>(p)] = {static_cast<int>(lower), static_cast<float>(f - lower)};
  }
  return w;
}

// h[i] += w * r[i] over two distinct buffers
void add_scaled(float* __restrict h, const float* __restrict r, float w, std::size_t n) {
  for (std::size_t i = 0; i < n; ++i) h[i] += w * r[i];
}

}  // namespace

GradientColourFeatures::GradientColourFeatures(GradientColourConfig config) : config_(config) {
  if (config_.cell_size_px < 1 || config_.orientation_bins < 2 || config_.orientation_bins + 3 > CV_CN_MAX) {
    throw std::invalid_argument("GradientColourFeatures: cell_size_px must be >= 1 and orientation_bins in 2.." +
                                std::to_string(CV_CN_MAX - 3));
  }
}

void prepare_colour_conversion() {
  // The conversion extract() makes, on one pixel
  const cv::Mat bgr(1, 1, CV_32FC3, cv::Scalar::all(0.5));
  cv::Mat lab;
  cv::cvtColor(bgr, lab, cv::COLOR_BGR2Lab);
}

cv::Mat GradientColourFeatures::extract(const cv::Mat& bgr_patch) const {
  if (bgr_patch.type() != CV_8UC3) throw std::invalid_argument("GradientColourFeatures: patch must be CV_8UC3");
  const int cell = config_.cell_size_px;
  const int bins = config_.orientation_bins;
  const int channels = bins + 3;
  const int cells_x = bgr_patch.cols / cell;
  const int cells_y = bgr_patch.rows / cell;
  if (cells_x < 1 || cells_y < 1) throw std::invalid_argument("GradientColourFeatures: patch smaller than a cell");

  // Grey levels; gradients are computed in strips of rows (small buffers, no full-size temporaries)
  cv::Mat grey;
  cv::cvtColor(bgr_patch, grey, cv::COLOR_BGR2GRAY);
  const int width = bgr_patch.cols;
  const int strip_rows = std::min(kStripRows, bgr_patch.rows);
  cv::Mat grad_x(strip_rows, width, CV_32F), grad_y(strip_rows, width, CV_32F);
  cv::Mat magnitude(strip_rows, width, CV_32F), angle_rad(strip_rows, width, CV_32F);

  // Pool soft-binned gradient magnitudes onto cells with bilinear spatial weights: first along x
  // into a row buffer, then the row buffer into the two nearest cell rows
  const std::vector<CellWeight> wx = cell_weights(bgr_patch.cols, cell);
  const std::vector<CellWeight> wy = cell_weights(bgr_patch.rows, cell);
  const std::size_t row_len = static_cast<std::size_t>(cells_x) * bins;
  std::vector<float> histogram(row_len * static_cast<std::size_t>(cells_y), 0.0f);
  std::vector<float> row(row_len);
  std::vector<int> bin_lower(static_cast<std::size_t>(width));
  std::vector<float> bin_upper_weight(static_cast<std::size_t>(width));
  const float bins_per_rad = static_cast<float>(bins / std::numbers::pi);
  for (int y0 = 0; y0 < bgr_patch.rows; y0 += strip_rows) {
    // Central differences ([-1 0 1], mirrored at the border) of a strip, then magnitude and angle
    const int rows = std::min(strip_rows, bgr_patch.rows - y0);
    for (int r = 0; r < rows; ++r) {
      const int y = y0 + r;
      const uchar* g = grey.ptr<uchar>(y);
      const uchar* g_up = grey.ptr<uchar>(y > 0 ? y - 1 : std::min(1, grey.rows - 1));
      const uchar* g_down = grey.ptr<uchar>(y + 1 < grey.rows ? y + 1 : std::max(0, grey.rows - 2));
      float* gx = grad_x.ptr<float>(r);
      float* gy = grad_y.ptr<float>(r);
      for (int x = 1; x + 1 < width; ++x) gx[x] = static_cast<float>(g[x + 1] - g[x - 1]);
      gx[0] = 0.0f;  // mirrored border: g[-1] = g[1]
      gx[width - 1] = 0.0f;
      for (int x = 0; x < width; ++x) gy[x] = static_cast<float>(g_down[x] - g_up[x]);
    }
    const cv::Rect strip(0, 0, width, rows);
    cv::Mat mag_strip = magnitude(strip), ang_strip = angle_rad(strip);
    cv::cartToPolar(grad_x(strip), grad_y(strip), mag_strip, ang_strip);

    for (int r = 0; r < rows; ++r) {
      const int y = y0 + r;
      const float* mag_row = magnitude.ptr<float>(r);
      const float* ang_row = angle_rad.ptr<float>(r);

      // Orientation bins: unsigned angle (mod 180 deg), bin centres at (b + 0.5) * 180 / bins deg;
      // angle in [0, 2 pi) gives bin_f in [-0.5, 2 bins - 0.5), floor taken as trunc(bin_f + 1) - 1
      for (int x = 0; x < width; ++x) {
        const float bin_f = ang_row[x] * bins_per_rad - 0.5f;
        const int lower = static_cast<int>(bin_f + 1.0f) - 1;
        bin_upper_weight[static_cast<std::size_t>(x)] = bin_f - static_cast<float>(lower);
        bin_lower[static_cast<std::size_t>(x)] = (lower + bins) % bins;
      }

      // Along x: each pixel into its two orientation bins of its two nearest cells
      std::fill(row.begin(), row.end(), 0.0f);
      for (int x = 0; x < width; ++x) {
        const int bin0 = bin_lower[static_cast<std::size_t>(x)];
        const int bin1 = bin0 + 1 == bins ? 0 : bin0 + 1;
        const float bin_w1 = bin_upper_weight[static_cast<std::size_t>(x)];
        const CellWeight rx = wx[static_cast<std::size_t>(x)];
        const float m_upper = mag_row[x] * rx.upper_weight;
        const float m_lower = mag_row[x] - m_upper;
        if (rx.lower >= 0) {
          float* h = row.data() + static_cast<std::ptrdiff_t>(rx.lower) * bins;
          h[bin0] += m_lower * (1.0f - bin_w1);
          h[bin1] += m_lower * bin_w1;
        }
        if (rx.lower + 1 < cells_x) {
          float* h = row.data() + static_cast<std::ptrdiff_t>(rx.lower + 1) * bins;
          h[bin0] += m_upper * (1.0f - bin_w1);
          h[bin1] += m_upper * bin_w1;
        }
      }

      // Along y: the row into its two nearest cell rows
      const CellWeight ry = wy[static_cast<std::size_t>(y)];
      if (ry.lower >= 0) {
        add_scaled(histogram.data() + static_cast<std::size_t>(ry.lower) * row_len, row.data(),
                   1.0f - ry.upper_weight, row_len);
      }
      if (ry.lower + 1 < cells_y) {
        add_scaled(histogram.data() + static_cast<std::size_t>(ry.lower + 1) * row_len, row.data(),
                   ry.upper_weight, row_len);
      }
    }
  }

  // Colour: mean BGR of each cell (box pooling), then Lab
  cv::Mat cell_bgr(cells_y, cells_x, CV_32FC3, cv::Scalar::all(0.0));
  const float inv_area = 1.0f / static_cast<float>(255 * cell * cell);
  for (int y = 0; y < cells_y * cell; ++y) {
    const uchar* p = bgr_patch.ptr<uchar>(y);
    float* sums = cell_bgr.ptr<float>(y / cell);
    for (int cx = 0; cx < cells_x; ++cx, sums += 3) {
      int b = 0, g = 0, r = 0;
      for (int i = 0; i < cell; ++i, p += 3) {
        b += p[0];
        g += p[1];
        r += p[2];
      }
      sums[0] += static_cast<float>(b) * inv_area;
      sums[1] += static_cast<float>(g) * inv_area;
      sums[2] += static_cast<float>(r) * inv_area;
    }
  }
  cv::Mat cell_lab;
  cv::cvtColor(cell_bgr, cell_lab, cv::COLOR_BGR2Lab);

  // Gradient energy per cell, averaged over 3x3 cells: the contrast normaliser
  cv::Mat energy(cells_y, cells_x, CV_32F);
  for (int cy = 0; cy < cells_y; ++cy) {
    const float* h = histogram.data() + static_cast<std::size_t>(cy) * row_len;
    float* e = energy.ptr<float>(cy);
    for (int cx = 0; cx < cells_x; ++cx, h += bins) {
      float sum = 0.0f;
      for (int b = 0; b < bins; ++b) sum += h[b] * h[b];
      e[cx] = sum;
    }
  }
  cv::Mat block_energy;
  cv::boxFilter(energy, block_energy, CV_32F, cv::Size(3, 3), cv::Point(-1, -1), true, cv::BORDER_REPLICATE);

  // Output: gradient channels over the block energy (clipped), then L, a, b mapped to about [-1, 1]
  const float floor_h = static_cast<float>(config_.gradient_noise_floor * cell * cell);
  const float clip = static_cast<float>(config_.gradient_clip);
  const float cw = static_cast<float>(config_.colour_weight);
  cv::Mat features(cells_y, cells_x, CV_32FC(channels));
  for (int cy = 0; cy < cells_y; ++cy) {
    float* f = features.ptr<float>(cy);
    const float* h = histogram.data() + static_cast<std::size_t>(cy) * row_len;
    const float* be = block_energy.ptr<float>(cy);
    const cv::Vec3f* lab = cell_lab.ptr<cv::Vec3f>(cy);
    for (int cx = 0; cx < cells_x; ++cx, f += channels, h += bins) {
      const float inv_norm = 1.0f / std::sqrt(be[cx] + floor_h * floor_h);
      for (int b = 0; b < bins; ++b) f[b] = std::min(h[b] * inv_norm, clip);
      f[bins] = cw * (lab[cx][0] - 50.0f) / 50.0f;
      f[bins + 1] = cw * lab[cx][1] / 64.0f;
      f[bins + 2] = cw * lab[cx][2] / 64.0f;
    }
  }

  // Anti-aliasing across cells: [1 2 1] / 4 in x and y, so that responses vary smoothly with sub-cell shifts
  if (config_.smooth_cells) {
    const cv::Mat kernel = (cv::Mat_<float>(1, 3) << 0.25f, 0.5f, 0.25f);
    cv::sepFilter2D(features, features, -1, kernel, kernel, cv::Point(-1, -1), 0.0, cv::BORDER_REPLICATE);
  }
  return features;
}

struct OnnxBackbone::Network {
  cv::dnn::Net net;  ///< forward() is non-const in OpenCV
};

OnnxBackbone::~OnnxBackbone() = default;

OnnxBackbone::OnnxBackbone(OnnxBackboneConfig config)
    : config_(std::move(config)), network_(std::make_unique<Network>()) {
  const std::string file = config_.model_file.string();
  // Load the network
  try {
    network_->net = cv::dnn::readNetFromONNX(file);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("OnnxBackbone: cannot load '" + file + "': " + e.what());
  }
  cv::dnn::Net& net = network_->net;
  if (net.empty()) throw std::runtime_error("OnnxBackbone: cannot load '" + file + "': empty network");
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  if (config_.stride_px < 1) throw std::runtime_error("OnnxBackbone: '" + file + "': stride_px must be >= 1");

  // Probe pass on a grey patch: checks that the network runs and finds its channel count
  const cv::Size probe = config_.input_size.area() > 0 ? config_.input_size : config_.probe_size;
  try {
    channels_ = extract(cv::Mat(probe, CV_8UC3, cv::Scalar::all(128))).channels();
  } catch (const std::exception& e) {
    throw std::runtime_error("OnnxBackbone: '" + file + "' does not run on a " + std::to_string(probe.width) + "x" +
                             std::to_string(probe.height) + " input: " + e.what());
  }
}

cv::Mat OnnxBackbone::extract(const cv::Mat& bgr_patch) const {
  if (bgr_patch.type() != CV_8UC3) throw std::invalid_argument("OnnxBackbone: patch must be CV_8UC3");

  // Resize, reorder and normalise the patch: (value - mean) * scale per channel
  cv::Mat image = bgr_patch;
  if (config_.input_size.area() > 0 && image.size() != config_.input_size) {
    cv::resize(bgr_patch, image, config_.input_size, 0.0, 0.0, cv::INTER_LINEAR);
  }
  cv::Mat rgb;
  if (config_.swap_rb) {
    cv::cvtColor(image, rgb, cv::COLOR_BGR2RGB);
  } else {
    rgb = image;
  }
  cv::Mat input;
  rgb.convertTo(input, CV_32FC3);
  cv::subtract(input, config_.mean, input);
  cv::multiply(input, config_.scale, input);

  // Run the network
  cv::dnn::Net& net = network_->net;
  net.setInput(cv::dnn::blobFromImage(input));
  const cv::Mat blob = config_.output_name.empty() ? net.forward() : net.forward(config_.output_name);
  if (blob.dims != 4 || blob.size[0] != 1) throw std::runtime_error("OnnxBackbone: output is not a 1xCxHxW blob");
  const int channels = blob.size[1];
  const int rows = blob.size[2];
  const int cols = blob.size[3];
  if (channels > CV_CN_MAX) {
    throw std::runtime_error("OnnxBackbone: " + std::to_string(channels) + " output channels exceed CV_CN_MAX");
  }

  // NCHW blob -> HxW CV_32FC(C)
  std::vector<cv::Mat> planes;
  planes.reserve(static_cast<std::size_t>(channels));
  const float* data = blob.ptr<float>();
  for (int c = 0; c < channels; ++c) {
    planes.emplace_back(rows, cols, CV_32F, const_cast<float*>(data + static_cast<std::ptrdiff_t>(c) * rows * cols));
  }
  cv::Mat features;
  cv::merge(planes, features);
  return features;
}

}  // namespace thorgrasp::perception
