#include "app/track_eval.hpp"

#include <chrono>
#include <cstdio>
#include <fstream>
#include <stdexcept>

#include "app/episode.hpp"
#include "app/episode_summary.hpp"
#include "app/metrics.hpp"
#include "app/output.hpp"
#include "app/plot.hpp"
#include "app/target_detection.hpp"
#include "physics/world.hpp"
#include "physics/media.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

namespace {
using Clock = std::chrono::steady_clock;
using nlohmann::json;


// Per-tracker record of one frame.
struct FrameRecord {
  double t_s;
  PoseError error;
  bool lost;
  double ms;
  double visible_fraction;
};

// Feeds every tracking frame of the episode, with the episode's kinematic-map guess, to each
// compared tracker and scores it against ground truth.
class TrackerComparison : public EpisodeSubscriber {
 public:
  TrackerComparison(std::vector<std::unique_ptr<perception::ObjectTracker>>& trackers, std::size_t target,
                    physics::Symmetry symmetry)
      : trackers_(trackers), symmetry_(symmetry), visibility_(target), records(trackers.size()) {}

  void on_frame(const Episode& episode, const SensedFrame& frame) override {
    const perception::RgbdFrame& image = frame.camera.render.frame;
    const TargetDetection& start = *episode.tracker().detection;
    const double visible = visibility_.fraction(frame.camera);
    const Eigen::Isometry3d T_true = episode.world().object_pose(episode.model().target);
    const std::optional<perception::Pose> guess = frame.track ? frame.track->guess : std::nullopt;
    for (std::size_t k = 0; k < trackers_.size(); ++k) {
      const auto t0 = Clock::now();
      perception::TrackResult result;
      if (frame.camera.index == 0) {
        trackers_[k]->initialize(image, start.object);
        result.T_world_object = start.object.T_world_box;
      } else {
        result = trackers_[k]->track(image, guess);
      }
      const double ms = ms_since(t0);
      records[k].push_back({frame.camera.t_s, pose_error(result.T_world_object * start.T_detected_true, T_true, symmetry_),
                            result.lost, frame.camera.index == 0 ? 0.0 : ms, visible});
    }
    // Occluded intervals (for the plot): while an occluder is active.
    occluded.clear();
    for (const physics::EventState& e : episode.world().events()) {
      if (e.type == "occluder" && e.start_s >= 0.0) occluded.emplace_back(e.start_s, e.end_s >= 0.0 ? e.end_s : frame.camera.t_s);
    }
    frames = frame.camera.index + 1;
  }

 private:
  std::vector<std::unique_ptr<perception::ObjectTracker>>& trackers_;
  physics::Symmetry symmetry_;
  TargetVisibility visibility_;

 public:
  std::vector<std::vector<FrameRecord>> records;
  std::vector<std::pair<double, double>> occluded;
  std::uint64_t frames = 0;
};
}  // namespace

json run_track_eval(const Scene& scene, const TrackEvalOptions& options) {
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
  for (const std::string& name : options.trackers) {
    const TrackerKind kind = parse_tracker(name);
    if (kind == TrackerKind::None) throw std::invalid_argument("track-eval compares trackers: 'none' is not one");
    trackers.push_back(make_tracker(kind, scene.tracker));
  }

  // Run the episode (closed loop when the scene has grasp tasks: the robots move as in `run`, the
  // episode's own THOR + G-ICP drives them) and feed every tracking frame, with the same
  // kinematic-map guess, to each compared tracker.
  bool grasping = false;
  for (const RobotTask& task : scene.tasks) grasping = grasping || task.grasp.has_value();
  const EpisodeModel model = make_episode_model(
      scene, {options.duration_s, grasping ? TrackerKind::ThorGicp : TrackerKind::None, target, true});
  Episode episode(model);
  EpisodeMetrics episode_metrics;
  episode.subscribe(episode_metrics);
  TrackerComparison comparison(trackers, target, symmetry);
  episode.subscribe(comparison);
  while (!episode.done()) episode.step();
  const json episode_summary = episode_metrics.summary(episode, 1.0);
  const std::vector<std::vector<FrameRecord>>& records = comparison.records;
  const std::vector<std::pair<double, double>>& occluded = comparison.occluded;
  const std::uint64_t frame = comparison.frames;
  const json& start_error = episode.tracker().detection->error;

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
    physics::write_image(*options.plot, image);
  }
  if (options.summary) {
    open_output(*options.summary, "summary") << summary.dump(2) << '\n';
  }
  return summary;
}

}  // namespace thorgrasp::app
