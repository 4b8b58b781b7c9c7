#include "app/stress_report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "app/output.hpp"
#include "app/plot.hpp"
#include "app/stress.hpp"
#include "physics/media.hpp"

namespace thorgrasp::app {

namespace {
namespace fs = std::filesystem;
using nlohmann::json;

std::string format(const char* pattern, double value) {
  char text[64];
  std::snprintf(text, sizeof text, pattern, value);
  return text;
}

void write_png(const fs::path& file, const cv::Mat& image) {
  fs::create_directories(file.parent_path());
  physics::write_image(file, image);
}

const auto kFont = cv::FONT_HERSHEY_SIMPLEX;

// One randomized parameter: its value and the outcome per episode.
struct Parameter {
  std::string name;  // the JSON pointer, with the element index for arrays
  std::vector<double> values;
  std::vector<bool> successes;
};

// The success rate over equal-width bins of a parameter, each with its Wilson interval and count.
cv::Mat success_panel(const Parameter& p, cv::Size size) {
  cv::Mat image(size, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 42, right = 10, top = 28, bottom = 34;
  const cv::Rect area(left, top, size.width - left - right, size.height - top - bottom);
  cv::rectangle(image, area, cv::Scalar(120, 120, 120), 1);
  std::string title = p.name;
  if (title.size() > 44) title = "..." + title.substr(title.size() - 41);
  cv::putText(image, title, {6, 16}, kFont, 0.4, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  for (double rate : {0.0, 0.5, 1.0}) {
    const int y = area.y + area.height - static_cast<int>(rate * area.height);
    cv::line(image, {area.x, y}, {area.x + area.width, y}, cv::Scalar(225, 225, 225), 1);
    cv::putText(image, format("%.1f", rate), {4, y + 4}, kFont, 0.35, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  }
  const auto [lo, hi] = std::minmax_element(p.values.begin(), p.values.end());
  const double v0 = *lo, v1 = *hi;
  cv::putText(image, format("%.3g", v0), {area.x, area.y + area.height + 14}, kFont, 0.35, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  cv::putText(image, format("%.3g", v1), {area.x + area.width - 40, area.y + area.height + 14}, kFont, 0.35,
              cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  constexpr int kBins = 5;
  std::vector<int> n(kBins, 0), s(kBins, 0);
  for (std::size_t i = 0; i < p.values.size(); ++i) {
    const int b = std::clamp(static_cast<int>((p.values[i] - v0) / std::max(v1 - v0, 1e-300) * kBins), 0, kBins - 1);
    ++n[b];
    s[b] += p.successes[i] ? 1 : 0;
  }
  for (int b = 0; b < kBins; ++b) {
    if (n[b] == 0) continue;
    const int x = area.x + static_cast<int>((b + 0.5) / kBins * area.width);
    const auto y_of = [&](double rate) { return area.y + area.height - static_cast<int>(rate * area.height); };
    const auto [w0, w1] = wilson95(s[b], n[b]);
    cv::line(image, {x, y_of(w0)}, {x, y_of(w1)}, cv::Scalar(200, 120, 40), 2, cv::LINE_AA);
    cv::circle(image, {x, y_of(static_cast<double>(s[b]) / n[b])}, 4, cv::Scalar(160, 60, 0), cv::FILLED, cv::LINE_AA);
    cv::putText(image, "n=" + std::to_string(n[b]), {x - 14, area.y + area.height + 28}, kFont, 0.32, cv::Scalar(90, 90, 90), 1,
                cv::LINE_AA);
  }
  return image;
}

cv::Mat grid(const std::vector<cv::Mat>& tiles, int columns) {
  if (tiles.empty()) return {};
  const int rows = (static_cast<int>(tiles.size()) + columns - 1) / columns;
  const cv::Size tile = tiles.front().size();
  cv::Mat out(rows * tile.height, columns * tile.width, CV_8UC3, cv::Scalar(255, 255, 255));
  for (std::size_t i = 0; i < tiles.size(); ++i) {
    const int r = static_cast<int>(i) / columns, c = static_cast<int>(i) % columns;
    tiles[i].copyTo(out(cv::Rect(c * tile.width, r * tile.height, tile.width, tile.height)));
  }
  return out;
}

cv::Mat histogram(const std::vector<double>& values, const std::string& title, const std::string& x_label) {
  cv::Mat image(300, 640, CV_8UC3, cv::Scalar(255, 255, 255));
  const cv::Rect area(50, 36, 570, 220);
  cv::rectangle(image, area, cv::Scalar(120, 120, 120), 1);
  cv::putText(image, title, {50, 24}, kFont, 0.55, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(image, x_label, {area.x + area.width / 2 - 60, 292}, kFont, 0.45, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  if (values.empty()) return image;
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  const double v0 = std::floor(*lo), v1 = std::max(std::ceil(*hi), v0 + 1.0);
  constexpr int kBins = 12;
  std::vector<int> counts(kBins, 0);
  for (double v : values) ++counts[std::clamp(static_cast<int>((v - v0) / (v1 - v0) * kBins), 0, kBins - 1)];
  const int top_count = *std::max_element(counts.begin(), counts.end());
  for (int b = 0; b < kBins; ++b) {
    const int x0 = area.x + b * area.width / kBins, x1 = area.x + (b + 1) * area.width / kBins - 2;
    const int h = static_cast<int>(static_cast<double>(counts[b]) / top_count * (area.height - 10));
    cv::rectangle(image, cv::Point(x0 + 1, area.y + area.height - h), cv::Point(x1, area.y + area.height), cv::Scalar(200, 140, 60),
                  cv::FILLED);
    if (counts[b] > 0) {
      cv::putText(image, std::to_string(counts[b]), {x0 + 4, area.y + area.height - h - 4}, kFont, 0.35, cv::Scalar(60, 60, 60), 1,
                  cv::LINE_AA);
    }
  }
  cv::putText(image, format("%g", v0), {area.x - 4, area.y + area.height + 16}, kFont, 0.4, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  cv::putText(image, format("%g", v1), {area.x + area.width - 12, area.y + area.height + 16}, kFont, 0.4, cv::Scalar(60, 60, 60), 1,
              cv::LINE_AA);
  return image;
}

// The tracking position error (mm) over time of a log of `run --log`.
Series error_curve(const fs::path& log, const std::string& name, cv::Scalar colour) {
  Series series{name, {}, {}, colour};
  std::ifstream in(log);
  for (std::string text; std::getline(in, text);) {
    try {
      const json line = json::parse(text);
      if (!line.contains("tracker") || line["objects"].empty()) continue;
      const json& p = line["tracker"]["pose"]["position"];
      const json& q = line["objects"][0]["position"];
      const double dx = p[0].get<double>() - q[0].get<double>(), dy = p[1].get<double>() - q[1].get<double>(),
                   dz = p[2].get<double>() - q[2].get<double>();
      series.x.push_back(line["t"].get<double>());
      series.y.push_back(1e3 * std::sqrt(dx * dx + dy * dy + dz * dz));
    } catch (const json::exception&) {
      break;
    }
  }
  return series;
}

std::string replay_flags(const json& campaign, std::uint64_t seed) {
  std::string flags = " --seed " + std::to_string(seed);
  if (campaign.value("randomized", true)) flags += " --randomize";
  if (campaign.contains("duration_s") && campaign["duration_s"].is_number()) flags += " --duration " + campaign["duration_s"].dump();
  return flags;
}
}  // namespace

void write_stress_report(const fs::path& dir, const json& aggregate, const json& campaign,
                         const std::vector<EpisodeRecord>& records) {
  const fs::path plots = dir / "report";
  const std::string scene = campaign.value("scene", aggregate.value("scene", std::string("SCENE")));

  // Per episode: the values drawn and the outcome; time to grasp of the successes.
  std::map<std::string, Parameter> parameters;
  std::vector<double> times_s;
  std::map<std::uint64_t, const json*> summaries;
  for (const EpisodeRecord& r : records) {
    if (r.summary) summaries[r.seed] = &*r.summary;
  }
  for (const json& row : aggregate.at("per_episode")) {
    const bool success = row.value("success", false);
    if (row.contains("time_to_grasp_s") && row["time_to_grasp_s"].is_number()) times_s.push_back(row["time_to_grasp_s"].get<double>());
    const auto found = summaries.find(row.at("seed").get<std::uint64_t>());
    if (found == summaries.end() || !found->second->contains("random")) continue;
    const json* summary = found->second;
    for (const auto& [pointer, value] : (*summary)["random"].items()) {
      const std::vector<double> values = value.is_array() ? value.get<std::vector<double>>() : std::vector<double>{value.get<double>()};
      for (std::size_t i = 0; i < values.size(); ++i) {
        const std::string name = values.size() == 1 ? pointer : pointer + "/" + std::to_string(i);
        Parameter& p = parameters[name];
        p.name = name;
        p.values.push_back(values[i]);
        p.successes.push_back(success);
      }
    }
  }

  std::ostringstream md;
  const int episodes = aggregate.at("episodes").get<int>(), successes = aggregate.at("successes").get<int>();
  const json& wilson = aggregate.at("wilson95");
  md << "# Stress campaign: " << fs::path(scene).filename().string() << "\n\n"
     << "Scene `" << scene << "`, " << episodes << " episodes from seed " << aggregate.at("first_seed")
     << (aggregate.value("randomized", true) ? ", random ranges sampled per seed" : ", the scene as written") << ".\n\n"
     << "**Success: " << successes << " / " << episodes << " = " << format("%.1f", 100.0 * aggregate.value("success_rate", 0.0))
     << " %**, Wilson 95 % interval [" << format("%.1f", 100.0 * wilson[0].get<double>()) << " %, "
     << format("%.1f", 100.0 * wilson[1].get<double>()) << " %]. "
     << format("%.1f", aggregate.value("episodes_per_minute", 0.0)) << " episodes per minute.\n\n";

  // Other objects the robot moved (scenes with more than the target: summary "collateral").
  if (aggregate.contains("collateral") && aggregate.at("collateral").value("episodes", 0) > 0) {
    const json& c = aggregate.at("collateral");
    std::string seeds;
    for (const json& s : c.at("seeds")) seeds += (seeds.empty() ? "" : ", ") + s.dump();
    md << "**Collateral** (the robot moved another object by more than 2 cm): " << c.at("episodes").get<int>() << " / "
       << episodes << " episodes = " << format("%.1f", 100.0 * c.value("rate", 0.0)) << " %, Wilson 95 % interval ["
       << format("%.1f", 100.0 * c.at("wilson95")[0].get<double>()) << " %, "
       << format("%.1f", 100.0 * c.at("wilson95")[1].get<double>()) << " %]; seeds " << seeds << ".\n\n";
  }

  md << "## Failures\n\n";
  if (aggregate.at("failures").empty()) md << "None.\n\n";
  md << "| reason | count | seeds |\n|---|---|---|\n";
  for (const auto& [reason, count] : aggregate.at("failures").items()) {
    std::string seeds;
    for (const json& s : aggregate["failure_seeds"][reason]) seeds += (seeds.empty() ? "" : ", ") + s.dump();
    md << "| " << reason << " | " << count << " | " << seeds << " |\n";
  }
  md << "\n";

  // Each failed seed: its video when there is one, and the commands that replay it.
  std::vector<Series> curves;
  const cv::Scalar palette[] = {{40, 40, 200}, {200, 80, 40}, {40, 160, 40}, {160, 40, 160}, {0, 140, 200}, {120, 120, 0}};
  bool any_failure = false;
  for (const json& row : aggregate.at("per_episode")) {
    if (row.value("success", false)) continue;
    if (!any_failure) md << "| seed | failure | video | replay |\n|---|---|---|---|\n";
    any_failure = true;
    const std::uint64_t seed = row.at("seed").get<std::uint64_t>();
    const std::string video = row.contains("video") ? "[" + row["video"].get<std::string>() + "](" + row["video"].get<std::string>() + ")" : "";
    md << "| " << seed << " | " << (row["failure"].is_string() ? row["failure"].get<std::string>() : "?") << " | " << video
       << " | `thorgrasp run " << scene << replay_flags(campaign, seed) << " --video seed_" << seed << ".mp4` or `thorgrasp view "
       << scene << replay_flags(campaign, seed) << "` |\n";
    const fs::path log = dir / "videos" / ("seed_" + std::to_string(seed) + ".jsonl");
    if (fs::exists(log) && curves.size() < 12) {
      curves.push_back(error_curve(log, "seed " + std::to_string(seed), palette[curves.size() % std::size(palette)]));
    }
  }
  if (any_failure) md << "\n";

  md << "## Plots\n\n";
  if (!parameters.empty()) {
    std::vector<cv::Mat> tiles;
    for (const auto& [name, p] : parameters) {
      if (std::adjacent_find(p.values.begin(), p.values.end(), std::not_equal_to<>()) == p.values.end()) continue;  // one value
      tiles.push_back(success_panel(p, {320, 200}));
    }
    if (!tiles.empty()) {
      write_png(plots / "success_by_parameter.png", grid(tiles, 3));
      md << "Success rate against each randomized value (5 equal bins over the values drawn; bars: the Wilson 95 % "
            "interval, n: episodes in the bin):\n\n![success by parameter](report/success_by_parameter.png)\n\n";
    }
  }
  write_png(plots / "time_to_grasp.png", histogram(times_s, "time to grasp of the successes", "time to grasp (s)"));
  md << "![time to grasp](report/time_to_grasp.png)\n\n";
  if (!curves.empty()) {
    Panel panel{"position error (mm)", curves, {}};
    write_png(plots / "failure_tracking.png", plot_panels("tracking error of the failed seeds (their re-runs)", "t (s)", {panel}));
    md << "Tracking position error over time of the failed seeds, from the logs of their `--video-failures` re-runs:\n\n"
          "![failures' tracking error](report/failure_tracking.png)\n\n";
  } else if (any_failure) {
    md << "(Run with `--video-failures` for each failed seed's video, log and tracking-error curve.)\n\n";
  }
  write_atomically(dir / "report.md", md.str(), "campaign report");
}

}  // namespace thorgrasp::app
