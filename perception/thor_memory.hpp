#pragma once
// THOR template memory (Sauer et al. 2019, as used in the paper's section "SiamMask & THOR").
//
// A long-term module (LTM) of K_lt templates whose first slot holds the initial template forever,
// and a short-term module (STM) of K_st templates updated first-in first-out every N frames.
// Similarities are inner products of the templates' feature maps z_i = f(T_i); every feature map
// is scaled to unit L2 norm first, so that G_ii = 1, the paper's test z_c * z_1 > l * G_11 - gamma
// compares quantities of one unit, det(G) is the squared volume of the parallelotope spanned by
// unit vectors (0..1), and a rescaled copy of a template adds no volume. (THOR's reference code
// divides the Gram matrix by G_11 instead; both agree for the first template.)

#include <Eigen/Core>
#include <cstdint>
#include <opencv2/core.hpp>
#include <vector>

#include "perception/tracker_config.hpp"

namespace thorgrasp::perception {

/// One stored template: an id shared by all slots holding it, and its features as given.
struct ThorTemplate {
  std::uint64_t id = 0;
  cv::Mat features;  ///< the feature map handed to add() (any type/channels, same for all templates)
};

/// Why the LTM did or did not take a candidate.
enum class LtmDecision {
  Filled,            ///< took a slot still holding a copy of the initial template
  Replaced,          ///< replaced the slot whose replacement maximised det(G), which grew
  BelowLowerBound,   ///< z_c * z_1 <= bound: too far from the initial template
  NoVolume,          ///< adds no volume (a copy, a rescaled copy, a combination of stored templates)
};

/// What one add() did.
struct ThorUpdate {
  std::uint64_t id = 0;                ///< id given to the candidate
  int stm_slot = -1;                   ///< STM slot written (the newest, K_st - 1)
  std::uint64_t stm_evicted_id = 0;    ///< id of the template pushed out of the STM
  LtmDecision ltm_decision = LtmDecision::NoVolume;
  int ltm_slot = -1;                   ///< LTM slot written (1..K_lt-1), -1 if none
  double similarity_to_first = 0.0;    ///< z_c * z_1 (unit-norm features)
  double gamma = 0.0;                  ///< STM diversity used in the bound
  double lower_bound = 0.0;            ///< the bound the similarity had to exceed
  double det_before = 0.0;             ///< det of the LTM Gram matrix (distinct part while filling)
  double det_after = 0.0;              ///< the same after the decision
};

/// THOR's two template modules and their Gram matrices.
class ThorMemory {
 public:
  explicit ThorMemory(ThorConfig config = {});

  /// Fills every LTM and STM slot with the initial template T_init (id 0) and resets the frame count.
  void initialize(const cv::Mat& features);
  /// Counts one tracked frame; true on every st_update_interval_frames-th frame after initialize().
  bool tick();
  /// Offers a template: appended to the STM (oldest out), then tested for the LTM.
  /// Throws std::invalid_argument if its size/type differ from the initial template's.
  ThorUpdate add(const cv::Mat& features);

  const ThorConfig& config() const { return config_; }
  bool initialized() const { return !lt_.empty(); }
  /// LTM slots; slot 0 is the initial template.
  const std::vector<ThorTemplate>& long_term() const { return lt_; }
  /// STM slots, oldest first.
  const std::vector<ThorTemplate>& short_term() const { return st_; }
  /// Gram matrix of the LTM slots (unit-norm features).
  const Eigen::MatrixXd& long_term_gram() const { return gram_lt_; }
  /// Gram matrix of the STM slots, oldest first.
  const Eigen::MatrixXd& short_term_gram() const { return gram_st_; }
  /// det of the LTM Gram matrix: squared volume of the parallelotope of the LTM templates.
  double long_term_determinant() const;
  /// LTM slots that no longer hold a copy of the initial template, plus slot 0.
  int long_term_filled() const { return lt_filled_; }
  /// gamma = 1 - 2 / (N (N + 1) G_st,max) * sum_{i<j} G_st,ij over the STM (N + 1 = K_st templates).
  double gamma() const;
  /// Frames counted by tick() since initialize().
  long frames() const { return frames_; }
  /// The last add()'s result.
  const ThorUpdate& last_update() const { return last_update_; }

  /// gamma of any Gram matrix of N + 1 templates (the formula above).
  static double diversity_gamma(const Eigen::MatrixXd& gram);

 private:
  Eigen::VectorXd unit_vector(const cv::Mat& features) const;
  LtmDecision decide_long_term(const Eigen::VectorXd& z, ThorUpdate& update, int& slot) const;

  ThorConfig config_;
  std::vector<ThorTemplate> lt_, st_;
  std::vector<Eigen::VectorXd> lt_z_, st_z_;  ///< unit-norm flattened features per slot
  Eigen::MatrixXd gram_lt_, gram_st_;
  int lt_filled_ = 0;
  long frames_ = 0;
  std::uint64_t next_id_ = 0;
  int feature_type_ = -1;
  cv::Size feature_size_;
  ThorUpdate last_update_;
};

}  // namespace thorgrasp::perception
