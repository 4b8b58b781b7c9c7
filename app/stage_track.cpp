// The track stage: THOR + G-ICP (or the baseline) follows the target into each camera frame.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <optional>

#include "app/metrics.hpp"
#include "app/stages.hpp"
#include "perception/detection.hpp"
#include "perception/particle_tracker.hpp"
#include "perception/thor_gicp_tracker.hpp"

namespace thorgrasp::app {

std::unique_ptr<perception::ObjectTracker> make_tracker(TrackerKind kind, const perception::TrackerConfig& config) {
  switch (kind) {
    case TrackerKind::None: return nullptr;
    case TrackerKind::ThorGicp: return std::make_unique<perception::ThorGicpTracker>(config.thor_gicp);
    case TrackerKind::ThorGicpPcl: {
      perception::ThorGicpConfig thor_gicp = config.thor_gicp;
      thor_gicp.registration_backend = perception::RegistrationBackend::Pcl;
      return std::make_unique<perception::ThorGicpTracker>(thor_gicp);
    }
    case TrackerKind::Particle: return perception::make_particle_tracker(config.particle);
  }
  return nullptr;
}

std::vector<grasp::SelfFilter> make_tracker_self_filters(const EpisodeModel& model, const RobotsInView& robots) {
  std::vector<grasp::SelfFilter> filters;
  if (!model.scene.tracker.self_filter.enabled) return filters;
  for (const grasp::CollisionModel& collision : robots.collision)
    filters.emplace_back(collision, model.scene.tracker.self_filter.padding_m);
  return filters;
}

namespace {

// Whether a point lies inside one of the robots' self-filters.
bool on_a_robot(const std::vector<grasp::SelfFilter>& filters, const Eigen::Vector3d& p_world) {
  return std::any_of(filters.begin(), filters.end(), [&](const grasp::SelfFilter& f) { return f.contains(p_world); });
}

// The pixels the target may cover: its last cuboid's image doubled in size and grown by 16 px
// (it moves between frames, and its mask is cut from a region around it); the whole image when
// there is none or a corner lies behind the camera.
cv::Rect target_region(const perception::CameraModel& camera, const std::optional<grasp::TrackedCuboid>& last) {
  const cv::Rect image(0, 0, camera.K.width, camera.K.height);
  if (!last) return image;
  const Eigen::Isometry3d T_cam_box = camera.T_world_cam.inverse() * last->T_world_box;
  double u0 = std::numeric_limits<double>::infinity(), v0 = u0, u1 = -u0, v1 = -u0;
  for (int corner = 0; corner < 8; ++corner) {
    const Eigen::Vector3d s((corner & 1) ? 1.0 : -1.0, (corner & 2) ? 1.0 : -1.0, (corner & 4) ? 1.0 : -1.0);
    const Eigen::Vector3d p = T_cam_box * Eigen::Vector3d(s.cwiseProduct(last->size_m));  // doubled: +-size, not +-size/2
    if (p.z() <= 1e-3) return image;
    const Eigen::Vector2d uv = camera.project(p);
    u0 = std::min(u0, uv.x()), u1 = std::max(u1, uv.x()), v0 = std::min(v0, uv.y()), v1 = std::max(v1, uv.y());
  }
  constexpr double kMarginPx = 16.0;
  const auto clamp = [](double x, int hi) { return static_cast<int>(std::clamp(x, 0.0, static_cast<double>(hi))); };
  const int c0 = clamp(std::floor(u0 - kMarginPx), camera.K.width), c1 = clamp(std::ceil(u1 + kMarginPx) + 1, camera.K.width);
  const int r0 = clamp(std::floor(v0 - kMarginPx), camera.K.height), r1 = clamp(std::ceil(v1 + kMarginPx) + 1, camera.K.height);
  return cv::Rect(c0, r0, c1 - c0, r1 - r0) & image;
}

/// A robot shape's bounding sphere in the camera frame and the pixels its points can be seen at.
struct SphereInView {
  const grasp::SelfFilter* filter;
  std::size_t shape;
  Eigen::Vector3d centre_cam;
  double radius_squared;
  double z_min, z_max;  ///< camera depths the sphere spans
  int u_min, u_max;     ///< columns, inclusive
  int v_min, v_max;     ///< rows, inclusive
};

/// Every robot shape's bounding sphere (grasp::SelfFilter::bounds) as the camera sees it, a
/// little larger than the filter's so that rounding never loses a point contains() would take:
/// its image rectangle is that of the sphere's bounding box, one pixel wider on each side, or the
/// whole image when the sphere reaches the camera's plane.
std::vector<SphereInView> spheres_in_view(const std::vector<grasp::SelfFilter>& filters,
                                          const perception::CameraModel& camera) {
  constexpr double kSlackM = 1e-6;
  const perception::CameraIntrinsics& K = camera.K;
  const Eigen::Isometry3d T_cam_world = camera.T_world_cam.inverse();
  std::vector<SphereInView> spheres;
  for (const grasp::SelfFilter& filter : filters) {
    const std::vector<grasp::SelfFilter::Bound> bounds = filter.bounds();
    for (std::size_t shape = 0; shape < bounds.size(); ++shape) {
      const Eigen::Vector3d c = T_cam_world * bounds[shape].centre_world;
      const double r = bounds[shape].radius_m + kSlackM;
      SphereInView s{&filter, shape, c, r * r, c.z() - r, c.z() + r, 0, K.width - 1, 0, K.height - 1};
      if (s.z_max <= 0.0) continue;  // behind the camera: no pixel sees it
      if (s.z_min > kSlackM) {
        // x / z over the box |x - cx|, |y - cy|, |z - cz| <= r with z > 0 is extreme at its corners
        const auto extent = [&](double centre, double f, double principal, int size, int& lo, int& hi) {
          const double a = (centre - r) / s.z_min, b = (centre - r) / s.z_max;
          const double c1 = (centre + r) / s.z_min, d = (centre + r) / s.z_max;
          // Clamped to one past the image's edge: a sphere off the image has lo > hi
          lo = static_cast<int>(std::clamp(std::floor(f * std::min(a, b) + principal) - 1.0, 0.0, static_cast<double>(size)));
          hi = static_cast<int>(std::clamp(std::ceil(f * std::max(c1, d) + principal) + 1.0, -1.0, size - 1.0));
        };
        extent(c.x(), K.fx, K.cx, K.width, s.u_min, s.u_max);
        extent(c.y(), K.fy, K.cy, K.height, s.v_min, s.v_max);
        if (s.u_max < s.u_min || s.v_max < s.v_min) continue;
      }
      spheres.push_back(s);
    }
  }
  return spheres;
}

}  // namespace

perception::RgbdFrame without_robot_points(const perception::RgbdFrame& frame,
                                           const std::vector<grasp::SelfFilter>& filters,
                                           const std::optional<grasp::TrackedCuboid>& last, int* removed) {
  perception::RgbdFrame out = frame;
  out.depth_m = frame.depth_m.clone();
  int n = 0;
  const cv::Rect region = target_region(frame.camera, last);
  // A point outside every shape's sphere is on no robot: a pixel's point goes into the world only
  // for the shapes whose sphere holds it, and each of those tests it (on_a_robot asks every shape)
  const perception::CameraIntrinsics& K = frame.camera.K;
  const std::vector<SphereInView> spheres = spheres_in_view(filters, frame.camera);
  std::vector<const SphereInView*> in_row;
  for (int v = region.y; v < region.y + region.height; ++v) {
    in_row.clear();
    for (const SphereInView& s : spheres) {
      if (v >= s.v_min && v <= s.v_max && s.u_max >= region.x && s.u_min < region.x + region.width) in_row.push_back(&s);
    }
    if (in_row.empty()) continue;
    const double y_per_z = (v - K.cy) / K.fy;
    float* row = out.depth_m.ptr<float>(v);
    for (int u = region.x; u < region.x + region.width; ++u) {
      const float z = row[u];
      if (!(z > 0.0f) || !std::isfinite(z)) continue;
      const Eigen::Vector3d p_cam((u - K.cx) / K.fx * z, y_per_z * z, z);
      std::optional<Eigen::Vector3d> p_world;
      for (const SphereInView* s : in_row) {
        if (u < s->u_min || u > s->u_max || z < s->z_min || z > s->z_max ||
            (p_cam - s->centre_cam).squaredNorm() > s->radius_squared) continue;
        if (!p_world) p_world = frame.camera.back_project_world(u, v, z);
        if (!s->filter->near(s->shape, *p_world)) continue;
        row[u] = 0.0f;
        ++n;
        break;
      }
    }
  }
  if (removed) *removed = n;
  return out;
}

SelfFiltered filter_robot_points(TrackerState& state, const perception::RgbdFrame& frame, const RobotsInView& robots,
                                 const std::optional<grasp::TrackedCuboid>& last) {
  SelfFiltered out;
  if (state.self_filters.empty()) {
    state.input.depth_m = frame.depth_m;
    return out;
  }
  const auto start = std::chrono::steady_clock::now();
  for (std::size_t r = 0; r < state.self_filters.size(); ++r) state.self_filters[r].update(robots.kinematics[r]);
  state.input.depth_m = without_robot_points(frame, state.self_filters, last, &out.robot_points).depth_m;
  out.ms = ms_since(start);
  return out;
}

TrackOutput track(TrackerState& state, const CameraFrame& frame, const std::optional<perception::Pose>& guess,
                  const std::function<void()>& depth_ready) {
  TrackOutput out;
  const auto start = std::chrono::steady_clock::now();
  if (frame.index == 0) {
    // The first frame: the tracker takes the detected box as its template.
    depth_ready();
    state.tracker->initialize(state.input, state.detection->object);
    out.result.T_world_object = state.detection->object.T_world_box;
  } else {
    out.guess = guess;
    out.result = state.tracker->track_as_depth_arrives(state.input, guess, depth_ready);
    out.ms = ms_since(start) - out.result.ms_depth_wait;
  }
  // What the controllers see: the tracked cuboid with the detected size, nothing while lost.
  if (!out.result.lost) out.cuboid = grasp::TrackedCuboid{out.result.T_world_object, state.detection->object.size_m};
  return out;
}

std::vector<perception::DetectedObject> detect_without_robots(const perception::RgbdFrame& top_down,
                                                           const perception::DetectionConfig& config,
                                                           const std::vector<grasp::SelfFilter>& self_filters) {
  if (self_filters.empty()) return perception::detect_objects(top_down, config);
  return perception::detect_objects(top_down, config,
                                    [&](const Eigen::Vector3d& p_world) { return on_a_robot(self_filters, p_world); });
}

void redetect(TrackerState& state, const EpisodeModel& model, const physics::World& world, physics::WorldView& view,
              const CameraFrame& frame, TrackOutput& out) {
  const perception::DetectionConfig& config = model.scene.tracker.detection;
  const physics::CameraSpec* camera = model.scene.camera_with_role(physics::CameraSpec::Role::Detection);
  if (!out.result.lost || !camera || config.redetect_interval_s <= 0.0 || frame.t_s < state.next_redetect_s) return;
  state.next_redetect_s = frame.t_s + config.redetect_interval_s;
  const physics::RenderOutput top = view.render(*camera, world, state.redetect_rng);
  // Without the robots' own points (the self-filters track() updated this tick): from above, the
  // hand over the table is an object of about the target's size, and the nearest to where the
  // target was lost.
  const std::vector<perception::DetectedObject> detected = detect_without_robots(top.frame, config, state.self_filters);
  // Every detection of the target's size, nearest the last estimate first, until one re-acquires:
  // the nearest may be a person's hand of about the target's size beside it.
  const Eigen::Vector3d& size_m = state.detection->object.size_m;
  std::optional<perception::Pose> pose;
  for (const std::size_t i : perception::match_detections(detected, size_m, out.result.T_world_object.translation(),
                                                          config.match_size_tolerance, config.match_size_floor_m)) {
    if ((pose = state.tracker->reacquire(state.input, detected[i]))) break;
  }
  if (!pose) return;
  out.result.T_world_object = *pose;
  out.result.lost = false;
  out.cuboid = grasp::TrackedCuboid{*pose, size_m};
  ++state.reacquisitions;
}

}  // namespace thorgrasp::app
