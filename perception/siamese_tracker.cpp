#include "perception/siamese_tracker.hpp"

#include "perception/fft_correlation.hpp"
#include "perception/peak_refinement.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <utility>
#include <vector>

namespace thorgrasp::perception {

namespace {

constexpr double kRefineRangeCells = 0.75;  // sub-cell search around the integer peak (cells)
constexpr int kRefineStepsPerCell = 16;     // grid of the sub-cell search, then a parabola

// Hann window over a response map, never zero at the border
cv::Mat cosine_window(cv::Size size) {
  cv::Mat window(size, CV_32F);
  for (int v = 0; v < size.height; ++v) {
    const double wv = 0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * (v + 1) / (size.height + 1));
    for (int u = 0; u < size.width; ++u) {
      const double wu = 0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * (u + 1) / (size.width + 1));
      window.at<float>(v, u) = static_cast<float>(wu * wv);
    }
  }
  return window;
}

// Template weight profile along one axis: 1 within half_px of the centre, 0 beyond, linear over one cell
std::vector<double> ramp_profile(int cells, double half_px, double stride_px) {
  std::vector<double> w(static_cast<std::size_t>(cells));
  for (int i = 0; i < cells; ++i) {
    const double distance_px = stride_px * std::abs(i - 0.5 * (cells - 1));
    w[static_cast<std::size_t>(i)] = std::clamp(0.5 + (half_px - distance_px) / stride_px, 0.0, 1.0);
  }
  return w;
}

// A symmetric, centre-peaked profile as a sum of weighted intervals: its level sets
std::vector<std::pair<cv::Range, double>> level_intervals(const std::vector<double>& profile) {
  std::vector<double> levels(profile);
  std::sort(levels.begin(), levels.end());
  levels.erase(std::unique(levels.begin(), levels.end()), levels.end());
  std::vector<std::pair<cv::Range, double>> intervals;
  double below = 0.0;
  for (const double level : levels) {
    if (level <= 0.0) continue;
    int first = -1, last = -1;
    for (int i = 0; i < static_cast<int>(profile.size()); ++i) {
      if (profile[static_cast<std::size_t>(i)] >= level) {
        if (first < 0) first = i;
        last = i;
      }
    }
    intervals.emplace_back(cv::Range(first, last + 1), level - below);
    below = level;
  }
  return intervals;
}

// Features of a search crop `factor` times larger about the centre, resampled (bilinear, edges
// replicated) from those of the crop at factor 1: an approximate feature pyramid
cv::Mat resample_features(const cv::Mat& features, double factor) {
  const int channels = features.channels();
  cv::Mat out(features.size(), features.type());
  const double cx = 0.5 * (features.cols - 1), cy = 0.5 * (features.rows - 1);
  for (int y = 0; y < out.rows; ++y) {
    const double sy = std::clamp(cy + factor * (y - cy), 0.0, features.rows - 1.0);
    const int y0 = std::min(static_cast<int>(sy), features.rows - 1), y1 = std::min(y0 + 1, features.rows - 1);
    const float fy = static_cast<float>(sy - y0);
    const float* r0 = features.ptr<float>(y0);
    const float* r1 = features.ptr<float>(y1);
    float* o = out.ptr<float>(y);
    for (int x = 0; x < out.cols; ++x, o += channels) {
      const double sx = std::clamp(cx + factor * (x - cx), 0.0, features.cols - 1.0);
      const int x0 = std::min(static_cast<int>(sx), features.cols - 1), x1 = std::min(x0 + 1, features.cols - 1);
      const float fx = static_cast<float>(sx - x0);
      const float w00 = (1 - fx) * (1 - fy), w01 = fx * (1 - fy), w10 = (1 - fx) * fy, w11 = fx * fy;
      for (int c = 0; c < channels; ++c) {
        o[c] = w00 * r0[x0 * channels + c] + w01 * r0[x1 * channels + c] + w10 * r1[x0 * channels + c] +
               w11 * r1[x1 * channels + c];
      }
    }
  }
  return out;
}

// Ids of the distinct templates held in the given slots, in slot order
void append_unique_ids(const std::vector<ThorTemplate>& slots, std::vector<std::uint64_t>& ids) {
  for (const ThorTemplate& t : slots) {
    if (std::find(ids.begin(), ids.end(), t.id) == ids.end()) ids.push_back(t.id);
  }
}

// The stored template with this id (LTM first), nullptr if THOR holds none
const ThorTemplate* find_template(const ThorMemory& memory, std::uint64_t id) {
  for (const auto* module : {&memory.long_term(), &memory.short_term()}) {
    for (const ThorTemplate& t : *module) {
      if (t.id == id) return &t;
    }
  }
  return nullptr;
}

}  // namespace

SiameseTracker::SiameseTracker(SiameseConfig config, ThorConfig thor, std::unique_ptr<FeatureExtractor> features)
    : config_(std::move(config)), features_(std::move(features)), memory_(thor) {
  if (!features_) throw std::invalid_argument("SiameseTracker: no feature extractor");
  if (config_.template_size_px < features_->stride_px() || config_.search_size_px < config_.template_size_px) {
    throw std::invalid_argument("SiameseTracker: need stride <= template_size_px <= search_size_px");
  }
  if (config_.scales.empty()) throw std::invalid_argument("SiameseTracker: scales must not be empty");
  for (const double scale : config_.scales) {
    if (!(scale > 0.0)) throw std::invalid_argument("SiameseTracker: scales must be positive");
  }
  std::sort(config_.scales.begin(), config_.scales.end());
}

void SiameseTracker::move_to(const cv::Rect2d& box) {
  centre_px_ = {box.x + 0.5 * box.width, box.y + 0.5 * box.height};
  size_px_ = box.size();
}

cv::Rect2d SiameseTracker::box() const {
  return {centre_px_.x - 0.5 * size_px_.width, centre_px_.y - 0.5 * size_px_.height, size_px_.width,
          size_px_.height};
}

double SiameseTracker::exemplar_side_px(const cv::Size2d& size_px) const {
  const double p = config_.context_amount * (size_px.width + size_px.height);
  return std::sqrt((size_px.width + p) * (size_px.height + p));
}

cv::Mat SiameseTracker::crop(const cv::Mat& bgr, const cv::Point2d& centre_px, double side_px, int out_px) const {
  // Crop pixel q (centres at integers) sees image point p = centre + (q - (out - 1) / 2) / a
  const double a = out_px / side_px;
  const cv::Rect image_rect(0, 0, bgr.cols, bgr.rows);
  const double half = 0.5 * side_px;
  const cv::Rect needed(static_cast<int>(std::floor(centre_px.x - half)) - 1,
                        static_cast<int>(std::floor(centre_px.y - half)) - 1, static_cast<int>(std::ceil(side_px)) + 3,
                        static_cast<int>(std::ceil(side_px)) + 3);

  // Outside the image: fill with the mean colour of the visible part
  cv::Scalar fill = cv::Scalar::all(0.0);
  const cv::Rect visible = needed & image_rect;
  if (visible != needed && visible.area() > 0) fill = cv::mean(bgr(visible));

  // Downscaling by 1.5 or more: first average f x f blocks (box prefilter against aliasing), then
  // the residual warp (scale a * f in 0.6..1.33)
  cv::Mat source = bgr;
  double offset_x = 0.0, offset_y = 0.0, pixel_px = 1.0;  // source pixel i sits at image offset + i * pixel
  const int f = 1.0 / a >= 1.5 ? static_cast<int>(std::lround(1.0 / a)) : 1;
  if (f >= 2) {
    const int x0 = needed.x - f, y0 = needed.y - f;
    const int w = ((needed.width + 2 * f + f - 1) / f) * f, h = ((needed.height + 2 * f + f - 1) / f) * f;
    const cv::Rect roi(x0, y0, w, h);
    const cv::Rect inside = roi & image_rect;
    cv::Mat region;
    if (inside == roi) {
      region = bgr(roi);  // all in the image: the averaging reads the image itself
    } else {
      region.create(h, w, CV_8UC3);
      region.setTo(fill);
      if (inside.area() > 0) bgr(inside).copyTo(region(inside - roi.tl()));
    }
    cv::resize(region, source, cv::Size(w / f, h / f), 0.0, 0.0, cv::INTER_AREA);
    offset_x = x0 + 0.5 * (f - 1);
    offset_y = y0 + 0.5 * (f - 1);
    pixel_px = f;
  }
  const double as = a * pixel_px;
  const cv::Matx23d M(as, 0.0, a * (offset_x - centre_px.x) + 0.5 * (out_px - 1), 0.0, as,
                      a * (offset_y - centre_px.y) + 0.5 * (out_px - 1));
  cv::Mat patch;
  cv::warpAffine(source, patch, M, cv::Size(out_px, out_px), cv::INTER_LINEAR, cv::BORDER_CONSTANT, fill);
  return patch;
}

cv::Mat SiameseTracker::make_template(const cv::Mat& bgr, const cv::Point2d& centre_px,
                                      const cv::Size2d& size_px) const {
  // Exemplar crop and its features
  const cv::Mat patch = crop(bgr, centre_px, exemplar_side_px(size_px), config_.template_size_px);
  const cv::Mat features = features_->extract(patch);
  if (features.size() != weights_.size()) throw std::runtime_error("SiameseTracker: template feature size changed");

  // Remove each channel's weighted mean, then weight: a = w (t - mean_w(t)), so that sum a = 0
  const int channels = features.channels();
  std::vector<double> mean(static_cast<std::size_t>(channels), 0.0);
  for (int cy = 0; cy < features.rows; ++cy) {
    const float* f = features.ptr<float>(cy);
    const float* w = weights_.ptr<float>(cy);
    for (int cx = 0; cx < features.cols; ++cx) {
      for (int c = 0; c < channels; ++c) mean[static_cast<std::size_t>(c)] += w[cx] * f[cx * channels + c];
    }
  }
  for (double& m : mean) m /= weight_sum_;
  cv::Mat weighted(features.size(), features.type());
  for (int cy = 0; cy < features.rows; ++cy) {
    const float* f = features.ptr<float>(cy);
    const float* w = weights_.ptr<float>(cy);
    float* out = weighted.ptr<float>(cy);
    for (int cx = 0; cx < features.cols; ++cx) {
      for (int c = 0; c < channels; ++c) {
        out[cx * channels + c] =
            static_cast<float>(w[cx] * (f[cx * channels + c] - mean[static_cast<std::size_t>(c)]));
      }
    }
  }
  return weighted;
}

SiameseTracker::TemplateSpectra SiameseTracker::template_spectra(const cv::Mat& weighted_features,
                                                                 cv::Size fft_size) const {
  TemplateSpectra spectra;
  spectra.planes = packed_spectra(weighted_features, fft_size);

  // Weighted norm: sum w t~^2 = sum a^2 / w over cells with w > 0
  const int channels = weighted_features.channels();
  double sum = 0.0;
  for (int cy = 0; cy < weighted_features.rows; ++cy) {
    const float* a = weighted_features.ptr<float>(cy);
    const float* w = weights_.ptr<float>(cy);
    for (int cx = 0; cx < weighted_features.cols; ++cx, a += channels) {
      if (w[cx] <= 0.0f) continue;
      for (int c = 0; c < channels; ++c) sum += static_cast<double>(a[c]) * a[c] / w[cx];
    }
  }
  spectra.norm = std::sqrt(sum);
  return spectra;
}

SiameseTracker::SearchSpectra SiameseTracker::search_spectra(const cv::Mat& features, cv::Size fft_size) {
  SearchSpectra search;
  const int channels = features.channels();
  const cv::Size out(features.cols - weights_.cols + 1, features.rows - weights_.rows + 1);

  // Spectra of the channels, packed in pairs
  search.planes = packed_spectra(features, fft_size);

  // Integral images of every channel and of sum_c s_c^2 (interleaved: channels + 1 values per node)
  const int stride = channels + 1;
  const std::size_t row_len = static_cast<std::size_t>(features.cols + 1) * stride;
  integral_scratch_.assign(row_len * static_cast<std::size_t>(features.rows + 1), 0.0);
  for (int y = 0; y < features.rows; ++y) {
    const float* f = features.ptr<float>(y);
    double* above = integral_scratch_.data() + static_cast<std::size_t>(y) * row_len;
    double* here = above + row_len;
    for (int x = 0; x < features.cols; ++x, f += channels) {
      double* node = here + static_cast<std::size_t>(x + 1) * stride;
      const double* left = node - stride;
      const double* up = above + static_cast<std::size_t>(x + 1) * stride;
      const double* diagonal = up - stride;
      double square = 0.0;
      for (int c = 0; c < channels; ++c) {
        node[c] = f[c] + left[c] + up[c] - diagonal[c];
        square += static_cast<double>(f[c]) * f[c];
      }
      node[channels] = square + left[channels] + up[channels] - diagonal[channels];
    }
  }

  // Under every placement: sum w (s - mean_w)^2 = sum w s^2 - sum_c (sum w s_c)^2 / sum w, with the
  // weights as a sum of rectangles (box sums from the integral images)
  search.window_norm.create(out, CV_32F);
  std::vector<double> weighted(static_cast<std::size_t>(stride));
  for (int v = 0; v < out.height; ++v) {
    for (int u = 0; u < out.width; ++u) {
      std::fill(weighted.begin(), weighted.end(), 0.0);
      for (const WeightBox& box : weight_boxes_) {
        const double* n00 = integral_scratch_.data() + static_cast<std::size_t>(v + box.cells.y) * row_len +
                            static_cast<std::size_t>(u + box.cells.x) * stride;
        const double* n01 = n00 + static_cast<std::size_t>(box.cells.width) * stride;
        const double* n10 = n00 + static_cast<std::size_t>(box.cells.height) * row_len;
        const double* n11 = n10 + static_cast<std::size_t>(box.cells.width) * stride;
        for (int c = 0; c <= channels; ++c) weighted[static_cast<std::size_t>(c)] += box.weight * (n11[c] - n01[c] - n10[c] + n00[c]);
      }
      double mean_term = 0.0;
      for (int c = 0; c < channels; ++c) mean_term += weighted[static_cast<std::size_t>(c)] * weighted[static_cast<std::size_t>(c)];
      const double variance = weighted[static_cast<std::size_t>(channels)] - mean_term / weight_sum_;
      search.window_norm.at<float>(v, u) = static_cast<float>(std::sqrt(std::max(variance, 0.0)));
    }
  }
  return search;
}

cv::Mat SiameseTracker::correlate(const SearchSpectra& search, const TemplateSpectra& temp, cv::Mat& cross) {
  // Cross-power spectrum summed over the packed channel pairs: sum_k S_k * conj(T_k)
  const cv::Size fft_size = search.planes.front().size();
  cross.create(fft_size, CV_32FC2);
  cross.setTo(cv::Scalar::all(0.0));
  const std::size_t n = static_cast<std::size_t>(fft_size.area());
  float* acc = cross.ptr<float>();
  for (std::size_t c = 0; c < search.planes.size(); ++c) {
    const float* s = search.planes[c].ptr<float>();
    const float* t = temp.planes[c].ptr<float>();
    for (std::size_t k = 0; k < n; ++k) {
      const float sr = s[2 * k], si = s[2 * k + 1], tr = t[2 * k], ti = t[2 * k + 1];
      acc[2 * k] += sr * tr + si * ti;
      acc[2 * k + 1] += si * tr - sr * ti;
    }
  }

  // Back to the spatial domain (real part), valid placements only, divided by both weighted norms
  cv::Mat correlation;
  cv::dft(cross, correlation, cv::DFT_INVERSE | cv::DFT_SCALE);
  const cv::Size out = search.window_norm.size();
  cv::Mat ncc(out, CV_32F);
  for (int v = 0; v < out.height; ++v) {
    const float* r = correlation.ptr<float>(v);
    const float* norm = search.window_norm.ptr<float>(v);
    float* o = ncc.ptr<float>(v);
    for (int u = 0; u < out.width; ++u) {
      o[u] = static_cast<float>(r[2 * u] / (norm[u] * temp.norm + kNccEpsilon));
    }
  }
  return ncc;
}

void SiameseTracker::refresh_spectra_cache() {
  // Drop spectra of templates THOR no longer holds, add those of new ones
  std::vector<std::uint64_t> ids;
  append_unique_ids(memory_.long_term(), ids);
  append_unique_ids(memory_.short_term(), ids);
  for (auto it = spectra_.begin(); it != spectra_.end();) {
    if (std::find(ids.begin(), ids.end(), it->first) == ids.end()) {
      it = spectra_.erase(it);
    } else {
      ++it;
    }
  }
  for (const std::uint64_t id : ids) {
    if (!spectra_.contains(id)) spectra_.emplace(id, template_spectra(find_template(memory_, id)->features, fft_size_));
  }
}

SiameseResult SiameseTracker::slot_of(std::uint64_t id, double score) const {
  SiameseResult result;
  result.box = box();
  result.score = score;
  const auto& lt = memory_.long_term();
  for (std::size_t i = 0; i < lt.size(); ++i) {
    if (lt[i].id == id) {
      result.template_index = static_cast<int>(i);
      result.from_ltm = true;
      return result;
    }
  }
  const auto& st = memory_.short_term();
  for (std::size_t i = 0; i < st.size(); ++i) {
    if (st[i].id == id) {
      result.template_index = static_cast<int>(i);
      return result;
    }
  }
  return result;
}

void SiameseTracker::initialize(const cv::Mat& bgr, const cv::Rect2d& box) {
  if (bgr.type() != CV_8UC3 || bgr.empty()) throw std::invalid_argument("SiameseTracker: frame must be CV_8UC3");
  if (!(box.width > 0.0 && box.height > 0.0)) throw std::invalid_argument("SiameseTracker: empty initial box");
  centre_px_ = {box.x + 0.5 * box.width, box.y + 0.5 * box.height};
  size_px_ = {std::max(box.width, config_.min_box_side_px), std::max(box.height, config_.min_box_side_px)};
  initial_size_px_ = size_px_;

  // Feature-map geometry of template and search crops
  const double exemplar_side = exemplar_side_px(size_px_);
  template_cells_ =
      features_->extract(crop(bgr, centre_px_, exemplar_side, config_.template_size_px)).size();
  const double search_side = exemplar_side * config_.search_size_px / config_.template_size_px;
  search_cells_ = features_->extract(crop(bgr, centre_px_, search_side, config_.search_size_px)).size();
  if (search_cells_.width < template_cells_.width || search_cells_.height < template_cells_.height) {
    throw std::invalid_argument("SiameseTracker: search features smaller than template features");
  }
  fft_size_ = {cv::getOptimalDFTSize(search_cells_.width), cv::getOptimalDFTSize(search_cells_.height)};
  cosine_window_ = cosine_window(
      {search_cells_.width - template_cells_.width + 1, search_cells_.height - template_cells_.height + 1});

  // Template cell weights: 1 inside the box (less the inset), context_weight outside, a one-cell ramp between;
  // kept both as a map and as a sum of rectangles (for box sums over the search features)
  const double stride = features_->stride_px();
  const double half_w = 0.5 * size_px_.width * config_.template_size_px / exemplar_side;
  const double half_h = 0.5 * size_px_.height * config_.template_size_px / exemplar_side;
  const double inset_px = config_.mask_inset_cells * stride;
  const std::vector<double> wx = ramp_profile(template_cells_.width, std::max(half_w - inset_px, stride), stride);
  const std::vector<double> wy = ramp_profile(template_cells_.height, std::max(half_h - inset_px, stride), stride);
  weights_.create(template_cells_, CV_32F);
  for (int cy = 0; cy < weights_.rows; ++cy) {
    for (int cx = 0; cx < weights_.cols; ++cx) {
      weights_.at<float>(cy, cx) = static_cast<float>(
          config_.context_weight + (1.0 - config_.context_weight) * wx[static_cast<std::size_t>(cx)] *
                                       wy[static_cast<std::size_t>(cy)]);
    }
  }
  weight_sum_ = cv::sum(weights_)[0];
  weight_boxes_.clear();
  if (config_.context_weight > 0.0) weight_boxes_.push_back({cv::Rect({0, 0}, template_cells_), config_.context_weight});
  for (const auto& [cols, weight_x] : level_intervals(wx)) {
    for (const auto& [rows, weight_y] : level_intervals(wy)) {
      weight_boxes_.push_back({cv::Rect(cols.start, rows.start, cols.size(), rows.size()),
                               (1.0 - config_.context_weight) * weight_x * weight_y});
    }
  }
  const cv::Mat init_template = make_template(bgr, centre_px_, size_px_);

  // THOR starts with T_init in every slot
  memory_.initialize(init_template);
  spectra_.clear();
  refresh_spectra_cache();
}

SiameseResult SiameseTracker::track(const cv::Mat& bgr, const std::optional<cv::Rect2d>& prior_box) {
  if (!memory_.initialized()) throw std::logic_error("SiameseTracker::track before initialize");
  if (bgr.type() != CV_8UC3 || bgr.empty()) throw std::invalid_argument("SiameseTracker: frame must be CV_8UC3");
  if (prior_box && prior_box->width > 0.0 && prior_box->height > 0.0) {
    centre_px_ = {prior_box->x + 0.5 * prior_box->width, prior_box->y + 0.5 * prior_box->height};
    // At most the image, as the box's own scale updates keep it: a prior projected from a pose
    // near the camera would otherwise ask for crops (and their memory) without bound.
    size_px_ = {std::clamp(prior_box->width, config_.min_box_side_px, std::max(config_.min_box_side_px, double(bgr.cols))),
                std::clamp(prior_box->height, config_.min_box_side_px, std::max(config_.min_box_side_px, double(bgr.rows)))};
  }
  const double search_side = exemplar_side_px(size_px_) * config_.search_size_px / config_.template_size_px;
  std::vector<std::uint64_t> ids;
  append_unique_ids(memory_.long_term(), ids);
  append_unique_ids(memory_.short_term(), ids);

  // Every scale x every distinct template: NCC, then cosine window and scale penalty
  struct Best {
    double value = -1e30;
    std::size_t scale_index = 0;
    std::size_t template_index = 0;
    cv::Point peak;
    cv::Mat ncc, cross, window_norm;
  } best;
  const std::size_t n_scales = config_.scales.size();
  std::vector<double> peak_ncc(n_scales * ids.size(), 0.0);  // raw NCC at each map's penalised peak
  cv::Mat cross;
  const double lambda = config_.window_influence;
  const cv::Mat base_features = features_->extract(crop(bgr, centre_px_, search_side, config_.search_size_px));
  if (base_features.size() != search_cells_) throw std::runtime_error("SiameseTracker: search feature size changed");
  for (std::size_t si = 0; si < n_scales; ++si) {
    const double scale = config_.scales[si];
    const SearchSpectra search = search_spectra(
        std::abs(scale - 1.0) < 1e-9 ? base_features : resample_features(base_features, scale), fft_size_);
    const double penalty = std::abs(scale - 1.0) < 1e-9 ? 1.0 : config_.scale_penalty;
    for (std::size_t ti = 0; ti < ids.size(); ++ti) {
      cv::Mat ncc = correlate(search, spectra_.at(ids[ti]), cross);
      cv::Mat penalised;
      cv::addWeighted(ncc, (1.0 - lambda) * penalty, cosine_window_, lambda, 0.0, penalised);
      double max_value = 0.0;
      cv::Point peak;
      cv::minMaxLoc(penalised, nullptr, &max_value, nullptr, &peak);
      peak_ncc[si * ids.size() + ti] = ncc.at<float>(peak);
      if (max_value > best.value) {
        best = {max_value, si, ti, peak, ncc, cv::Mat(), search.window_norm};
        std::swap(best.cross, cross);
      }
    }
  }
  const std::uint64_t best_id = ids[best.template_index];
  const double best_scale = config_.scales[best.scale_index];

  // Score at the peak of the winning map
  const double score = std::clamp(static_cast<double>(best.ncc.at<float>(best.peak)), 0.0, 1.0);
  const bool found = score >= config_.score_threshold;
  const bool due = memory_.tick();
  if (found) {
    // Sub-cell peak of the winning map, as a displacement in image pixels
    const cv::Point2d peak = refine_peak_spectral(best.cross, best.window_norm, spectra_.at(best_id).norm, best.peak,
                                                  kRefineRangeCells, kRefineStepsPerCell);
    const double centre_u = 0.5 * (search_cells_.width - template_cells_.width);
    const double centre_v = 0.5 * (search_cells_.height - template_cells_.height);
    const double image_px_per_cell = features_->stride_px() * search_side * best_scale / config_.search_size_px;

    // Scale between the tried ones: parabola (in log scale) through the peaks of the initial template
    // T_l1 (the only template whose size is exact), or of the winning one if T_l1 matches poorly
    const std::size_t scale_template = peak_ncc[best.scale_index * ids.size()] >= config_.update_score_threshold
                                           ? 0
                                           : best.template_index;
    double log_scale = std::log(best_scale);
    if (best.scale_index > 0 && best.scale_index + 1 < n_scales) {
      const double x0 = std::log(config_.scales[best.scale_index - 1]) - log_scale;
      const double x2 = std::log(config_.scales[best.scale_index + 1]) - log_scale;
      const double y0 = peak_ncc[(best.scale_index - 1) * ids.size() + scale_template];
      const double y1 = peak_ncc[best.scale_index * ids.size() + scale_template];
      const double y2 = peak_ncc[(best.scale_index + 1) * ids.size() + scale_template];
      const double det = x0 * x2 * (x0 - x2);
      const double a = ((y0 - y1) * x2 - (y2 - y1) * x0) / det;
      const double b = ((y2 - y1) * x0 * x0 - (y0 - y1) * x2 * x2) / det;
      if (a < 0.0) log_scale += std::clamp(-b / (2.0 * a), x0, x2);
    }

    // Move and rescale the box (damped), kept inside the image
    centre_px_.x = std::clamp(centre_px_.x + (peak.x - centre_u) * image_px_per_cell, 0.0, bgr.cols - 1.0);
    centre_px_.y = std::clamp(centre_px_.y + (peak.y - centre_v) * image_px_per_cell, 0.0, bgr.rows - 1.0);
    const double size_factor =
        1.0 - config_.scale_learning_rate + config_.scale_learning_rate * std::exp(log_scale);
    size_px_.width = std::clamp(size_px_.width * size_factor, config_.min_box_side_px, static_cast<double>(bgr.cols));
    size_px_.height =
        std::clamp(size_px_.height * size_factor, config_.min_box_side_px, static_cast<double>(bgr.rows));
  }

  // THOR: every st_update_interval_frames frames a confident crop becomes a candidate template
  if (due && score >= config_.update_score_threshold) {
    memory_.add(make_template(bgr, centre_px_, size_px_));
    refresh_spectra_cache();
  }
  return slot_of(best_id, score);
}

SiameseResult SiameseTracker::redetect(const cv::Mat& bgr) {
  if (!memory_.initialized()) throw std::logic_error("SiameseTracker::redetect before initialize");
  if (bgr.type() != CV_8UC3 || bgr.empty()) throw std::invalid_argument("SiameseTracker: frame must be CV_8UC3");
  const int stride = features_->stride_px();

  // The frame at template resolution, padded so that targets at the border fit a template (and to
  // a multiple of the stride)
  // At the box's size, but not below redetect_min_size_fraction of the first box: a box that shrank
  // under an occlusion would scale the whole frame up by as much (6x: 1.5 s a frame).
  const double floor = config_.redetect_min_size_fraction;
  size_px_ = {std::max(size_px_.width, floor * initial_size_px_.width), std::max(size_px_.height, floor * initial_size_px_.height)};
  const double k = config_.template_size_px / exemplar_side_px(size_px_);
  cv::Mat small;
  const cv::Size small_size(std::max(1, static_cast<int>(std::lround(bgr.cols * k))),
                            std::max(1, static_cast<int>(std::lround(bgr.rows * k))));
  cv::resize(bgr, small, small_size, 0.0, 0.0, k < 0.5 ? cv::INTER_AREA : cv::INTER_LINEAR);
  const double kx = static_cast<double>(small.cols) / bgr.cols, ky = static_cast<double>(small.rows) / bgr.rows;
  const int pad = static_cast<int>(std::lround(config_.redetect_image_padding * config_.template_size_px));
  const int pad_right = pad + (stride - (small.cols + 2 * pad) % stride) % stride;
  const int pad_bottom = pad + (stride - (small.rows + 2 * pad) % stride) % stride;
  cv::Mat padded;
  cv::copyMakeBorder(small, padded, pad, pad_bottom, pad, pad_right, cv::BORDER_REFLECT_101);

  // Features of the whole frame and its statistics for the template size
  const cv::Mat features = features_->extract(padded);
  if (features.cols < template_cells_.width || features.rows < template_cells_.height) {
    return slot_of(memory_.long_term().front().id, 0.0);
  }
  const cv::Size fft_size(cv::getOptimalDFTSize(features.cols), cv::getOptimalDFTSize(features.rows));
  const SearchSpectra search = search_spectra(features, fft_size);

  // LTM template spectra at this FFT size, kept while the size holds
  std::vector<std::uint64_t> ids;
  append_unique_ids(memory_.long_term(), ids);
  if (fft_size != redetect_fft_size_) redetect_spectra_.clear();
  redetect_fft_size_ = fft_size;
  std::erase_if(redetect_spectra_,
                [&](const auto& entry) { return std::find(ids.begin(), ids.end(), entry.first) == ids.end(); });
  for (const std::uint64_t id : ids) {
    if (!redetect_spectra_.contains(id)) {
      redetect_spectra_.emplace(id, template_spectra(find_template(memory_, id)->features, fft_size));
    }
  }

  // Every distinct LTM template over the whole frame; best raw NCC wins
  double best_score = -1e30;
  std::uint64_t best_id = ids.front();
  cv::Point best_peak;
  cv::Mat cross, best_cross;
  for (const std::uint64_t id : ids) {
    const cv::Mat ncc = correlate(search, redetect_spectra_.at(id), cross);
    double max_value = 0.0;
    cv::Point peak;
    cv::minMaxLoc(ncc, nullptr, &max_value, nullptr, &peak);
    if (max_value > best_score) {
      best_score = max_value;
      best_id = id;
      best_peak = peak;
      std::swap(best_cross, cross);
    }
  }

  // Placement -> centre of the matched window in the padded, resized frame -> image pixels
  const double score = std::clamp(best_score, 0.0, 1.0);
  if (score >= config_.score_threshold) {
    const cv::Point2d peak = refine_peak_spectral(best_cross, search.window_norm, redetect_spectra_.at(best_id).norm,
                                                  best_peak, kRefineRangeCells, kRefineStepsPerCell);
    const double qx = 0.5 * (padded.cols - 1) + stride * (peak.x + 0.5 * (template_cells_.width - 1) -
                                                          0.5 * (features.cols - 1)) - pad;
    const double qy = 0.5 * (padded.rows - 1) + stride * (peak.y + 0.5 * (template_cells_.height - 1) -
                                                          0.5 * (features.rows - 1)) - pad;
    centre_px_.x = std::clamp((qx + 0.5) / kx - 0.5, 0.0, bgr.cols - 1.0);
    centre_px_.y = std::clamp((qy + 0.5) / ky - 0.5, 0.0, bgr.rows - 1.0);
  }
  return slot_of(best_id, score);
}

}  // namespace thorgrasp::perception
