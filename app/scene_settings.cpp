// The settings tables of a scene: the grasp controllers' ("grasp"), the success criteria
// ("success") and the trackers' ("tracker"); every key is the member it sets.
#include "app/scene_parts.hpp"

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

// ---- The grasp controller's settings ----

/// A numeric setting: its key, the member it fills and the accepted range.
template <typename Config>
struct NumberSetting {
  std::string_view key;
  double Config::*member;
  Range range;
};
template <typename Config>
struct IntSetting {
  std::string_view key;
  int Config::*member;
  int lo, hi;
};

/// Reads an object made only of the listed settings (plus `extra` keys the caller reads itself).
template <typename Config>
void read_settings(const Node& node, Config& config, const std::vector<NumberSetting<Config>>& numbers,
                   const std::vector<IntSetting<Config>>& integers, std::vector<std::string_view> extra = {}) {
  std::vector<std::string_view> keys = std::move(extra);
  for (const auto& s : numbers) keys.push_back(s.key);
  for (const auto& s : integers) keys.push_back(s.key);
  node.expect_keys(keys);
  for (const auto& s : numbers) node.read(s.key, config.*(s.member), s.range);
  for (const auto& s : integers) node.read(s.key, config.*(s.member), s.lo, s.hi);
}

void read_grasp_settings(const Node& node, grasp::GraspConfig& config) {
  using G = grasp::GraspConfig;
  using O = grasp::ObserverConfig;
  using M = grasp::BacksteppingConfig;
  using I = grasp::PoseIkConfig;
  const Range positive = Range::positive(), non_negative = Range::non_negative(), any = Range::any();
  read_settings<G>(node, config,
                   {{"control_rate_hz", &G::control_rate_hz, Range::interval(0.0, true, 1000.0, false)},
                    {"pregrasp_distance_m", &G::pregrasp_distance_m, non_negative},
                    {"pregrasp_speed_mps", &G::pregrasp_speed_mps, positive},
                    {"grasp_position_tolerance_m", &G::grasp_position_tolerance_m, positive},
                    {"switch_improvement_m", &G::switch_improvement_m, non_negative},
                    {"switch_posture_rad", &G::switch_posture_rad, non_negative},
                    {"posture_window_m", &G::posture_window_m, non_negative},
                    {"gripper_open_m", &G::gripper_open_m, non_negative},
                    {"gripper_closed_m", &G::gripper_closed_m, non_negative},
                    {"close_min_s", &G::close_min_s, non_negative},
                    {"close_settle_s", &G::close_settle_s, non_negative},
                    {"finger_stopped_mps", &G::finger_stopped_mps, positive},
                    {"min_grip_width_m", &G::min_grip_width_m, non_negative},
                    {"grip_width_slack_m", &G::grip_width_slack_m, non_negative},
                    {"verify_lift_m", &G::verify_lift_m, non_negative},
                    {"verify_follow_fraction", &G::verify_follow_fraction, Range::unit()},
                    {"lift_m", &G::lift_m, non_negative},
                    {"lift_speed_mps", &G::lift_speed_mps, positive},
                    {"lift_rise_fraction", &G::lift_rise_fraction, Range::interval(0.0, true, 1.0, false)},
                    {"slip_width_m", &G::slip_width_m, positive},
                    {"drop_distance_m", &G::drop_distance_m, positive},
                    {"disturbance_rad", &G::disturbance_rad, positive},
                    {"lost_timeout_s", &G::lost_timeout_s, positive},
                    {"lost_backoff_s", &G::lost_backoff_s, positive},
                    {"lost_regain_s", &G::lost_regain_s, non_negative},
                    {"lost_backoff_speed_mps", &G::lost_backoff_speed_mps, non_negative},
                    {"blind_final_approach_s", &G::blind_final_approach_s, non_negative},
                    {"still_window_s", &G::still_window_s, positive},
                    {"carried_motion_m", &G::carried_motion_m, non_negative},
                    {"stall_s", &G::stall_s, positive},
                    {"stall_progress_rad", &G::stall_progress_rad, non_negative},
                    {"stall_progress_m", &G::stall_progress_m, non_negative},
                    {"detour_clearance_m", &G::detour_clearance_m, non_negative},
                    {"way_check_step_rad", &G::way_check_step_rad, non_negative},
                    {"no_grasp_timeout_s", &G::no_grasp_timeout_s, positive},
                    {"carry_speed_mps", &G::carry_speed_mps, positive},
                    {"carry_turn_rate_rad_s", &G::carry_turn_rate_rad_s, positive},
                    {"carry_tolerance_m", &G::carry_tolerance_m, positive},
                    {"carry_turn_tolerance_rad", &G::carry_turn_tolerance_rad, positive},
                    {"symmetry_tolerance_m", &G::symmetry_tolerance_m, non_negative},
                    {"carry_settle_s", &G::carry_settle_s, non_negative},
                    {"carry_plan_s", &G::carry_plan_s, non_negative},
                    {"present_settle_s", &G::present_settle_s, non_negative},
                    {"release_s", &G::release_s, non_negative},
                    {"release_gap_m", &G::release_gap_m, non_negative},
                    {"retarget_m", &G::retarget_m, positive},
                    {"retarget_rad", &G::retarget_rad, positive}},
                   {{"max_retries", &G::max_retries, 0, 1000},
                    {"chosen_patience_ticks", &G::chosen_patience_ticks, 0, 100000},
                    {"pregrasp_waypoints", &G::pregrasp_waypoints, 1, 100},
                    {"max_blocked_approaches", &G::max_blocked_approaches, 1, 1000},
                    {"max_blocked_candidates", &G::max_blocked_candidates, 0, 100000},
                    {"carry_replans", &G::carry_replans, 0, 100}},
                   {"observer", "motion", "ik", "verify_by_grip_when_lost"});
  node.read("verify_by_grip_when_lost", config.verify_by_grip_when_lost);
  // gripper_closed_m against an explicit gripper_open_m; against the gripper's own opening (the
  // default) the scene loader checks it with the robots.
  if (config.gripper_closed_m > config.gripper_open_m) {
    node.fail("expected gripper_closed_m <= gripper_open_m, got " + format_number(config.gripper_closed_m) + " > " +
              format_number(config.gripper_open_m));
  }
  if (const auto observer = node.find("observer")) {
    read_settings<O>(*observer, config.observer,
                     {{"alpha_ticks", &O::alpha_ticks, positive},
                      {"step_regularization", &O::step_regularization, positive},
                      {"lambda_position", &O::lambda_position, non_negative},
                      {"lambda_alignment", &O::lambda_alignment, non_negative},
                      {"lambda_collision", &O::lambda_collision, non_negative},
                      {"lambda_limits", &O::lambda_limits, non_negative},
                      {"lambda_home", &O::lambda_home, non_negative},
                      {"lambda_random", &O::lambda_random, non_negative},
                      {"margin_arm_m", &O::margin_arm_m, any},
                      {"margin_hand_m", &O::margin_hand_m, any},
                      {"margin_table_m", &O::margin_table_m, any},
                      {"margin_robot_m", &O::margin_robot_m, any},
                      {"margin_obstacle_m", &O::margin_obstacle_m, any},
                      {"margin_obstacle_hand_m", &O::margin_obstacle_hand_m, any},
                      {"limit_margin_rad", &O::limit_margin_rad, non_negative},
                      {"max_step_rad", &O::max_step_rad, positive},
                      {"min_damping", &O::min_damping, positive},
                      {"max_damping", &O::max_damping, positive},
                      {"damping_decrease", &O::damping_decrease, Range::interval(0.0, true, 1.0, false)},
                      {"damping_increase", &O::damping_increase, Range::above(1.0, "a rejected step must raise the damping")},
                      {"closing_axis_window_deg", &O::closing_axis_window_deg, Range::interval(0.0, true, 90.0, true)},
                      {"ranking_tie_m", &O::ranking_tie_m, non_negative},
                      {"max_opening_m", &O::max_opening_m, positive},
                      {"opening_tolerance_m", &O::opening_tolerance_m, non_negative},
                      {"feasible_slack_m", &O::feasible_slack_m, non_negative},
                      {"min_approach_down", &O::min_approach_down, Range::alignment()},
                      {"min_approach_alignment", &O::min_approach_alignment, Range::alignment()}},
                     {{"candidates", &O::candidates, 1, 1000}, {"reseed_age_ticks", &O::reseed_age_ticks, 1, 1000000},
                      {"reseed_infeasible_ticks", &O::reseed_infeasible_ticks, 1, 1000000}});
  }
  if (const auto motion = node.find("motion")) {
    read_settings<M>(*motion, config.motion,
                     {{"tau_rad", &M::tau_rad, positive},
                      {"speed_radps", &M::speed_radps, positive},
                      {"velocity_fraction", &M::velocity_fraction, Range::interval(0.0, true, 1.0, false)},
                      {"margin_arm_m", &M::margin_arm_m, any},
                      {"margin_hand_m", &M::margin_hand_m, any},
                      {"margin_finger_m", &M::margin_finger_m, any},
                      {"margin_table_m", &M::margin_table_m, any},
                      {"margin_robot_m", &M::margin_robot_m, any},
                      {"margin_obstacle_m", &M::margin_obstacle_m, any},
                      {"margin_obstacle_hand_m", &M::margin_obstacle_hand_m, any},
                      {"arrived_rad", &M::arrived_rad, positive}},
                     {});
  }
  if (const auto ik = node.find("ik")) {
    read_settings<I>(*ik, config.ik,
                     {{"damping", &I::damping, positive},
                      {"orientation_weight_m", &I::orientation_weight_m, positive},
                      {"max_step_rad", &I::max_step_rad, positive},
                      {"tolerance_m", &I::tolerance_m, positive}},
                     {{"iterations", &I::iterations, 1, 1000}});
  }
}

void read_success(const Node& node, SuccessSpec& success) {
  node.expect_keys({"lift_m", "goal_tolerance_m"});
  node.read("lift_m", success.lift_m, Range::non_negative());
  node.read("goal_tolerance_m", success.goal_tolerance_m, Range::positive());
}

// ---- The trackers' settings (the "tracker" section) ----
//
// Every key is the name of the member it sets in perception/tracker_config.hpp; an absent key keeps
// the struct's default.

/// The settings of one struct that the tracker section reads: numbers, integers and flags.
template <typename Config>
struct TrackerSettings {
  struct Real {
    std::string_view key;
    double Config::*member;
    Range range;
  };
  struct Whole {
    std::string_view key;
    int Config::*member;
    int lo, hi;
  };
  struct Flag {
    std::string_view key;
    bool Config::*member;
  };
  std::vector<Real> reals;
  std::vector<Whole> wholes;
  std::vector<Flag> flags;
  std::vector<std::string_view> other_keys;  ///< read by the caller (strings, arrays, objects)

  /// Checks the keys of `node`, then reads every listed member that is present.
  void read(const Node& node, Config& config) const {
    std::vector<std::string_view> keys;
    for (const Real& s : reals) keys.push_back(s.key);
    for (const Whole& s : wholes) keys.push_back(s.key);
    for (const Flag& s : flags) keys.push_back(s.key);
    keys.insert(keys.end(), other_keys.begin(), other_keys.end());
    node.expect_keys(keys);
    for (const Real& s : reals) node.read(s.key, config.*(s.member), s.range);
    for (const Whole& s : wholes) node.read(s.key, config.*(s.member), s.lo, s.hi);
    for (const Flag& s : flags) node.read(s.key, config.*(s.member));
  }
};

/// Fails at `node` unless small <= large ("expected a <= b, got 3 > 2").
void expect_ordered(const Node& node, std::string_view small_key, double small, std::string_view large_key,
                    double large) {
  if (small > large) {
    node.fail("expected " + std::string(small_key) + " <= " + std::string(large_key) + ", got " +
              format_number(small) + " > " + format_number(large));
  }
}

void read_thor_settings(const Node& node, perception::ThorConfig& config) {
  using C = perception::ThorConfig;
  TrackerSettings<C>{.reals = {{"lower_bound_l", &C::lower_bound_l, Range::unit()},
                               {"min_lower_bound", &C::min_lower_bound, Range::interval(-1.0, false, 1.0, false)},
                               {"min_fill_residual", &C::min_fill_residual, Range::unit()},
                               {"min_relative_det_gain", &C::min_relative_det_gain, Range::non_negative()}},
                     .wholes = {{"lt_capacity", &C::lt_capacity, 1, 64},
                                {"st_capacity", &C::st_capacity, 1, 64},
                                {"st_update_interval_frames", &C::st_update_interval_frames, 1, 1000000}},
                     .flags = {{"dynamic_lower_bound", &C::dynamic_lower_bound}},
                     .other_keys = {}}
      .read(node, config);
}

void read_siamese_settings(const Node& node, perception::SiameseConfig& config) {
  using C = perception::SiameseConfig;
  const Range unit = Range::unit();
  TrackerSettings<C>{.reals = {{"context_amount", &C::context_amount, Range::non_negative()},
                               {"context_weight", &C::context_weight, unit},
                               {"mask_inset_cells", &C::mask_inset_cells, Range::non_negative()},
                               {"scale_penalty", &C::scale_penalty, Range::interval(0.0, true, 1.0, false)},
                               {"scale_learning_rate", &C::scale_learning_rate, unit},
                               {"window_influence", &C::window_influence, unit},
                               {"score_threshold", &C::score_threshold, unit},
                               {"update_score_threshold", &C::update_score_threshold, unit},
                               {"min_box_side_px", &C::min_box_side_px, Range::positive()},
                               {"redetect_image_padding", &C::redetect_image_padding, Range::non_negative()},
                               {"redetect_min_size_fraction", &C::redetect_min_size_fraction, Range::non_negative()}},
                     .wholes = {{"template_size_px", &C::template_size_px, 8, 1024},
                                {"search_size_px", &C::search_size_px, 8, 4096}},
                     .flags = {},
                     .other_keys = {"scales"}}
      .read(node, config);
  // Search scales: positive and increasing.
  if (const auto scales = node.find("scales")) {
    std::vector<double> values;
    for (const Node& scale : scales->elements()) {
      values.push_back(scale.number(values.empty() ? Range::positive() : Range::above(values.back(), "the previous scale")));
    }
    if (values.empty()) scales->fail("expected a non-empty array of numbers, got an empty array");
    config.scales = std::move(values);
  }
  expect_ordered(node, "template_size_px", config.template_size_px, "search_size_px", config.search_size_px);
}

void read_feature_settings(const Node& node, perception::GradientColourConfig& config) {
  using C = perception::GradientColourConfig;
  TrackerSettings<C>{.reals = {{"gradient_noise_floor", &C::gradient_noise_floor, Range::non_negative()},
                               {"gradient_clip", &C::gradient_clip, Range::positive()},
                               {"colour_weight", &C::colour_weight, Range::non_negative()}},
                     .wholes = {{"cell_size_px", &C::cell_size_px, 1, 64}, {"orientation_bins", &C::orientation_bins, 1, 64}},
                     .flags = {{"smooth_cells", &C::smooth_cells}},
                     .other_keys = {}}
      .read(node, config);
}

void read_mask_settings(const Node& node, perception::MaskConfig& config) {
  using C = perception::MaskConfig;
  TrackerSettings<C>{.reals = {{"depth_band_m", &C::depth_band_m, Range::positive()},
                               {"occluder_margin_m", &C::occluder_margin_m, Range::positive()},
                               {"table_margin_m", &C::table_margin_m, Range::non_negative()},
                               {"colour_min_ratio", &C::colour_min_ratio, Range::non_negative()},
                               {"colour_neighbour_weight", &C::colour_neighbour_weight, Range::unit()}},
                     .wholes = {{"splat_radius_px", &C::splat_radius_px, 0, 50},
                                {"hole_fill_px", &C::hole_fill_px, 0, 101},
                                {"colour_bins", &C::colour_bins, 2, 64}},
                     .flags = {{"use_colour", &C::use_colour}},
                     .other_keys = {}}
      .read(node, config);
}

void read_registration_settings(const Node& node, perception::RegistrationSetting& config) {
  using C = perception::RegistrationSetting;
  TrackerSettings<C>{.reals = {{"max_correspondence_distance_m", &C::max_correspondence_distance_m, Range::positive()},
                               {"translation_eps_m", &C::translation_eps_m, Range::positive()},
                               {"rotation_eps_rad", &C::rotation_eps_rad, Range::positive()},
                               {"plane_epsilon", &C::plane_epsilon, Range::interval(0.0, true, 1.0, false)}},
                     .wholes = {{"max_iterations", &C::max_iterations, 1, 1000},
                                {"covariance_neighbors", &C::covariance_neighbors, 3, 100}},
                     .flags = {{"pair_both_ways", &C::pair_both_ways}},
                     .other_keys = {}}
      .read(node, config);
}

void read_thor_gicp_settings(const Node& node, perception::ThorGicpConfig& config) {
  using C = perception::ThorGicpConfig;
  const Range positive = Range::positive(), non_negative = Range::non_negative(), unit = Range::unit();
  const Range half_turn = Range::interval(0.0, false, std::numbers::pi, false);
  TrackerSettings<C>{.reals = {{"voxel_leaf_m", &C::voxel_leaf_m, positive},
                               {"template_margin_m", &C::template_margin_m, non_negative},
                               {"relaxed_mask_fraction", &C::relaxed_mask_fraction, unit},
                               {"relaxed_depth_band_m", &C::relaxed_depth_band_m, positive},
                               {"max_jump_m", &C::max_jump_m, positive},
                               {"max_turn_rad", &C::max_turn_rad, half_turn},
                               {"fast_motion_m", &C::fast_motion_m, non_negative},
                               {"fast_turn_rad", &C::fast_turn_rad, half_turn},
                               {"min_score_2d", &C::min_score_2d, unit},
                               {"max_rmse_m", &C::max_rmse_m, positive},
                               {"min_inlier_ratio", &C::min_inlier_ratio, unit},
                               {"see_through_band_m", &C::see_through_band_m, positive},
                               {"max_see_through_fraction", &C::max_see_through_fraction, Range::interval(0.0, true, 1.0, false)},
                               {"max_table_penetration_m", &C::max_table_penetration_m, non_negative},
                               {"free_direction_eigenvalue", &C::free_direction_eigenvalue, unit},
                               {"free_rotation_eigenvalue", &C::free_rotation_eigenvalue, unit},
                               {"unchecked_turn_eigenvalue", &C::unchecked_turn_eigenvalue, unit},
                               {"max_free_shift_m", &C::max_free_shift_m, non_negative},
                               {"max_hidden_for_free_hold", &C::max_hidden_for_free_hold, unit},
                               {"recovery_region_inflation", &C::recovery_region_inflation,
                                Range::interval(1.0, false, std::numeric_limits<double>::infinity(), false)},
                               {"recovery_tie_cost", &C::recovery_tie_cost, non_negative}},
                     .wholes = {{"pixel_stride", &C::pixel_stride, 1, 64},
                                {"min_points", &C::min_points, 1, 1000000},
                                {"see_through_window_px", &C::see_through_window_px, 0, 50},
                                {"bad_frames_to_lost", &C::bad_frames_to_lost, 1, 1000000}},
                     .flags = {{"complete_back_half_turn", &C::complete_back_half_turn},
                               {"recover_with_hypotheses", &C::recover_with_hypotheses}},
                     .other_keys = {"registration_backend", "siamese", "thor", "features", "mask", "registration"}}
      .read(node, config);
  if (const auto backend = node.find("registration_backend")) {
    config.registration_backend = backend->one_of(std::array{"fast", "pcl"}) == "pcl" ? perception::RegistrationBackend::Pcl
                                                                                     : perception::RegistrationBackend::Fast;
  }
  if (const auto siamese = node.find("siamese")) read_siamese_settings(*siamese, config.siamese);
  if (const auto thor = node.find("thor")) read_thor_settings(*thor, config.thor);
  if (const auto features = node.find("features")) read_feature_settings(*features, config.features);
  if (const auto mask = node.find("mask")) read_mask_settings(*mask, config.mask);
  if (const auto registration = node.find("registration")) read_registration_settings(*registration, config.registration);
}

void read_particle_settings(const Node& node, perception::ParticleFilterConfig& config) {
  using C = perception::ParticleFilterConfig;
  const Range positive = Range::positive(), non_negative = Range::non_negative(), unit = Range::unit();
  TrackerSettings<C>{.reals = {{"kld_delta", &C::kld_delta, Range::interval(0.0, true, 1.0, true)},
                               {"kld_epsilon", &C::kld_epsilon, positive},
                               {"bin_size_m", &C::bin_size_m, positive},
                               {"bin_size_rad", &C::bin_size_rad, positive},
                               {"step_sigma_m", &C::step_sigma_m, non_negative},
                               {"step_rotation_variance_factor", &C::step_rotation_variance_factor, non_negative},
                               {"initial_noise_variance", &C::initial_noise_variance, non_negative},
                               {"resample_likelihood_threshold", &C::resample_likelihood_threshold, unit},
                               {"motion_ratio", &C::motion_ratio, unit},
                               {"alpha", &C::alpha, non_negative},
                               {"coherence_max_distance_m", &C::coherence_max_distance_m, positive},
                               {"distance_coherence_weight_per_m2", &C::distance_coherence_weight_per_m2, positive},
                               {"reference_voxel_leaf_m", &C::reference_voxel_leaf_m, positive},
                               {"observation_voxel_leaf_m", &C::observation_voxel_leaf_m, positive},
                               {"table_margin_m", &C::table_margin_m, non_negative},
                               {"crop_half_size_m", &C::crop_half_size_m, positive},
                               {"reference_box_margin_m", &C::reference_box_margin_m, non_negative},
                               {"min_fit_ratio", &C::min_fit_ratio, unit}},
                     .wholes = {{"max_particles", &C::max_particles, 1, 100000},
                                {"initial_particles", &C::initial_particles, 1, 100000},
                                {"min_particles", &C::min_particles, 0, 100000},
                                {"iterations", &C::iterations, 1, 100},
                                {"threads", &C::threads, 1, 256},
                                {"pixel_stride", &C::pixel_stride, 1, 64},
                                {"min_observed_points", &C::min_observed_points, 0, 1000000}},
                     .flags = {{"reseed_at_guess_when_lost", &C::reseed_at_guess_when_lost}},
                     .other_keys = {}}
      .read(node, config);
  expect_ordered(node, "initial_particles", config.initial_particles, "max_particles", config.max_particles);
  expect_ordered(node, "min_particles", config.min_particles, "max_particles", config.max_particles);
}

void read_detection_settings(const Node& node, perception::DetectionConfig& config) {
  using C = perception::DetectionConfig;
  const Range positive = Range::positive();
  TrackerSettings<C>{.reals = {{"plane_inlier_distance_m", &C::plane_inlier_distance_m, positive},
                               {"min_plane_inlier_ratio", &C::min_plane_inlier_ratio, Range::unit()},
                               {"table_check_distance_m", &C::table_check_distance_m, positive},
                               {"table_check_angle_rad", &C::table_check_angle_rad,
                                Range::interval(0.0, true, std::numbers::pi, false)},
                               {"min_height_m", &C::min_height_m, Range::non_negative()},
                               {"cluster_distance_m", &C::cluster_distance_m, positive},
                               {"split_cell_m", &C::split_cell_m, positive},
                               {"split_height_step_m", &C::split_height_step_m, positive},
                               {"split_hue_step_rad", &C::split_hue_step_rad,
                                Range::interval(0.0, false, std::numbers::pi, false)},
                               {"split_min_chroma", &C::split_min_chroma, Range::non_negative()},
                               {"split_min_region_area_m2", &C::split_min_region_area_m2, Range::non_negative()},
                               {"max_object_size_m", &C::max_object_size_m, positive},
                               {"top_percentile", &C::top_percentile, Range::unit()},
                               {"redetect_interval_s", &C::redetect_interval_s, Range::non_negative()},
                               {"match_size_tolerance", &C::match_size_tolerance, Range::non_negative()},
                               {"match_size_floor_m", &C::match_size_floor_m, Range::non_negative()}},
                     .wholes = {{"pixel_stride", &C::pixel_stride, 1, 64},
                                {"ransac_iterations", &C::ransac_iterations, 1, 100000},
                                {"ransac_pixel_stride", &C::ransac_pixel_stride, 1, 64},
                                {"min_cluster_points", &C::min_cluster_points, 1, 1000000}},
                     .flags = {{"split_touching", &C::split_touching}},
                     .other_keys = {"plane_source", "table_z_m", "ransac_seed"}}
      .read(node, config);
  if (const auto source = node.find("plane_source")) {
    config.plane_source = source->one_of(std::array{"ransac", "known_height"}) == "ransac"
                              ? perception::TablePlaneSource::Ransac
                              : perception::TablePlaneSource::KnownHeight;
  }
  if (const auto z = node.find("table_z_m")) config.table_z_m = z->number();
  if (const auto seed = node.find("ransac_seed")) config.ransac_seed = seed->unsigned_integer();
  if (config.plane_source == perception::TablePlaneSource::KnownHeight && !config.table_z_m) {
    node.fail("expected \"table_z_m\" with plane_source \"known_height\"");
  }
}

void read_obstacle_settings(const Node& node, perception::ObstacleConfig& config) {
  using C = perception::ObstacleConfig;
  const Range non_negative = Range::non_negative();
  TrackerSettings<C>{.reals = {{"self_padding_m", &C::self_padding_m, non_negative},
                               {"target_margin_m", &C::target_margin_m, non_negative},
                               {"match_distance_m", &C::match_distance_m, non_negative},
                               {"match_size_tolerance", &C::match_size_tolerance, non_negative},
                               {"match_size_floor_m", &C::match_size_floor_m, non_negative},
                               {"free_depth_m", &C::free_depth_m, Range::positive()},
                               {"free_fraction", &C::free_fraction, Range::unit()},
                               {"part_margin_m", &C::part_margin_m, non_negative},
                               {"confirm_distance_m", &C::confirm_distance_m, non_negative}},
                     .wholes = {{"confirm_frames", &C::confirm_frames, 1, 1000}},
                     .flags = {{"enabled", &C::enabled}},
                     .other_keys = {}}
      .read(node, config);
}

void read_self_filter_settings(const Node& node, perception::SelfFilterConfig& config) {
  using C = perception::SelfFilterConfig;
  TrackerSettings<C>{.reals = {{"padding_m", &C::padding_m, Range::non_negative()}},
                     .wholes = {},
                     .flags = {{"enabled", &C::enabled}},
                     .other_keys = {}}
      .read(node, config);
}

/// The "tracker" section: {"thor_gicp": {...}, "particle": {...}, "detection": {...}, "obstacles": {...},
/// "self_filter": {...}}.
void read_tracker_settings(const Node& node, perception::TrackerConfig& config) {
  node.expect_keys({"thor_gicp", "particle", "detection", "obstacles", "self_filter"});
  if (const auto self_filter = node.find("self_filter")) read_self_filter_settings(*self_filter, config.self_filter);
  if (const auto obstacles = node.find("obstacles")) read_obstacle_settings(*obstacles, config.obstacles);
  if (const auto thor_gicp = node.find("thor_gicp")) read_thor_gicp_settings(*thor_gicp, config.thor_gicp);
  if (const auto particle = node.find("particle")) read_particle_settings(*particle, config.particle);
  if (const auto detection = node.find("detection")) read_detection_settings(*detection, config.detection);
}

}  // namespace thorgrasp::app::scene_io
