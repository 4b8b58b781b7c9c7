#include "app/track_eval.hpp"

#include <chrono>
#include <cstdio>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

#include "app/episode.hpp"
#include "app/metrics.hpp"
#include "app/output.hpp"
#include "app/plot.hpp"
#include "app/target_detection.hpp"
#include "perception/particle_tracker.hpp"
#include "perception/thor_gicp_tracker.hpp"
#include "physics/world.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

namespace {
using Clock = std::chrono::steady_clock;
using nlohmann::json;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Per-tracker record of one frame.
struct FrameRecord {
  double t_s;
  PoseError error;
  bool lost;
  double ms;
  double visible_fraction;
};
}  // namespace

std::unique_ptr<perception::ObjectTracker> make_tracker(const std::string& name, const perception::TrackerConfig& config) {
  if (name == "thor-gicp" || name == "thor-gicp-pcl") {
    perception::ThorGicpConfig thor_gicp = config.thor_gicp;
    if (name == "thor-gicp-pcl") thor_gicp.registration_backend = "pcl";
    return std::make_unique<perception::ThorGicpTracker>(thor_gicp);
  }
  if (name == "particle") return perception::make_particle_tracker(config.particle);
  throw std::invalid_argument("unknown tracker '" + name + "' (expected thor-gicp, thor-gicp-pcl or particle)");
}

json run_track_eval(const physics::Scene& scene, const TrackEvalOptions& options) {
  // The target and the cameras.
  std::size_t target = 0;
  if (!options.object.empty()) {
    const auto found = scene.find_object(options.object);
    if (!found) throw std::invalid_argument(scene.file.string() + ": no object named '" + options.object + "'");
    target = *found;
  }
  if (scene.objects.empty()) throw std::invalid_argument(scene.file.string() + ": the scene has no objects to track");
  const physics::Symmetry symmetry = scene.objects[target].symmetry;

  std::vector<std::unique_ptr<perception::ObjectTracker>> trackers;
  for (const std::string& name : options.trackers) trackers.push_back(make_tracker(name, scene.tracker));

  // Run the episode (closed loop when the scene has grasp tasks: the robots move as in `run`, the
  // episode's own THOR + G-ICP drives them) and feed every tracking frame, with the same
  // kinematic-map guess, to each compared tracker.
  bool grasping = false;
  for (const physics::RobotSpec& robot : scene.robots) grasping = grasping || robot.grasp.has_value();
  EpisodeOptions episode;
  episode.duration_s = options.duration_s;
  episode.progress = options.progress;
  episode.tracker = grasping ? "thor-gicp" : "none";
  episode.target = target;
  std::vector<std::vector<FrameRecord>> records(trackers.size());
  std::uint64_t frame = 0;
  double visible_at_start = 1.0;
  std::vector<std::pair<double, double>> occluded;
  json start_error;
  episode.on_frame = [&](const FrameTap& tap) {
    const physics::RenderOutput& out = *tap.camera;
    const double visible = cv::countNonZero(out.segmentation == physics::segment::object(target));
    if (tap.frame == 0) {
      visible_at_start = std::max(1.0, visible);
      start_error = tap.start->error;
    }
    const Eigen::Isometry3d T_true = tap.world->object_pose(target);
    for (std::size_t k = 0; k < trackers.size(); ++k) {
      const auto t0 = Clock::now();
      perception::TrackResult result;
      if (tap.frame == 0) {
        trackers[k]->initialize(out.frame, tap.start->object);
        result.T_world_object = tap.start->object.T_world_box;
      } else {
        result = trackers[k]->track(out.frame, tap.guess);
      }
      const double ms = ms_since(t0);
      records[k].push_back({tap.t_s, pose_error(result.T_world_object * tap.start->T_detected_true, T_true, symmetry),
                            result.lost, tap.frame == 0 ? 0.0 : ms, visible / visible_at_start});
    }
    // Occluded intervals (for the plot): while an occluder is active.
    occluded.clear();
    for (const physics::EventState& e : tap.world->events()) {
      if (e.type == "occluder" && e.start_s >= 0.0) occluded.emplace_back(e.start_s, e.end_s >= 0.0 ? e.end_s : tap.t_s);
    }
    frame = tap.frame + 1;
  };
  const json episode_summary = run_episode(scene, episode);

  // Summary.
  json summary = {{"scene", scene.file.string()}, {"seed", scene.seed}, {"object", scene.objects[target].name},
                  {"frames", frame}, {"detection_error", start_error}};
  if (grasping) {
    summary["closed_loop"] = {{"success", episode_summary.value("success", json(nullptr))},
                              {"failure", episode_summary.value("failure", json(nullptr))}};
  }
  summary["occluded_intervals_s"] = occluded;
  double min_visible = 1.0;
  if (!records.empty()) {
    for (const FrameRecord& r : records.front()) min_visible = std::min(min_visible, r.visible_fraction);
  }
  summary["min_visible_fraction"] = min_visible;  // of the target's pixels at the first frame
  for (std::size_t k = 0; k < trackers.size(); ++k) {
    std::vector<double> position, rotation, ms;
    int lost = 0;
    for (std::size_t i = 1; i < records[k].size(); ++i) {
      position.push_back(records[k][i].error.position_m);
      rotation.push_back(records[k][i].error.rotation_rad);
      ms.push_back(records[k][i].ms);
      lost += records[k][i].lost ? 1 : 0;
    }
    const Stats ms_stats = stats(ms);
    summary["trackers"][options.trackers[k]] = {{"position_error_m", to_json(stats(position))},
                                                {"rotation_error_rad", to_json(stats(rotation))},
                                                {"lost_frames", lost},
                                                {"ms_per_frame", {{"median", ms_stats.median}, {"p95", ms_stats.p95}}}};
  }

  // CSV: one row per frame and tracker.
  if (options.csv) {
    std::ofstream csv = open_output(*options.csv, "CSV");
    csv << "frame,t_s,tracker,position_error_m,rotation_error_rad,lost,ms,visible_fraction\n";
    for (std::size_t k = 0; k < trackers.size(); ++k) {
      for (std::size_t i = 0; i < records[k].size(); ++i) {
        const FrameRecord& r = records[k][i];
        csv << i << ',' << r.t_s << ',' << options.trackers[k] << ',' << r.error.position_m << ','
            << r.error.rotation_rad << ',' << (r.lost ? 1 : 0) << ',' << r.ms << ',' << r.visible_fraction << '\n';
      }
    }
  }

  // Plot: the paper's figure, error over time per tracker, occlusion shaded.
  if (options.plot) {
    const cv::Scalar colours[] = {{200, 90, 20}, {40, 40, 220}, {40, 160, 40}, {150, 40, 150}};
    Panel position{"position error (mm)", {}, occluded};
    Panel rotation{"rotation error (deg)", {}, occluded};
    for (std::size_t k = 0; k < trackers.size(); ++k) {
      Series p{options.trackers[k], {}, {}, colours[k % 4]};
      Series r = p;
      for (const FrameRecord& rec : records[k]) {
        p.x.push_back(rec.t_s);
        p.y.push_back(1e3 * rec.error.position_m);
        r.x.push_back(rec.t_s);
        r.y.push_back(rec.error.rotation_rad * 180.0 / M_PI);
      }
      position.series.push_back(p);
      rotation.series.push_back(r);
    }
    const cv::Mat image = plot_panels("tracking error: " + scene.name + " (" + scene.objects[target].name +
                                          "), occlusion shaded",
                                      "time (s)", {position, rotation});
    if (options.plot->has_parent_path()) std::filesystem::create_directories(options.plot->parent_path());
    if (!cv::imwrite(options.plot->string(), image)) throw std::runtime_error(options.plot->string() + ": cannot write the plot");
  }
  if (options.summary) {
    open_output(*options.summary, "summary") << summary.dump(2) << '\n';
  }
  return summary;
}

}  // namespace thorgrasp::app
