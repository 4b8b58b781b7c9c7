#include "perception/thor_gicp_tracker.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>
#include <vector>

namespace thorgrasp::perception {

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Image rectangle covering the 8 corners of an object-frame box at a pose (clipped to the image).
cv::Rect2d project_bounds(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, const Pose& T_world_object,
                          const CameraModel& camera) {
  double u0 = 1e9, v0 = 1e9, u1 = -1e9, v1 = -1e9;
  const Pose T_cam_object = camera.T_world_cam.inverse() * T_world_object;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1) ? hi.x() : lo.x(), (c & 2) ? hi.y() : lo.y(), (c & 4) ? hi.z() : lo.z());
    const Eigen::Vector3d p = T_cam_object * corner;
    if (p.z() <= 1e-3) continue;
    const Eigen::Vector2d uv = camera.project(p);
    u0 = std::min(u0, uv.x());
    v0 = std::min(v0, uv.y());
    u1 = std::max(u1, uv.x());
    v1 = std::max(v1, uv.y());
  }
  const cv::Rect2d image(0, 0, camera.K.width, camera.K.height);
  if (u1 < u0) return {};
  return cv::Rect2d(u0, v0, u1 - u0, v1 - v0) & image;
}

cv::Rect to_int(const cv::Rect2d& r, const cv::Size& size) {
  const int x0 = std::max(0, static_cast<int>(std::floor(r.x)));
  const int y0 = std::max(0, static_cast<int>(std::floor(r.y)));
  const int x1 = std::min(size.width, static_cast<int>(std::ceil(r.x + r.width)));
  const int y1 = std::min(size.height, static_cast<int>(std::ceil(r.y + r.height)));
  return {x0, y0, std::max(0, x1 - x0), std::max(0, y1 - y0)};
}

cv::Rect2d inflate(const cv::Rect2d& r, double factor) {
  const double dw = 0.5 * (factor - 1.0) * r.width, dh = 0.5 * (factor - 1.0) * r.height;
  return {r.x - dw, r.y - dh, r.width + 2 * dw, r.height + 2 * dh};
}

// The 24 rotations of the box (perception::box_rotations). A template symmetric under a half turn
// about its z axis looks the same at S and S * Rz(180 deg): then only one of each such pair (12).
std::vector<Eigen::Matrix3d> template_rotations(bool half_turn_symmetric) {
  std::vector<Eigen::Matrix3d> out;
  const Eigen::Matrix3d half_turn = Eigen::Vector3d(-1.0, -1.0, 1.0).asDiagonal();
  for (const Eigen::Matrix3d& R : box_rotations()) {
    const bool twin_listed = std::any_of(out.begin(), out.end(), [&](const Eigen::Matrix3d& Q) {
      return (Q - R * half_turn).cwiseAbs().maxCoeff() < 1e-9;
    });
    if (!(half_turn_symmetric && twin_listed)) out.push_back(R);
  }
  return out;
}

// Indices of the template points a camera sees at a pose: the nearest points of each cell of a
// coarse z-buffer over their projections (and those within 1 cm behind them).
std::vector<int> visible_points(const PointCloud& template_object, const Pose& T_world_object,
                                const CameraModel& camera) {
  constexpr double kCellPx = 4.0, kDepthTolerance_m = 0.01;
  const Pose T_cam_object = camera.T_world_cam.inverse() * T_world_object;
  std::vector<Eigen::Vector3d> projected;  // u, v, z (z < 0: behind the camera)
  projected.reserve(template_object.size());
  double u0 = 1e18, v0 = 1e18, u1 = -1e18, v1 = -1e18;
  for (const Eigen::Vector3d& p_object : template_object) {
    const Eigen::Vector3d p = T_cam_object * p_object;
    if (p.z() <= 1e-3) {
      projected.emplace_back(0.0, 0.0, -1.0);
      continue;
    }
    const Eigen::Vector2d uv = camera.project(p);
    projected.emplace_back(uv.x(), uv.y(), p.z());
    u0 = std::min(u0, uv.x()), v0 = std::min(v0, uv.y()), u1 = std::max(u1, uv.x()), v1 = std::max(v1, uv.y());
  }
  std::vector<int> visible;
  if (u1 < u0) return visible;
  const int cols = static_cast<int>((u1 - u0) / kCellPx) + 1, rows = static_cast<int>((v1 - v0) / kCellPx) + 1;
  std::vector<double> nearest(static_cast<std::size_t>(cols) * rows, 1e18);
  const auto cell = [&](const Eigen::Vector3d& q) {
    return static_cast<std::size_t>(static_cast<int>((q.y() - v0) / kCellPx)) * cols +
           static_cast<std::size_t>((q.x() - u0) / kCellPx);
  };
  for (const Eigen::Vector3d& q : projected) {
    if (q.z() > 0.0) nearest[cell(q)] = std::min(nearest[cell(q)], q.z());
  }
  for (std::size_t i = 0; i < projected.size(); ++i) {
    if (projected[i].z() > 0.0 && projected[i].z() <= nearest[cell(projected[i])] + kDepthTolerance_m) {
      visible.push_back(static_cast<int>(i));
    }
  }
  return visible;
}

// Centroid (object frame) of the template points a camera sees at a pose (zero if none).
Eigen::Vector3d visible_centroid(const PointCloud& template_object, const Pose& T_world_object,
                                 const CameraModel& camera) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const std::vector<int> visible = visible_points(template_object, T_world_object, camera);
  for (const int i : visible) sum += template_object[static_cast<std::size_t>(i)];
  return visible.empty() ? sum : Eigen::Vector3d(sum / static_cast<double>(visible.size()));
}

// Unit surface normals of a small cloud from the covariance of each point's k nearest neighbours,
// summed nearest first.
std::vector<Eigen::Vector3d> estimate_normals(const PointCloud& points, int k) {
  std::vector<Eigen::Vector3d> normals(points.size(), Eigen::Vector3d::Zero());
  if (points.empty()) return normals;
  const std::size_t neighbours = std::min(points.size(), static_cast<std::size_t>(std::max(3, k)));
  const std::vector<std::vector<int>> nearest = nearest_neighbours(points, static_cast<int>(neighbours));
  for (std::size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const int j : nearest[i]) mean += points[static_cast<std::size_t>(j)];
    mean /= static_cast<double>(neighbours);
    Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
    for (const int j : nearest[i]) {
      const Eigen::Vector3d d = points[static_cast<std::size_t>(j)] - mean;
      covariance += d * d.transpose();
    }
    normals[i] = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(covariance).eigenvectors().col(0);
  }
  return normals;
}

}  // namespace

ThorGicpTracker::ThorGicpTracker(ThorGicpConfig config, std::unique_ptr<FeatureExtractor> features)
    : config_(std::move(config)) {
  if (!features) features = std::make_unique<GradientColourFeatures>(config_.features);
  siamese_ = std::make_unique<SiameseTracker>(config_.siamese, config_.thor, std::move(features));
  registration_ = config_.registration_backend == RegistrationBackend::Pcl ? make_pcl_gicp(config_.registration)
                                                         : make_fast_gicp(config_.registration);
}

ThorGicpTracker::~ThorGicpTracker() = default;

void ThorGicpTracker::initialize(const RgbdFrame& frame, const DetectedObject& object) {
  const CameraModel& camera = frame.camera;
  T_world_object_ = T_world_object_previous_ = object.T_world_box;
  unchecked_turns_.setZero();
  table_plane_ = object.support_plane;
  bad_frames_ = 0;
  lost_ = false;

  // The template: tracking-camera points inside the detected box (a little inflated), above the table.
  const Eigen::Vector3d half = 0.5 * object.size_m + Eigen::Vector3d::Constant(config_.template_margin_m);
  const cv::Rect2d box = project_bounds(-half, half, object.T_world_box, camera);
  const cv::Rect roi = to_int(box, frame.depth_m.size());
  cv::Mat mask(frame.depth_m.size(), CV_8UC1, cv::Scalar(0));
  PointCloud points_object;
  const Pose T_object_world = object.T_world_box.inverse();
  for (int y = roi.y; y < roi.y + roi.height; ++y) {
    for (int x = roi.x; x < roi.x + roi.width; ++x) {
      const float z = frame.depth_m.at<float>(y, x);
      if (!(z > 0.0f) || !std::isfinite(z)) continue;
      const Eigen::Vector3d p_world = camera.back_project_world(x, y, z);
      if (table_plane_.head<3>().dot(p_world) + table_plane_[3] < config_.mask.table_margin_m) continue;
      const Eigen::Vector3d p = T_object_world * p_world;
      if ((p.cwiseAbs() - half).maxCoeff() > 0.0) continue;
      mask.at<std::uint8_t>(y, x) = 255;
      points_object.push_back(p);
    }
  }
  // The unseen back: the seen surface turned half a turn about the box's vertical axis (the
  // symmetry assumption of Bohg et al. 2011). A tumble shows faces the first frame did not.
  if (config_.complete_back_half_turn) {
    const std::size_t seen = points_object.size();
    for (std::size_t i = 0; i < seen; ++i) {
      const Eigen::Vector3d& p = points_object[i];
      points_object.emplace_back(-p.x(), -p.y(), p.z());
    }
  }
  template_object_ = voxel_filter(points_object, config_.voxel_leaf_m);
  template_min_ = -0.5 * object.size_m;
  template_max_ = 0.5 * object.size_m;
  registration_->set_template(template_object_);
  template_normals_ = estimate_normals(template_object_, config_.registration.covariance_neighbors);

  // Appearance: the colour model against the surroundings, and the 2D tracker on the target's box.
  colour_.learn(frame.rgb, mask, to_int(inflate(box, 2.0), frame.rgb.size()), config_.mask.colour_bins,
                config_.mask.colour_neighbour_weight);
  siamese_->initialize(frame.rgb, project_bounds(template_min_, template_max_, T_world_object_, camera));
}

TrackResult ThorGicpTracker::track(const RgbdFrame& frame, const std::optional<Pose>& guess) {
  return track_as_depth_arrives(frame, guess, [] {});
}

TrackResult ThorGicpTracker::track_as_depth_arrives(const RgbdFrame& frame, const std::optional<Pose>& guess,
                                                    const std::function<void()>& depth_ready) {
  const auto t0 = Clock::now();
  const CameraModel& camera = frame.camera;

  // Prediction: the kinematic map while the robot holds the object, else constant velocity.
  Pose prior = T_world_object_;
  if (guess) {
    prior = *guess;
  } else if (!lost_) {
    // The last frame-to-frame motion (translation capped, rotation capped) applied once more.
    Eigen::Vector3d velocity = T_world_object_.translation() - T_world_object_previous_.translation();
    if (velocity.norm() > config_.max_jump_m) velocity *= config_.max_jump_m / velocity.norm();
    // The turn about axes the last fit barely constrained is not carried on: the registration could
    // not correct it, and the next frame's motion would be the extrapolated turn again.
    Eigen::AngleAxisd turn(T_world_object_.linear() * T_world_object_previous_.linear().transpose());
    if (!unchecked_turns_.isZero()) {
      const Eigen::Vector3d checked = (Eigen::Matrix3d::Identity() - unchecked_turns_) * (turn.angle() * turn.axis());
      turn = checked.norm() > 0.0 ? Eigen::AngleAxisd(checked.norm(), checked.normalized()) : Eigen::AngleAxisd::Identity();
    }
    turn.angle() = std::clamp(turn.angle(), -config_.max_turn_rad, config_.max_turn_rad);
    prior.linear() = turn.toRotationMatrix() * T_world_object_.linear();
    prior.translation() += velocity;
  }

  // 2D: track around the last box (or the prior's projection); after a loss, search the whole image.
  const std::optional<cv::Rect2d> prior_box =
      guess ? std::optional<cv::Rect2d>(project_bounds(template_min_, template_max_, prior, camera)) : std::nullopt;
  const auto t_2d = Clock::now();
  const SiameseResult found = lost_ ? siamese_->redetect(frame.rgb) : siamese_->track(frame.rgb, prior_box);
  const double ms_2d = ms_since(t_2d);
  const auto t_wait = Clock::now();
  depth_ready();  // the depth is read from here on
  const double ms_depth_wait = ms_since(t_wait);

  // 6-DoF from the prediction. The alternatives below run only when that fit is not trusted; a
  // trusted fit beats an untrusted one, and among equals the lower cost wins.
  Attempt attempt = register_frame(frame, found.box, prior, found.score);
  double ms_registration = attempt.result.ms_registration;
  const auto consider = [&](Attempt other) {
    ms_registration += other.result.ms_registration;
    if ((other.trusted && !attempt.trusted) || (other.trusted == attempt.trusted && other.cost < attempt.cost)) {
      attempt = std::move(other);
    }
  };
  if (!attempt.trusted && !guess) {
    // A stop or an impact: the object did not move on as predicted. Try the last pose.
    const double predicted_move = (prior.translation() - T_world_object_.translation()).norm();
    const double predicted_turn = rotation_angle_rad(prior.linear(), T_world_object_.linear());
    if (predicted_move > config_.fast_motion_m || predicted_turn > config_.fast_turn_rad) {
      consider(register_frame(frame, found.box, T_world_object_, found.score));
    }
  }
  if (!attempt.trusted && !guess && found.score >= config_.min_score_2d) {
    // Fast image motion or re-acquisition: the prediction moved so that the object's centre projects
    // onto the 2D box's centre at its depth.
    const Eigen::Vector3d c_cam = camera.T_world_cam.inverse() * prior.translation();
    if (c_cam.z() > 1e-3) {
      Pose shifted = prior;
      const Eigen::Vector2d centre(found.box.x + 0.5 * found.box.width, found.box.y + 0.5 * found.box.height);
      shifted.translation() = camera.T_world_cam * camera.back_project(centre.x(), centre.y(), c_cam.z());
      consider(register_frame(frame, found.box, shifted, found.score));
    }
  }
  if (!attempt.trusted && !guess && config_.recover_with_hypotheses) {
    // Every local start failed (a tumble, a re-acquisition): many starts over the observation.
    consider(recover_refined(frame, found.box, prior, found.score));
  }
  attempt.result.ms_registration = ms_registration;

  // Lost-track handling: keep predicting; after enough untrusted registrations report lost and
  // re-acquire with the long-term templates over the whole image. The motion model keeps the last
  // frame-to-frame motion of a trusted fit, but not across a re-acquisition.
  const bool was_lost = lost_;
  bad_frames_ = attempt.trusted ? 0 : bad_frames_ + 1;
  lost_ = bad_frames_ >= config_.bad_frames_to_lost;
  T_world_object_previous_ = attempt.trusted && !was_lost ? T_world_object_ : attempt.result.T_world_object;
  if (attempt.trusted && attempt.unchecked_turns) unchecked_turns_ = *attempt.unchecked_turns;
  T_world_object_ = attempt.result.T_world_object;
  attempt.result.lost = lost_;
  attempt.result.ms_total = ms_since(t0);
  attempt.result.ms_2d = ms_2d;
  attempt.result.ms_depth_wait = ms_depth_wait;
  return attempt.result;
}

std::optional<Pose> ThorGicpTracker::reacquire(const RgbdFrame& frame, const DetectedObject& object) {
  if (!lost_) return std::nullopt;
  // The detected box stands in for the lost prediction: the recovery's hypotheses (every rotation
  // of the template frame onto the detected box's, centred on the observation), then the usual mask
  // and fit from the winner. Only a trusted fit in the tracking frame ends the loss.
  const Eigen::Vector3d half = 0.5 * object.size_m;
  const cv::Rect2d box = project_bounds(-half, half, object.T_world_box, frame.camera);
  const Attempt recovered = recover_refined(frame, box, object.T_world_box, 1.0);
  if (!recovered.trusted) return std::nullopt;
  const Pose T = recovered.result.T_world_object;
  T_world_object_ = T_world_object_previous_ = T;
  bad_frames_ = 0;
  lost_ = false;
  const cv::Rect2d image(0.0, 0.0, frame.rgb.cols, frame.rgb.rows);
  const cv::Rect2d seen = project_bounds(template_min_, template_max_, T, frame.camera) & image;
  if (seen.area() > 0.0) siamese_->move_to(seen);
  return T;
}

ThorGicpTracker::Attempt ThorGicpTracker::recover_refined(const RgbdFrame& frame, const cv::Rect2d& box,
                                                          const Pose& prior, double score) const {
  Attempt recovered = recover(frame, box, prior, score);
  if (!recovered.trusted) return recovered;
  Attempt refined = register_frame(frame, box, recovered.result.T_world_object, score);
  refined.result.ms_registration += recovered.result.ms_registration;
  return refined.trusted ? refined : recovered;
}

ThorGicpTracker::Attempt ThorGicpTracker::register_frame(const RgbdFrame& frame, const cv::Rect2d& box,
                                                         const Pose& prior, double score) const {
  const CameraModel& camera = frame.camera;

  // Mask: inside the 2D box and the prior's projection, on the predicted surface, target-coloured.
  const cv::Rect2d predicted_box = project_bounds(template_min_, template_max_, prior, camera);
  const cv::Rect2d search = score >= config_.min_score_2d ? (box | predicted_box) : predicted_box;
  const cv::Rect roi = to_int(inflate(search, 1.1), frame.depth_m.size());
  if (roi.area() <= 0) {
    // The box and the prediction both lie outside the image: nothing to register this frame.
    Attempt none;
    none.result.T_world_object = prior;
    none.result.score_2d = score;
    none.result.box = box;
    return none;
  }
  const cv::Mat predicted = predict_depth(template_object_, prior, camera, roi, config_.mask);
  cv::Mat mask = target_mask(frame, search, predicted, roi, colour_, table_plane_, config_.mask);

  // Points: back-project the mask, voxel filter, register the template.
  PointCloud observed = voxel_filter(back_project(frame.depth_m, mask, camera, config_.pixel_stride),
                                     config_.voxel_leaf_m);

  // A fast turn or fall leaves the surface far from the prediction and the mask nearly empty: fall
  // back to the target's colour within a wide depth band around the prediction.
  if (observed.size() < config_.relaxed_mask_fraction * template_object_.size()) {
    MaskConfig relaxed = config_.mask;
    relaxed.depth_band_m = relaxed.occluder_margin_m = config_.relaxed_depth_band_m;
    relaxed.use_colour = true;
    const cv::Mat wide = predict_depth(template_object_, prior, camera, roi, relaxed);
    mask = target_mask(frame, search, wide, roi, colour_, table_plane_, relaxed);
    observed = voxel_filter(back_project(frame.depth_m, mask, camera, config_.pixel_stride), config_.voxel_leaf_m);
  }
  Attempt attempt = register_points(frame, observed, prior);
  attempt.result.score_2d = score;
  attempt.result.box = box;
  attempt.result.mask = mask;
  return attempt;
}

ThorGicpTracker::Attempt ThorGicpTracker::register_points(const RgbdFrame& frame, const PointCloud& observed,
                                                          const Pose& start) const {
  Attempt attempt;
  TrackResult& result = attempt.result;
  result.T_world_object = start;
  result.observed_points = static_cast<int>(observed.size());
  if (static_cast<int>(observed.size()) < config_.min_points) return attempt;
  const auto t_reg = Clock::now();
  const RegistrationResult reg = registration_->align(observed, start);
  result.ms_registration = ms_since(t_reg);
  result.fitness_rmse_m = reg.rmse_m;
  result.inlier_ratio = reg.inlier_ratio;

  // Directions the visible surface leaves free are held by the centroid of the observation.
  const Pose T = hold_free_directions(frame, observed, reg.T_world_template, attempt.unchecked_turns);

  // Judge the fit: close pairs, most observed points explained, no template point where the camera
  // sees free space, the box not sunk into the table; a jump is implausible only while tracking.
  attempt.see_through = see_through_fraction(template_object_, T, frame, config_.see_through_band_m,
                                              config_.see_through_window_px);
  double lowest_m = 1e9;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d corner((c & 1) ? template_max_.x() : template_min_.x(),
                                 (c & 2) ? template_max_.y() : template_min_.y(),
                                 (c & 4) ? template_max_.z() : template_min_.z());
    lowest_m = std::min(lowest_m, table_plane_.head<3>().dot(T * corner) + table_plane_[3]);
  }
  const double jump = (T.translation() - T_world_object_.translation()).norm();
  attempt.cost = reg.rmse_m / config_.max_rmse_m + (1.0 - reg.inlier_ratio) +
                 attempt.see_through / config_.max_see_through_fraction;
  attempt.trusted = reg.rmse_m <= config_.max_rmse_m && reg.inlier_ratio >= config_.min_inlier_ratio &&
                    attempt.see_through <= config_.max_see_through_fraction &&
                    -lowest_m <= config_.max_table_penetration_m && (lost_ || jump <= config_.max_jump_m);
  if (attempt.trusted) result.T_world_object = T;
  return attempt;
}

Pose ThorGicpTracker::hold_free_directions(const RgbdFrame& frame, const PointCloud& observed, const Pose& T,
                                           std::optional<Eigen::Matrix3d>& unchecked_turns) const {
  if ((config_.free_direction_eigenvalue <= 0.0 && config_.free_rotation_eigenvalue <= 0.0 &&
       config_.unchecked_turn_eigenvalue <= 0.0) ||
      observed.empty()) {
    return T;
  }
  const CameraModel& camera = frame.camera;

  // The template points the camera should see at T and that no occluder hides, with their normals.
  const Pose T_cam_world = camera.T_world_cam.inverse();
  const std::vector<int> visible = visible_points(template_object_, T, camera);
  std::vector<Eigen::Vector3d> points, normals;
  // The part of `points` where the camera measured a depth: the hold below compares its centroid
  // with the observation's. Where there is no depth (a hole, a dropout, the robot's own pixels
  // taken out by the self-filter) the observation has no points either, and a centroid over the
  // whole visible part would reach there: with the hand in front of a box's top, the hold pulled
  // the box down its sides 3-10 mm a frame until it reached into the table and the fit was lost.
  Eigen::Vector3d seen_sum = Eigen::Vector3d::Zero();
  int seen = 0;
  int hidden = 0;
  for (const int i : visible) {
    const Eigen::Vector3d p_world = T * template_object_[static_cast<std::size_t>(i)];
    const Eigen::Vector3d p = T_cam_world * p_world;
    const Eigen::Vector2d uv = camera.project(p);
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    if (u < 0 || v < 0 || u >= frame.depth_m.cols || v >= frame.depth_m.rows) continue;
    const float z = frame.depth_m.at<float>(v, u);
    if (z > 0.0f && z < p.z() - config_.mask.occluder_margin_m) {  // behind an occluder
      ++hidden;
      continue;
    }
    points.push_back(p_world);
    normals.push_back(T.linear() * template_normals_[static_cast<std::size_t>(i)]);
    if (z > 0.0f) seen_sum += p_world, ++seen;
  }
  if (static_cast<int>(points.size()) < config_.min_points) return T;
  const double count = static_cast<double>(points.size());
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) centroid += p;
  centroid /= count;

  // Free translations: directions v with a small mean (n . v)^2. Along each, the seen part's
  // centroid is moved onto the observation's (bounded); not while the object is partly hidden,
  // because then the visible part is a biased piece of it.
  Eigen::Matrix3d H_translation = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& n : normals) H_translation += n * n.transpose();
  H_translation /= count;
  Eigen::Vector3d observed_centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : observed) observed_centroid += p;
  observed_centroid /= static_cast<double>(observed.size());
  const bool partly_hidden = hidden > config_.max_hidden_for_free_hold * static_cast<double>(visible.size());
  const bool hold = !partly_hidden && seen >= config_.min_points;
  const Eigen::Vector3d seen_centroid = hold ? Eigen::Vector3d(seen_sum / static_cast<double>(seen)) : Eigen::Vector3d::Zero();
  Pose held = T;
  std::vector<Eigen::Vector3d> free_translations;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> translations(H_translation);
  for (int k = 0; k < 3; ++k) {
    if (translations.eigenvalues()[k] >= config_.free_direction_eigenvalue) continue;
    const Eigen::Vector3d direction = translations.eigenvectors().col(k);
    free_translations.push_back(direction);
    if (!hold) continue;
    const double offset = direction.dot(observed_centroid - seen_centroid);
    held.translation() += std::clamp(offset, -config_.max_free_shift_m, config_.max_free_shift_m) * direction;
  }

  // Free rotations: the information of small motions (w, v) about the centroid, w scaled by the
  // visible part's size, with the free translations counted as known. A remaining null motion that
  // turns is a rotation about an axis the surface does not show (a can's axis, a disc's normal):
  // it keeps the last pose's value instead of drifting.
  double size2_m2 = 0.0;
  for (const Eigen::Vector3d& p : points) size2_m2 += (p - centroid).squaredNorm();
  const double size_m = std::sqrt(std::max(size2_m2 / count, 1e-12));
  Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
  for (std::size_t i = 0; i < points.size(); ++i) {
    Eigen::Matrix<double, 6, 1> J;
    J << (points[i] - centroid).cross(normals[i]) / size_m, normals[i];
    H += J * J.transpose();
  }
  H /= count;
  for (const Eigen::Vector3d& direction : free_translations) {
    Eigen::Matrix<double, 6, 1> u = Eigen::Matrix<double, 6, 1>::Zero();
    u.tail<3>() = direction;
    H += u * u.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> motions(H);
  // The weakly constrained turns (eigenvalues ascending), their axes made orthonormal: the prediction's.
  unchecked_turns = Eigen::Matrix3d::Zero();
  for (int k = 0; k < 6 && motions.eigenvalues()[k] < config_.unchecked_turn_eigenvalue; ++k) {
    const Eigen::Vector3d w = motions.eigenvectors().col(k).head<3>();
    if (w.squaredNorm() < 0.5) continue;
    const Eigen::Vector3d rest = w - *unchecked_turns * w;
    if (rest.norm() > 1e-6) *unchecked_turns += rest.normalized() * rest.normalized().transpose();
  }
  for (int k = 0; k < 6; ++k) {
    const Eigen::Matrix<double, 6, 1> motion = motions.eigenvectors().col(k);
    if (motions.eigenvalues()[k] >= config_.free_rotation_eigenvalue || motion.head<3>().squaredNorm() < 0.5) continue;
    // The rotation axis: direction w, through the point q where the motion's velocity vanishes.
    const Eigen::Vector3d omega = motion.head<3>() / size_m;
    const Eigen::Vector3d axis = omega.normalized();
    const Eigen::Vector3d q = held * (T.inverse() * centroid) + omega.cross(motion.tail<3>()) / omega.squaredNorm();
    const Eigen::AngleAxisd turned(held.linear() * T_world_object_.linear().transpose());
    const double angle = turned.angle() * turned.axis().dot(axis);
    held = Eigen::Translation3d(q) * Eigen::AngleAxisd(-angle, axis) * Eigen::Translation3d(-q) * held;
  }
  return held;
}

ThorGicpTracker::Attempt ThorGicpTracker::recover(const RgbdFrame& frame, const cv::Rect2d& box, const Pose& prior,
                                                  double score) const {
  const CameraModel& camera = frame.camera;
  Attempt best;
  best.result.T_world_object = prior;
  best.result.score_2d = score;
  best.result.box = box;

  // Region: the 2D box (alone after a whole-image re-detection) and the prediction's projection.
  const cv::Rect2d predicted_box = project_bounds(template_min_, template_max_, prior, camera);
  const bool box_ok = score >= config_.min_score_2d && box.area() > 0.0;
  const cv::Rect2d search = box_ok ? (box | predicted_box) : predicted_box;
  const cv::Rect region = to_int(inflate(search, config_.recovery_region_inflation), frame.depth_m.size());
  if (region.area() == 0) return best;

  // Mask without the prediction: target-coloured pixels above the table; the largest connected part.
  cv::Mat candidates(frame.depth_m.size(), CV_8UC1, cv::Scalar(0));
  const cv::Mat ratio = colour_.ratio(frame.rgb, region);
  for (int y = region.y; y < region.y + region.height; ++y) {
    const float* depth = frame.depth_m.ptr<float>(y);
    std::uint8_t* out = candidates.ptr<std::uint8_t>(y);
    for (int x = region.x; x < region.x + region.width; ++x) {
      const float z = depth[x];
      if (!(z > 0.0f) || !std::isfinite(z)) continue;
      if (ratio.at<float>(y - region.y, x - region.x) < config_.mask.colour_min_ratio) continue;
      const Eigen::Vector3d p = camera.back_project_world(x, y, z);
      if (table_plane_.head<3>().dot(p) + table_plane_[3] < config_.mask.table_margin_m) continue;
      out[x] = 255;
    }
  }
  cv::Mat labels, stats, centroids;
  const int n_labels = cv::connectedComponentsWithStats(candidates, labels, stats, centroids, 8, CV_32S);
  int largest = 0;
  for (int i = 1; i < n_labels; ++i) {
    if (largest == 0 || stats.at<int>(i, cv::CC_STAT_AREA) > stats.at<int>(largest, cv::CC_STAT_AREA)) largest = i;
  }
  if (largest == 0) return best;
  best.result.mask = labels == largest;
  const PointCloud observed = voxel_filter(back_project(frame.depth_m, best.result.mask, camera, config_.pixel_stride),
                                           config_.voxel_leaf_m);
  best.result.observed_points = static_cast<int>(observed.size());
  if (static_cast<int>(observed.size()) < config_.min_points) return best;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : observed) centroid += p;
  centroid /= static_cast<double>(observed.size());

  // One start per rotation of the box frame: the part of the template that rotation shows to the
  // camera is centred on the observed points (the object's centre lies behind the visible surface).
  const Eigen::Vector3d eye = camera.T_world_cam.translation();
  const Eigen::Vector3d ray = (centroid - eye).normalized();
  const Eigen::Vector3d centre_guess = centroid + ray * 0.5 * (template_max_ - template_min_).minCoeff();
  std::vector<Attempt> fits;
  double ms = 0.0;
  for (const Eigen::Matrix3d& S : template_rotations(config_.complete_back_half_turn)) {
    Pose start = Pose::Identity();
    start.linear() = prior.linear() * S;
    start.translation() = centre_guess;
    start.translation() = centroid - start.linear() * visible_centroid(template_object_, start, camera);
    Attempt fit = register_points(frame, observed, start);
    ms += fit.result.ms_registration;
    fits.push_back(std::move(fit));
  }

  // The best fit; among fits as good (a symmetric shape fits several ways) the least turned one.
  double best_cost = 1e9;
  for (const Attempt& fit : fits) {
    if (fit.trusted) best_cost = std::min(best_cost, fit.cost);
  }
  double best_turn = 1e9;
  for (Attempt& fit : fits) {
    if (!fit.trusted || fit.cost > best_cost + config_.recovery_tie_cost) continue;
    const double turn = rotation_angle_rad(fit.result.T_world_object.linear(), prior.linear());
    if (turn < best_turn) {
      best_turn = turn;
      cv::Mat mask = best.result.mask;
      best = std::move(fit);
      best.result.mask = mask;
    }
  }
  best.result.score_2d = score;
  best.result.box = box;
  best.result.ms_registration = ms;
  return best;
}

}  // namespace thorgrasp::perception
