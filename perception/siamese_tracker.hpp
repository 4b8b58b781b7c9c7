#pragma once
// Siamese 2D tracker with the THOR template memory: g(T, x) = f(T) * f(x) for every THOR template.
//
// Each frame crops one search region around the last box (or a prior box), extracts its features
// and resamples them for the other search scales (an approximate feature pyramid). Every distinct
// THOR template is cross-correlated with every scale's features in the Fourier domain (cv::dft,
// channels packed in pairs), and the correlation becomes a weighted normalised cross-correlation
// (NCC in -1..1; the score is its value clamped to 0..1). The template weights cover the target
// box (the context is masked out), so the score measures the target's appearance only. A cosine
// window and a scale penalty pick the peak; the peak is refined to sub-cell precision on the
// band-limited interpolation of the correlation; the scale is interpolated between the tried
// scales on the initial template T_l1. Every st_update_interval_frames frames a confident crop is
// offered to THOR.

#include <cstdint>
#include <memory>
#include <optional>
#include <opencv2/core.hpp>
#include <unordered_map>
#include <utility>
#include <vector>

#include "perception/features.hpp"
#include "perception/thor_memory.hpp"
#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// The tracker's answer for one frame.
struct SiameseResult {
  cv::Rect2d box;           ///< target box in image pixels (x, y of the top-left corner)
  double score = 0.0;       ///< NCC of the best template at the peak, clamped to 0..1
  int template_index = -1;  ///< slot of the best template within its module
  bool from_ltm = false;    ///< the best template lies in the LTM (else the STM)
};

/// SiamFC-style tracker over any FeatureExtractor, with THOR's LTM + STM as its templates.
class SiameseTracker {
 public:
  SiameseTracker(SiameseConfig config, ThorConfig thor, std::unique_ptr<FeatureExtractor> features);

  /// Starts on a CV_8UC3 BGR frame with the target's box (pixels); fills THOR with its template.
  void initialize(const cv::Mat& bgr, const cv::Rect2d& box);
  /// Tracks into the next frame, searching around the last box, or around `prior_box` (which then
  /// also replaces the last box's size) when given. With score < score_threshold the box is not
  /// moved (the result's box is the previous or prior box) and THOR is not updated.
  /// THOR's frame count advances on every call; the frame that falls due is offered only when
  /// score >= update_score_threshold.
  SiameseResult track(const cv::Mat& bgr, const std::optional<cv::Rect2d>& prior_box = std::nullopt);
  /// Searches the whole frame with the LTM templates at the current box size (one scale); if the
  /// score reaches score_threshold the box moves there (re-acquisition). THOR is not updated.
  SiameseResult redetect(const cv::Mat& bgr);

  const ThorMemory& memory() const { return memory_; }
  const SiameseConfig& config() const { return config_; }
  /// Moves the box (pixels) where another sensor found the target; the templates stay.
  void move_to(const cv::Rect2d& box);
  /// The current box (pixels).
  cv::Rect2d box() const;

 private:
  /// Spectra of one template's weighted zero-mean features at one FFT size.
  struct TemplateSpectra {
    std::vector<cv::Mat> planes;  ///< CV_32FC2 spectra of the channels packed in pairs (re, im)
    double norm = 0.0;            ///< sqrt(sum w t~^2): weighted norm of the zero-mean template
  };
  /// Search features prepared for correlation.
  struct SearchSpectra {
    std::vector<cv::Mat> planes;  ///< CV_32FC2 spectra of the channels packed in pairs (re, im)
    cv::Mat window_norm;          ///< CV_32F: sqrt(sum w (s - mean_w)^2) under every template placement
  };

  cv::Mat crop(const cv::Mat& bgr, const cv::Point2d& centre_px, double side_px, int out_px) const;
  double exemplar_side_px(const cv::Size2d& size_px) const;
  cv::Mat make_template(const cv::Mat& bgr, const cv::Point2d& centre_px, const cv::Size2d& size_px) const;
  TemplateSpectra template_spectra(const cv::Mat& weighted_features, cv::Size fft_size) const;
  SearchSpectra search_spectra(const cv::Mat& features, cv::Size fft_size);
  static cv::Mat correlate(const SearchSpectra& search, const TemplateSpectra& temp, cv::Mat& cross);
  void refresh_spectra_cache();
  SiameseResult slot_of(std::uint64_t id, double score) const;

  /// A rectangle of template cells and its weight; the template weights are a sum of these.
  struct WeightBox {
    cv::Rect cells;
    double weight = 0.0;
  };

  SiameseConfig config_;
  std::unique_ptr<FeatureExtractor> features_;
  ThorMemory memory_;
  cv::Point2d centre_px_;                 ///< box centre (image pixels)
  cv::Size2d size_px_;                    ///< box size (image pixels)
  cv::Size2d initial_size_px_;            ///< the box size initialize() was given (clamped as size_px_)
  cv::Size template_cells_, search_cells_, fft_size_;
  cv::Mat weights_;                       ///< CV_32F per template cell: 1 inside the box, context_weight outside
  double weight_sum_ = 0.0;               ///< sum of weights_
  std::vector<WeightBox> weight_boxes_;   ///< weights_ as a sum of rectangles
  std::vector<double> integral_scratch_;  ///< reused buffer: integral images of the search features
  cv::Mat cosine_window_;                 ///< CV_32F over the response map
  std::unordered_map<std::uint64_t, TemplateSpectra> spectra_;           ///< per template id, at fft_size_
  std::unordered_map<std::uint64_t, TemplateSpectra> redetect_spectra_;  ///< LTM templates, at redetect_fft_size_
  cv::Size redetect_fft_size_;
};

}  // namespace thorgrasp::perception
