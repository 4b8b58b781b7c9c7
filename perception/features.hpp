#pragma once
// Dense feature extractors for the Siamese 2D tracker: f_theta of the paper's g = f(T) * f(x).
//
// Representation (all extractors): one cv::Mat of type CV_32FC(n), rows x cols = feature cells,
// channels interleaved (HWC), n <= CV_CN_MAX (512). Feature cell (i, j) is centred on patch pixel
// (stride * j + (stride - 1) / 2, stride * i + (stride - 1) / 2) for the training-free extractor;
// for any extractor the centre cell ((cols - 1) / 2, (rows - 1) / 2) corresponds to the patch centre.

#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <string>

#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// Maps a BGR patch to a dense feature map (see the file comment for the layout).
class FeatureExtractor {
 public:
  virtual ~FeatureExtractor() = default;
  /// Features of a CV_8UC3 BGR patch: CV_32FC(channels()), about patch size / stride_px() cells.
  virtual cv::Mat extract(const cv::Mat& bgr_patch) const = 0;
  /// Patch pixels between neighbouring feature cells.
  virtual int stride_px() const = 0;
  /// Channels of the feature map.
  virtual int channels() const = 0;
};

/// HOG-like oriented-gradient channels plus Lab colour channels on cells of cell_size_px.
/// Channels: orientation_bins gradient channels (unsigned orientation, magnitudes soft-binned in
/// orientation and pooled with bilinear spatial weights, divided by the 3x3-cell gradient energy,
/// clipped), then L, a, b of the cell's mean colour ((L - 50) / 50, a / 64, b / 64, times colour_weight).
class GradientColourFeatures final : public FeatureExtractor {
 public:
  explicit GradientColourFeatures(GradientColourConfig config = {});
  cv::Mat extract(const cv::Mat& bgr_patch) const override;
  int stride_px() const override { return config_.cell_size_px; }
  int channels() const override { return config_.orientation_bins + 3; }
  const GradientColourConfig& config() const { return config_; }

 private:
  GradientColourConfig config_;
};

/// Builds what the first conversion of GradientColourFeatures::extract would otherwise build: OpenCV
/// makes its BGR-to-Lab tables at the first such conversion of the process (about 0.1 s here). A
/// caller may run this ahead, on another thread, to have that done while it starts up; not at the
/// same time as an extract (the tables are made without a lock).
void prepare_colour_conversion();

/// Settings of an ONNX backbone.
struct OnnxBackboneConfig {
  std::filesystem::path model_file;          ///< the .onnx network (input NCHW, output NCHW)
  cv::Size input_size{0, 0};                 ///< patches are resized to this; (0, 0): fed at their own size
                                             ///< (keep (0, 0) for SiameseTracker: its template and search
                                             ///< crops differ in size and stride_px is in patch pixels)
  cv::Scalar mean{0.0, 0.0, 0.0};            ///< subtracted per channel, in network channel order
  cv::Scalar scale{1.0, 1.0, 1.0};           ///< multiplies each channel after the mean subtraction
  bool swap_rb = true;                       ///< BGR patch -> RGB network input
  int stride_px = 8;                         ///< patch pixels per output cell (the network's total stride)
  cv::Size probe_size{64, 64};               ///< input of the probe pass that finds the channel count
                                             ///< (used when input_size is (0, 0))
  std::string output_name;                   ///< layer to read; empty: the network's output
};

/// A learned feature extractor run with OpenCV dnn (CPU). Pixel values enter as 0..255 bytes,
/// then (value - mean) * scale per channel. Not thread-safe: one instance per thread.
class OnnxBackbone final : public FeatureExtractor {
 public:
  /// Loads and probes the network; throws std::runtime_error naming the file if it cannot.
  explicit OnnxBackbone(OnnxBackboneConfig config);
  ~OnnxBackbone() override;
  OnnxBackbone(const OnnxBackbone&) = delete;
  OnnxBackbone& operator=(const OnnxBackbone&) = delete;
  cv::Mat extract(const cv::Mat& bgr_patch) const override;
  int stride_px() const override { return config_.stride_px; }
  int channels() const override { return channels_; }

 private:
  struct Network;  ///< the cv::dnn network (kept out of this header)
  OnnxBackboneConfig config_;
  std::unique_ptr<Network> network_;
  int channels_ = 0;
};

}  // namespace thorgrasp::perception
