// `thorgrasp stress`: the aggregate of hand-made episode summaries, the process pool with stand-in
// children (crashes, signals, timeouts), and one end-to-end run of the real binary.
#include "app/stress.hpp"

#include <gtest/gtest.h>
#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using thorgrasp::app::EpisodeRecord;

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("thorgrasp_stress_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// A finished episode's summary with the keys the aggregate reads.
EpisodeRecord finished(std::uint64_t seed, bool success, const char* failure, double time_s, int retries,
                       int backsteps, double tracking_median_m, double control_p95_ms) {
  EpisodeRecord r;
  r.seed = seed;
  r.summary_file = "episodes/seed_" + std::to_string(seed) + ".json";
  r.summary = json{{"success", success},
                   {"failure", failure ? json(failure) : json(nullptr)},
                   {"time_to_grasp_s", success ? json(time_s) : json(nullptr)},
                   {"retries", retries},
                   {"backsteps", backsteps},
                   {"target_lift_m", success ? 0.12 : 0.0},
                   {"tracking", {{"position_error_m", {{"median", tracking_median_m}}}}},
                   {"control_ms_per_tick", {{"median", 0.01}, {"p95", control_p95_ms}}},
                   {"wall_time_s", 10.0}};
  return r;
}

EpisodeRecord crashed(std::uint64_t seed, int exit_code, const std::string& why) {
  EpisodeRecord r;
  r.seed = seed;
  r.summary_file = "episodes/seed_" + std::to_string(seed) + ".json";
  r.exit_code = exit_code;
  r.crash = why;
  return r;
}

std::string read_text(const fs::path& file) {
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// An executable shell script standing in for `thorgrasp run`.
fs::path script(const fs::path& dir, const std::string& name, const std::string& body) {
  const fs::path file = dir / name;
  std::ofstream(file) << "#!/bin/sh\n" << body << '\n';
  fs::permissions(file, fs::perms::owner_all);
  return file;
}

TEST(StressPercentile, InterpolatesBetweenOrderStatistics) {
  using thorgrasp::app::percentile;
  EXPECT_DOUBLE_EQ(percentile({}, 0.5), 0.0);
  EXPECT_DOUBLE_EQ(percentile({3.0}, 0.95), 3.0);
  EXPECT_DOUBLE_EQ(percentile({4.0, 1.0, 3.0, 2.0}, 0.5), 2.5);  // unsorted, even count: mean of the middle two
  EXPECT_DOUBLE_EQ(percentile({1.0, 2.0, 3.0}, 0.5), 2.0);
  EXPECT_DOUBLE_EQ(percentile({1.0, 2.0, 3.0}, 1.0), 3.0);
  EXPECT_NEAR(percentile({5.0, 6.0, 10.0}, 0.95), 9.6, 1e-12);  // rank 1.9: 6 + 0.9 * (10 - 6)
  // The episode summary's statistics use the same definition: one "median", one "p95".
  const thorgrasp::app::Stats s = thorgrasp::app::stats({4.0, 1.0, 3.0, 2.0, 10.0, 6.0});
  EXPECT_DOUBLE_EQ(s.median, 3.5);                       // between 3 and 4, not either
  EXPECT_DOUBLE_EQ(s.p95, percentile({4.0, 1.0, 3.0, 2.0, 10.0, 6.0}, 0.95));
  EXPECT_NEAR(s.p95, 9.0, 1e-12);                         // rank 4.75: 6 + 0.75 * (10 - 6)
  EXPECT_DOUBLE_EQ(s.max, 10.0);
}

TEST(StressAggregate, CountsRatesAndDistributions) {
  // Seeds out of order: the aggregate sorts them. Three successes, one miss, one crash.
  const std::vector<EpisodeRecord> records = {
      finished(3, true, nullptr, 10.0, 2, 40, 0.003, 0.5),  finished(1, true, nullptr, 5.0, 0, 0, 0.001, 0.2),
      finished(2, false, "missed", 0.0, 3, 10, 0.002, 0.4), crashed(5, 139, "killed by signal 11 (Segmentation fault)"),
      finished(4, true, nullptr, 6.0, 1, 2, 0.004, 0.9)};
  const json a = thorgrasp::app::aggregate_stress({"scenes/x.json", 1, true, 42.0}, records);

  EXPECT_EQ(a.at("scene"), "scenes/x.json");
  EXPECT_EQ(a.at("episodes"), 5);
  EXPECT_EQ(a.at("first_seed"), 1);
  EXPECT_EQ(a.at("randomized"), true);
  EXPECT_EQ(a.at("successes"), 3);
  EXPECT_NEAR(a.at("success_rate").get<double>(), 0.6, 1e-12);
  EXPECT_EQ(a.at("failures"), (json{{"missed", 1}, {"crashed", 1}}));
  EXPECT_NEAR(a.at("wall_s").get<double>(), 42.0, 1e-12);

  // Time to grasp over the successes only: 5, 6, 10 s.
  EXPECT_NEAR(a.at("time_to_grasp_s").at("median").get<double>(), 6.0, 1e-9);
  EXPECT_NEAR(a.at("time_to_grasp_s").at("p95").get<double>(), 9.6, 1e-9);
  EXPECT_NEAR(a.at("time_to_grasp_s").at("max").get<double>(), 10.0, 1e-9);

  // Retries and backsteps over the four episodes that finished; the crash has none.
  EXPECT_NEAR(a.at("retries").at("mean").get<double>(), 6.0 / 4.0, 1e-12);
  EXPECT_EQ(a.at("retries").at("max").get<double>(), 3.0);
  EXPECT_NEAR(a.at("backsteps").at("mean").get<double>(), 52.0 / 4.0, 1e-12);
  EXPECT_EQ(a.at("backsteps").at("max").get<double>(), 40.0);

  // Tracking medians 1..4 mm: median 2.5 mm, max 4 mm; control p95 max 0.9 ms.
  EXPECT_NEAR(a.at("tracking_position_error_m_median").at("median").get<double>(), 0.0025, 1e-12);
  EXPECT_NEAR(a.at("tracking_position_error_m_median").at("max").get<double>(), 0.004, 1e-12);
  EXPECT_NEAR(a.at("control_ms_per_tick_p95").at("max").get<double>(), 0.9, 1e-12);

  // Per episode, by seed; the crash keeps its exit code and why.
  const json& rows = a.at("per_episode");
  ASSERT_EQ(rows.size(), 5u);
  for (std::size_t i = 0; i < rows.size(); ++i) EXPECT_EQ(rows[i].at("seed"), i + 1);
  EXPECT_EQ(rows[0].at("success"), true);
  EXPECT_TRUE(rows[0].at("failure").is_null());
  EXPECT_EQ(rows[0].at("time_to_grasp_s"), 5.0);
  EXPECT_EQ(rows[0].at("summary"), "episodes/seed_1.json");
  EXPECT_EQ(rows[1].at("failure"), "missed");
  EXPECT_TRUE(rows[1].at("time_to_grasp_s").is_null());
  EXPECT_EQ(rows[1].at("retries"), 3);
  EXPECT_EQ(rows[4].at("success"), false);
  EXPECT_EQ(rows[4].at("failure"), "crashed");
  EXPECT_EQ(rows[4].at("exit_code"), 139);
  EXPECT_NE(rows[4].at("crash").get<std::string>().find("signal 11"), std::string::npos);
  EXPECT_TRUE(rows[4].at("retries").is_null());
}

TEST(StressAggregate, NonZeroExitCountsAsCrashedEvenWithASummary) {
  EpisodeRecord r = finished(7, true, nullptr, 5.0, 0, 0, 0.001, 0.2);
  r.exit_code = 1;
  const json a = thorgrasp::app::aggregate_stress({"s.json", 7, false, 1.0}, {r});
  EXPECT_EQ(a.at("successes"), 0);
  EXPECT_EQ(a.at("failures"), (json{{"crashed", 1}}));
  EXPECT_EQ(a.at("per_episode")[0].at("crash"), "exit code 1");
  EXPECT_TRUE(a.at("time_to_grasp_s").at("median").is_null());
  EXPECT_TRUE(a.at("retries").at("mean").is_null());
}

TEST(StressAggregate, CsvHasOneRowPerEpisodeWithEmptyCellsForNulls) {
  const json a = thorgrasp::app::aggregate_stress(
      {"s.json", 1, true, 1.0}, {finished(1, true, nullptr, 5.5, 0, 3, 0.001, 0.2), crashed(2, 1, "exit code 1: boom")});
  std::istringstream csv(thorgrasp::app::stress_csv(a));
  std::string header, first, second, extra;
  std::getline(csv, header);
  std::getline(csv, first);
  std::getline(csv, second);
  EXPECT_FALSE(std::getline(csv, extra));
  EXPECT_EQ(header.rfind("seed,success,failure,time_to_grasp_s,retries,backsteps,", 0), 0u) << header;
  EXPECT_EQ(first.rfind("1,true,,5.5,0,3,", 0), 0u) << first;
  EXPECT_EQ(second.rfind("2,false,crashed,,,,", 0), 0u) << second;
  EXPECT_NE(second.find(",1,episodes/seed_2.json"), std::string::npos) << second;
}

TEST(StressRun, StandInChildrenThatFailCrashOrHangAreRecordedNeverLost) {
  // Seed 1 writes a successful summary, seed 2 exits 3 with a message, seed 3 dies of SIGSEGV,
  // seed 4 hangs past the timeout; the pool runs them two at a time.
  const fs::path dir = fresh_dir("pool");
  const fs::path child = script(dir, "child.sh", R"(seed=""; summary=""
while [ $# -gt 0 ]; do
  case "$1" in --seed) seed="$2"; shift;; --summary) summary="$2"; shift;; esac; shift
done
case "$seed" in
  1) echo '{"success": true, "failure": null, "time_to_grasp_s": 4.0, "retries": 1, "backsteps": 2}' > "$summary";;
  2) echo "something broke" >&2; exit 3;;
  3) kill -SEGV $$;;
  4) sleep 30;;
esac)");
  thorgrasp::app::StressOptions options;
  options.episodes = 4;
  options.jobs = 2;
  options.out = dir / "out";
  options.binary = child;
  options.episode_timeout_s = 1.0;
  options.progress = false;
  const json a = thorgrasp::app::run_stress("scene.json", options);

  EXPECT_EQ(a.at("episodes"), 4);
  EXPECT_EQ(a.at("successes"), 1);
  EXPECT_EQ(a.at("failures"), (json{{"crashed", 3}}));
  const json& rows = a.at("per_episode");
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0].at("time_to_grasp_s"), 4.0);
  EXPECT_EQ(rows[1].at("exit_code"), 3);
  EXPECT_NE(rows[1].at("crash").get<std::string>().find("something broke"), std::string::npos) << rows[1];
  EXPECT_EQ(rows[2].at("exit_code"), 128 + SIGSEGV);
  EXPECT_NE(rows[2].at("crash").get<std::string>().find("signal"), std::string::npos) << rows[2];
  EXPECT_NE(rows[3].at("crash").get<std::string>().find("timeout"), std::string::npos) << rows[3];

  // The files: the aggregate as returned, the table, the stderr of the child that wrote some.
  EXPECT_EQ(json::parse(read_text(options.out / "summary.json")), a);
  EXPECT_TRUE(fs::exists(options.out / "episodes.csv"));
  EXPECT_TRUE(fs::exists(options.out / "episodes" / "seed_1.json"));
  EXPECT_TRUE(fs::exists(options.out / "episodes" / "seed_2.log"));
  EXPECT_FALSE(fs::exists(options.out / "episodes" / "seed_1.log"));  // empty logs are removed
}

// End to end through the real binary.
struct Result {
  int exit_code;
  std::string stdout_text, stderr_text;
};

Result run(const std::string& args, const fs::path& dir) {
  const std::string command = std::string(THORGRASP_BINARY) + " " + args + " > " + (dir / "stdout.txt").string() +
                              " 2> " + (dir / "stderr.txt").string();
  const int status = std::system(command.c_str());
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, read_text(dir / "stdout.txt"), read_text(dir / "stderr.txt")};
}

TEST(StressCommand, TwoYellowCuboidEpisodesInParallelAddUp) {
  const fs::path dir = fresh_dir("yellow");
  const std::string scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/yellow_cuboid.json";
  const fs::path out = dir / "out";
  const Result r = run("stress " + scene + " --episodes 2 --jobs 2 --duration 9 --out " + out.string(), dir);
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("2/2 done"), std::string::npos) << r.stderr_text;

  ASSERT_TRUE(fs::exists(out / "summary.json"));
  EXPECT_TRUE(fs::exists(out / "episodes" / "seed_1.json"));
  EXPECT_TRUE(fs::exists(out / "episodes" / "seed_2.json"));
  const json a = json::parse(read_text(out / "summary.json"));
  EXPECT_EQ(a.at("episodes"), 2);
  EXPECT_EQ(a.at("first_seed"), 1);
  EXPECT_EQ(a.at("randomized"), true);
  int failures = 0;
  for (const auto& [reason, count] : a.at("failures").items()) failures += count.get<int>();
  EXPECT_EQ(a.at("successes").get<int>() + failures, 2) << a.dump(2);
  EXPECT_EQ(a.at("failures").count("crashed"), 0u) << a.dump(2);

  // Each row agrees with its episode's own summary, which ran with its seed, randomized.
  ASSERT_EQ(a.at("per_episode").size(), 2u);
  for (const json& row : a.at("per_episode")) {
    const json episode = json::parse(read_text(out / row.at("summary").get<std::string>()));
    EXPECT_EQ(episode.at("seed"), row.at("seed"));
    EXPECT_EQ(episode.at("success"), row.at("success"));
    EXPECT_NEAR(episode.at("sim_time_s").get<double>(), 9.0, 1e-9);
  }
  std::istringstream csv(read_text(out / "episodes.csv"));
  int lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(lines, 3);

  // stdout: the aggregate without the per-episode rows.
  const json printed = json::parse(r.stdout_text);
  EXPECT_EQ(printed.at("successes"), a.at("successes"));
  EXPECT_FALSE(printed.contains("per_episode"));
}

TEST(StressCommand, MalformedSceneExitsTwoBeforeAnyEpisode) {
  const fs::path dir = fresh_dir("bad");
  const fs::path scene = dir / "bad.json";
  const std::string root = THORGRASP_SOURCE_DIR;
  auto j = json::parse(read_text(root + "/scenes/yellow_cuboid.json"));
  j["objects"][0]["shape"]["mesh"]["file"] = root + "/assets/objects/yellow_cuboid.obj";  // paths still resolve
  j["robots"][0]["urdf"] = root + "/assets/panda/panda.urdf";
  j["objects"][0]["mass_kg"] = -1.0;
  std::ofstream(scene) << j.dump(2);
  const Result r = run("stress " + scene.string() + " --episodes 3 --out " + (dir / "out").string(), dir);
  EXPECT_EQ(r.exit_code, 2) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find(scene.string()), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("/objects/0/mass_kg"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(dir / "out" / "episodes"));
}

TEST(StressCommand, ZeroEpisodesIsBadInput) {
  const fs::path dir = fresh_dir("zero");
  const std::string scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/yellow_cuboid.json";
  EXPECT_EQ(run("stress " + scene + " --episodes 0 --out " + (dir / "out").string(), dir).exit_code, 2);
}

}  // namespace
