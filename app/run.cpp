#include "app/run.hpp"

#include <chrono>
#include <cstdio>
#include <memory>

#include "app/episode.hpp"
#include "app/episode_log.hpp"
#include "app/episode_summary.hpp"
#include "app/episode_video.hpp"
#include "app/output.hpp"

namespace thorgrasp::app {

nlohmann::json run_episode(const Scene& scene, const RunOptions& options) {
  using Clock = std::chrono::steady_clock;
  const auto wall_start = Clock::now();
  const auto wall_s = [&] { return std::chrono::duration<double>(Clock::now() - wall_start).count(); };

  // The episode and what listens to it.
  const EpisodeModel model = make_episode_model(scene, {options.duration_s, options.tracker, options.target, false});
  Episode episode(model);
  EpisodeMetrics metrics;
  episode.subscribe(metrics);
  std::unique_ptr<EpisodeVideo> video;
  if (options.video) episode.subscribe(*(video = std::make_unique<EpisodeVideo>(*options.video, model)));
  std::unique_ptr<EpisodeLog> log;
  if (options.log) episode.subscribe(*(log = std::make_unique<EpisodeLog>(*options.log)));

  // Tick by tick to the end, with progress on stderr every 2 s of wall time.
  double last_progress_s = 0.0;
  while (!episode.done()) {
    episode.step();
    if (options.progress && wall_s() - last_progress_s > 2.0) {
      last_progress_s = wall_s();
      std::fprintf(stderr, "\r[thorgrasp] t = %6.2f / %.2f s  (%3.0f %%, %.2fx real time)", episode.time(), model.duration_s,
                   100.0 * episode.time() / model.duration_s, episode.time() / last_progress_s);
    }
  }
  if (options.progress && last_progress_s > 0.0) std::fprintf(stderr, "\n");

  if (video) video->finish();  // every frame encoded: the wall time includes the video's tail
  nlohmann::json summary = metrics.summary(episode, wall_s());
  if (video) {
    summary["video"] = video->summary();
    summary["stages_ms"].update(video->stage_times());
  }
  if (options.summary) write_atomically(*options.summary, summary.dump(2) + '\n', "summary");  // complete or absent
  return summary;
}

}  // namespace thorgrasp::app
