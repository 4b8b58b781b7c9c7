#pragma once
// Every setting of the trackers and of the detection that starts them: plain structs with defaults
// and units, loaded once (the scene JSON's "tracker" section, docs/scene-format.md) and passed
// const& to the parts they configure. No heavy includes: app/scene.hpp holds a TrackerConfig.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace thorgrasp::perception {

/// The constants of THOR; defaults follow the paper where it gives them.
struct ThorConfig {
  int lt_capacity = 5;                   ///< K_lt: LTM templates (paper: 5)
  int st_capacity = 5;                   ///< K_st: STM templates (paper: 5)
  int st_update_interval_frames = 10;    ///< a new template is offered every this many frames (paper: 10)
  double lower_bound_l = 0.9;            ///< l: a candidate needs z_c * z_1 > l * G_11 - gamma
  double min_lower_bound = 0.5;          ///< the bound l * G_11 - gamma never falls below this
                                         ///< (a very diverse STM cannot admit unrelated templates)
  bool dynamic_lower_bound = true;       ///< subtract gamma (STM diversity); false: static bound l * G_11
  double min_fill_residual = 0.01;       ///< while LTM slots still hold copies of the initial template,
                                         ///< a candidate needs this share of its squared norm outside
                                         ///< the span of the distinct templates (0.01: ~6 deg)
  double min_relative_det_gain = 1e-6;   ///< a full LTM takes a candidate only if det(G) grows by more
                                         ///< than this fraction (rejects copies up to rounding)
};

/// Settings of the Siamese tracker (SiamFC-style crops; sizes in pixels).
struct SiameseConfig {
  double context_amount = 0.15;       ///< exemplar side s_z = sqrt((w + p)(h + p)), p = context * (w + h);
                                      ///< small, because the template's context is masked out (below)
  double context_weight = 0.0;        ///< template cells outside the box count this much (inside: 1);
                                      ///< context that stays behind when the target moves pulls the peak back
  double mask_inset_cells = 1.0;      ///< the template weights end this many feature cells inside the box: a
                                      ///< slightly too large search scale then brings no background into the
                                      ///< window, which would bias the scale estimate towards shrinking
  int template_size_px = 64;          ///< the exemplar crop is resized to this side
  int search_size_px = 128;           ///< the search crop (side s_z * search/template) is resized to this;
                                      ///< the target may move (search - template) / 2 crop pixels a frame
  std::vector<double> scales{0.96, 1.0, 1.04};  ///< search-crop scale factors tried each frame (sorted)
  double scale_penalty = 0.97;        ///< multiplies the NCC of every scale other than 1
  double scale_learning_rate = 0.6;   ///< share of the winning scale applied to the box size per frame
  double window_influence = 0.2;      ///< weight of the cosine window against the NCC (0..1)
  double score_threshold = 0.3;       ///< below: the target counts as not found and the box is held
  double update_score_threshold = 0.5;  ///< THOR is offered the frame's crop only at this score or above
  double min_box_side_px = 4.0;       ///< the box never shrinks below this side
  double redetect_image_padding = 0.5;  ///< redetect pads the image by this share of the template crop side
  double redetect_min_size_fraction = 0.5;  ///< redetect searches with a box at least this share of the first one
};

/// Settings of the training-free gradient + colour features.
struct GradientColourConfig {
  int cell_size_px = 4;               ///< stride: pixels per feature cell side
  int orientation_bins = 9;           ///< unsigned gradient orientation bins over 0..180 deg
  double gradient_noise_floor = 6.0;  ///< grey levels per pixel of gradient treated as noise in the
                                      ///< block normalisation (keeps flat noisy areas near zero)
  double gradient_clip = 0.5;         ///< normalised orientation channels are clipped here (HOG-style)
  double colour_weight = 0.5;         ///< scale of the three Lab channels relative to the gradient ones
  bool smooth_cells = true;           ///< [1 2 1] / 4 smoothing across cells (anti-aliasing: responses
                                      ///< then vary smoothly with sub-cell shifts)
};

/// Settings of the mask (units in the names).
struct MaskConfig {
  double depth_band_m = 0.03;       ///< accepted depth deviation behind the predicted surface
  double occluder_margin_m = 0.012; ///< nearer than predicted by more than this = occluder
  double table_margin_m = 0.004;    ///< points closer than this above the table plane are table
  int splat_radius_px = 3;          ///< template points are drawn as squares of this half size
  int hole_fill_px = 7;             ///< predicted depth is closed over gaps of this size
  bool use_colour = true;           ///< require the colour to match the target's model
  double colour_min_ratio = 0.5;    ///< min target/background likelihood ratio of a pixel's colour
  int colour_bins = 12;             ///< per channel of the quantised BGR histogram
  double colour_neighbour_weight = 0.25;  ///< each target pixel also counts this much in the 26 neighbouring
                                          ///< bins (shading changes as the object turns); colours never seen
                                          ///< on the target nor next to its colours are not the target
};

/// Settings shared by the registration backends (units in the names).
struct RegistrationSetting {
  double max_correspondence_distance_m = 0.02;  ///< pairs farther apart are ignored
  int max_iterations = 30;          ///< optimizer passes per align at most
  double translation_eps_m = 1e-5;  ///< converged when an update moves less than this ...
  double rotation_eps_rad = 1e-5;   ///< ... and turns less than this
  int covariance_neighbors = 10;    ///< k for the local covariance of each point
  double plane_epsilon = 1e-3;      ///< GICP's covariance regulariser (eigenvalue ratio of the normal)
  /// The fast backend only: besides every observed point with its nearest template point, every
  /// template point with its nearest observed point. About half the pose error on clean views, three
  /// times the time, and less robust under heavy occlusion (docs/tracking.md).
  bool pair_both_ways = false;
};

/// Which G-ICP registers the template cloud.
enum class RegistrationBackend {
  Fast,  ///< the project's G-ICP (perception/fast_gicp.cpp)
  Pcl,   ///< pcl::GeneralizedIterativeClosestPoint, the reference
};

/// Every setting of the THOR + G-ICP tracker, with the defaults used in the experiments.
struct ThorGicpConfig {
  // The parts
  SiameseConfig siamese;              ///< the 2D tracker
  ThorConfig thor;                    ///< its template memory
  GradientColourConfig features;      ///< the default feature extractor
  MaskConfig mask;                    ///< the target mask
  RegistrationSetting registration;   ///< the G-ICP (either backend)
  RegistrationBackend registration_backend = RegistrationBackend::Fast;  ///< JSON "fast" or "pcl"

  // Template and observation clouds
  double voxel_leaf_m = 0.005;        ///< voxel filter of the template and the observation
  double template_margin_m = 0.006;   ///< detected box inflation when the template is collected
  bool complete_back_half_turn = true;  ///< add the seen surface turned 180 deg about the box's z axis (the
                                        ///< unseen back of a box or can; a tumble shows it)
  int pixel_stride = 1;               ///< back-project every n-th pixel of the mask
  double relaxed_mask_fraction = 0.15;  ///< fewer observed points than this share of the template: relax the mask
  double relaxed_depth_band_m = 0.08;   ///< depth band (both sides) of the relaxed, colour-led mask

  // Motion model
  double max_jump_m = 0.08;           ///< a registration moving the object farther in one frame is rejected;
                                      ///< also the cap of the extrapolated translation
  double max_turn_rad = 0.5;          ///< cap of the rotation extrapolated from the last motion
  double fast_motion_m = 0.005;       ///< a prediction moving farther per frame that fails: also try the last
                                      ///< pose (a stop, an impact)
  double fast_turn_rad = 0.09;        ///< the same for a prediction turning more per frame

  // When a fit is trusted
  double min_score_2d = 0.2;          ///< below: the 2D tracker is not trusted this frame
  double max_rmse_m = 0.006;          ///< above: the registration is not trusted this frame
  double min_inlier_ratio = 0.4;      ///< below: the registration is not trusted this frame
  int min_points = 25;                ///< fewer observed points: no registration this frame
  double see_through_band_m = 0.02;   ///< a template point with depth measured this far behind it is seen through
  int see_through_window_px = 3;      ///< the nearest depth within this many pixels of a point's pixel counts
  double max_see_through_fraction = 0.15;  ///< above: the pose puts the object where the camera sees free space
  double max_table_penetration_m = 0.01;   ///< the object's box may reach this far below the table plane

  // Directions the visible surface leaves free (two planes, a cylinder's axis)
  double free_direction_eigenvalue = 0.03;  ///< a translation direction v with mean (n.v)^2 over the visible
                                            ///< template normals below this is free: the observation's
                                            ///< centroid holds it; 0 = off
  double free_rotation_eigenvalue = 0.005;  ///< a rotation whose information (motions about the visible centroid,
                                            ///< the turn scaled by the visible part's RMS radius) is below this is
                                            ///< free (a can's axis: about 0.001): it keeps the last pose's value;
                                            ///< 0 = off
  double unchecked_turn_eigenvalue = 0.01; ///< a rotation with less information than this is not extrapolated
                                            ///< by the constant-velocity prediction: the registration barely
                                            ///< checks it, and a spin about a can's axis would keep itself
                                            ///< going; 0 = off
  double max_free_shift_m = 0.01;           ///< the most that hold moves the pose per registration
  double max_hidden_for_free_hold = 0.05;   ///< the hold applies only while at most this share of the visible
                                            ///< template is hidden by something in front (an occluder)

  // Lost track and recovery
  int bad_frames_to_lost = 5;         ///< consecutive untrusted frames before reporting lost
  bool recover_with_hypotheses = true;     ///< when every local start fails: G-ICP from the 24 box rotations
  double recovery_region_inflation = 1.5;  ///< the recovery mask searches the 2D and predicted boxes inflated by this
  double recovery_tie_cost = 0.1;     ///< hypotheses within this cost of the best are equally good: the one
                                      ///< turned least from the prediction wins (symmetric shapes)
};

/// Every number of the particle filter; defaults follow PCL's tracking tutorial unless noted.
struct ParticleFilterConfig {
  int max_particles = 500;              ///< KLD upper bound (tutorial 1000; 500 keeps ~30 ms/frame on 2 cores)
  int initial_particles = 300;          ///< particles drawn at initialization (tutorial 600 of 1000)
  int min_particles = 50;               ///< a resampling leaving fewer is redrawn (see the file comment)
  double kld_delta = 0.99;              ///< KLD bound confidence
  double kld_epsilon = 0.2;             ///< KLD bound error
  double bin_size_m = 0.1;              ///< KLD histogram bin along x, y, z
  double bin_size_rad = 0.1;            ///< KLD histogram bin along roll, pitch, yaw
  double step_sigma_m = 0.015;          ///< per-step translation noise sigma (covariance 0.015^2 m^2)
  double step_rotation_variance_factor = 40.0;  ///< rotation step variance = this * step_sigma^2 (rad^2)
  double initial_noise_variance = 1e-5;  ///< variance of the initial spread, each of x..yaw (m^2, rad^2)
  int iterations = 1;                   ///< filter iterations per frame
  double resample_likelihood_threshold = 0.0;  ///< PCL's resample likelihood threshold
  double motion_ratio = 0.25;           ///< share of resampled particles moved by the last motion (PCL default)
  double alpha = 15.0;                  ///< weight sharpness exp(1 - alpha * normalized weight) (PCL default)
  double coherence_max_distance_m = 0.01;  ///< nearest pairs farther apart do not count (tutorial 0.01)
  double distance_coherence_weight_per_m2 = 1.0;  ///< pair score 1 / (1 + weight * d^2) (PCL default 1)
  int threads = 2;                      ///< OpenMP threads of the weight computation
  double reference_voxel_leaf_m = 0.008;   ///< voxel grid of the reference (tutorial 0.002; the cost grows with its points)
  double observation_voxel_leaf_m = 0.005;  ///< voxel grid of the observation (tutorial 0.002)
  int pixel_stride = 2;                 ///< observation: every n-th pixel in both directions
  double table_margin_m = 0.008;        ///< points less than this above the table are dropped
  double crop_half_size_m = 0.3;        ///< observation: axis-aligned cube of this half size around the estimate
  double reference_box_margin_m = 0.01;  ///< reference: detected box inflated by this on each side
  int min_observed_points = 20;         ///< fewer points near the estimate: lost, filter not run
  double min_fit_ratio = 0.25;          ///< fewer reference points matched at the estimate: lost
  bool reseed_at_guess_when_lost = true;  ///< restart the particles at `guess` when lost and one is given
};

/// Where the table plane comes from.
enum class TablePlaneSource {
  Ransac,      ///< fitted to the depth points; checked against table_z_m when that is set
  KnownHeight  ///< the horizontal plane z = table_z_m (table_z_m must be set)
};

/// Settings of the detector (units in the names).
struct DetectionConfig {
  TablePlaneSource plane_source = TablePlaneSource::Ransac;
  std::optional<double> table_z_m;        ///< known table height in the world; unset = unknown
  int pixel_stride = 1;                   ///< use every n-th pixel in both directions
  int ransac_iterations = 200;            ///< plane hypotheses tried
  int ransac_pixel_stride = 8;            ///< the plane is fitted to every n-th pixel in both directions
  double plane_inlier_distance_m = 0.005;  ///< a point this close to a plane supports it
  double min_plane_inlier_ratio = 0.2;    ///< a plane must explain this share of the points
  std::uint64_t ransac_seed = 1;          ///< RANSAC draws are deterministic for a given seed
  double table_check_distance_m = 0.02;   ///< RANSAC plane vs table_z_m: larger height offsets fail the check
  double table_check_angle_rad = 0.17;    ///< RANSAC normal vs world z: larger tilts fail the check
  double min_height_m = 0.008;            ///< points lower above the table belong to the table
  double cluster_distance_m = 0.01;       ///< points whose footprints on the table are closer join one cluster
  int min_cluster_points = 50;            ///< smaller clusters are noise
  double max_object_size_m = 0.4;         ///< clusters with a larger box edge are not objects
  double top_percentile = 0.98;           ///< box top = this height percentile of the cluster (robust to noise)
  // Splitting a footprint cluster into the objects that touch within it (detection.cpp, split_cluster):
  bool split_touching = true;             ///< false: one box per footprint cluster, touching objects merge
  double split_cell_m = 0.004;            ///< height-map cell edge (m); never below 1.2 sample spacings
  double split_height_step_m = 0.015;     ///< neighbouring cells whose tops differ more are different objects
  double split_hue_step_rad = 0.5;        ///< a cell whose hue differs more from its region's is another object
  double split_min_chroma = 20.0;         ///< colours of lower chroma (8-bit units) are grey or dark: no hue
  double split_min_region_area_m2 = 2e-4;  ///< regions with less interior area fold into a neighbour
  // Re-detection while the tracker is lost (app/stage_track.cpp, match_detections):
  double redetect_interval_s = 0.5;       ///< the detection camera is read this often while lost; 0: never
  double match_size_tolerance = 0.25;     ///< a detection is the target when each sorted edge is this close (relative)
  double match_size_floor_m = 0.01;       ///< ... or this close (absolute), whichever is larger
};

/// The obstacle map (perception/obstacle_map.hpp): the other objects on the table, kept current
/// from the detection camera's frames.
struct ObstacleConfig {
  bool enabled = true;                  ///< false: the controllers know only the target, the table and the robots
  double self_padding_m = 0.02;         ///< depth points this near the robots' collision shapes are the robots' own
  double target_margin_m = 0.01;        ///< a detection holding the target's centre, or whose axis passes through its box grown by this, is the target
  double match_distance_m = 0.05;       ///< a detection this near (horizontally) a known obstacle, of a like size, updates it
  double match_size_tolerance = 0.3;    ///< like size: each sorted edge within this share ...
  double match_size_floor_m = 0.02;     ///< ... or this many metres
  double free_depth_m = 0.02;           ///< a sample of an unseen obstacle's top seen this much (at most half its height) farther away: free there
  double free_fraction = 0.5;           ///< more than this share of its samples free: the obstacle is gone
  double part_margin_m = 0.01;          ///< a new detection centred in a known obstacle grown by this is a part of it
  int confirm_frames = 2;               ///< a new object becomes an obstacle once seen at rest in this many frames in a row
  double confirm_distance_m = 0.01;     ///< ... at rest: its centre moved less than this from the frame before (horizontally)
};

/// The robots' own points out of the tracking camera's depth before the tracker reads it (a
/// self-filter from the measured joint angles and the robot model): the hand near or around the
/// target joins neither its mask's cloud nor its registration.
struct SelfFilterConfig {
  bool enabled = true;
  double padding_m = 0.005;   ///< depth points this near a robot's collision shapes are the robot's own
};

/// The settings of every tracker and of the detection, as a scene gives them.
struct TrackerConfig {
  ThorGicpConfig thor_gicp;     ///< "thor-gicp" (and "thor-gicp-pcl", which sets the PCL backend)
  ParticleFilterConfig particle;  ///< "particle"
  DetectionConfig detection;    ///< the top-down detection that starts every tracker
  ObstacleConfig obstacles;     ///< the other objects, from the same camera
  SelfFilterConfig self_filter;  ///< the robots out of the tracking camera's depth
};

}  // namespace thorgrasp::perception
