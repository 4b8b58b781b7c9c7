// `thorgrasp stress`: the aggregate of hand-made episode summaries, the process pool with stand-in
// children (crashes, signals, timeouts), and one end-to-end run of the real binary.
#include "app/stress.hpp"

#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include <algorithm>
#include <cstdlib>
#include <fcntl.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

extern char** environ;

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
  const json a = thorgrasp::app::aggregate_stress({"scenes/x.json", 1, true, 42.0, 0.0, std::nullopt}, records);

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
  const json a = thorgrasp::app::aggregate_stress({"s.json", 7, false, 1.0, 0.0, std::nullopt}, {r});
  EXPECT_EQ(a.at("successes"), 0);
  EXPECT_EQ(a.at("failures"), (json{{"crashed", 1}}));
  EXPECT_EQ(a.at("per_episode")[0].at("crash"), "exit code 1");
  EXPECT_TRUE(a.at("time_to_grasp_s").at("median").is_null());
  EXPECT_TRUE(a.at("retries").at("mean").is_null());
}

TEST(StressAggregate, CsvHasOneRowPerEpisodeWithEmptyCellsForNulls) {
  const json a = thorgrasp::app::aggregate_stress(
      {"s.json", 1, true, 1.0, 0.0, std::nullopt}, {finished(1, true, nullptr, 5.5, 0, 3, 0.001, 0.2), crashed(2, 1, "exit code 1: boom")});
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
  std::ofstream(dir / "scene.json") << "{}";  // the stand-in reads no scene; the campaign names it
  const json a = thorgrasp::app::run_stress(dir / "scene.json", options);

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

// A stand-in episode that writes a summary from its seed (success unless seed % 3 == 0) and notes
// each run in runs.txt.
fs::path counting_child(const fs::path& dir) {
  return script(dir, "child.sh", "seed=\"\"; summary=\"\"\n"
                                 "while [ $# -gt 0 ]; do\n"
                                 "  case \"$1\" in --seed) seed=\"$2\"; shift;; --summary) summary=\"$2\"; shift;; esac; shift\n"
                                 "done\n"
                                 "echo $seed >> " + (dir / "runs.txt").string() + "\n"
                                 "if [ $((seed % 3)) -eq 0 ]; then\n"
                                 "  echo \"{\\\"success\\\": false, \\\"failure\\\": \\\"missed\\\", \\\"retries\\\": 2, \\\"random\\\": {\\\"/objects/0/mass_kg\\\": $seed}}\" > \"$summary\"\n"
                                 "else\n"
                                 "  echo \"{\\\"success\\\": true, \\\"failure\\\": null, \\\"time_to_grasp_s\\\": $seed.5, \\\"random\\\": {\\\"/objects/0/mass_kg\\\": $seed}}\" > \"$summary\"\n"
                                 "fi");
}

thorgrasp::app::StressOptions stand_in_options(const fs::path& dir, const std::string& out, int episodes) {
  thorgrasp::app::StressOptions options;
  options.episodes = episodes;
  options.jobs = 2;
  options.out = dir / out;
  options.binary = dir / "child.sh";
  options.progress = false;
  return options;
}

std::vector<int> runs_of(const fs::path& dir) {
  std::ifstream in(dir / "runs.txt");
  std::vector<int> seeds;
  for (int seed = 0; in >> seed;) seeds.push_back(seed);
  std::sort(seeds.begin(), seeds.end());
  return seeds;
}

// An aggregate without what depends on the wall clock.
json without_timing(json a) {
  for (const char* key : {"wall_s", "episodes_per_minute", "episode_wall_time_s"}) a.erase(key);
  return a;
}

TEST(StressWilson, IntervalsOfKnownRates) {
  const auto [low, high] = thorgrasp::app::wilson95(19, 20);
  EXPECT_NEAR(low, 0.7639, 1e-4);
  EXPECT_NEAR(high, 0.9911, 1e-4);
  const auto [low_all, high_all] = thorgrasp::app::wilson95(10, 10);
  EXPECT_NEAR(low_all, 0.7225, 1e-4);
  EXPECT_DOUBLE_EQ(high_all, 1.0);
  const auto [low_zero, high_zero] = thorgrasp::app::wilson95(0, 3);
  EXPECT_EQ(low_zero, 0.0);
  EXPECT_NEAR(high_zero, 0.5615, 1e-4);
  const auto [low_none, high_none] = thorgrasp::app::wilson95(0, 0);
  EXPECT_EQ(low_none, 0.0);
  EXPECT_EQ(high_none, 1.0);
}

TEST(StressRun, AResumeKeepsWhatWasRecordedAndRunsTheRest) {
  // A finished 6-episode campaign, then damage as a kill would leave it: seed 3's summary gone,
  // seed 4 killed from outside (an interrupted crash record), seed 5's summary torn mid-write.
  // The resume runs exactly those three and ends with the first run's summary.
  const fs::path dir = fresh_dir("resume");
  counting_child(dir);
  std::ofstream(dir / "scene.json") << "{}";
  thorgrasp::app::StressOptions options = stand_in_options(dir, "out", 6);
  const json first = thorgrasp::app::run_stress(dir / "scene.json", options);
  EXPECT_EQ(first.at("successes"), 4);
  EXPECT_EQ(first.at("failure_seeds"), (json{{"missed", {3, 6}}}));
  EXPECT_EQ(first.at("wilson95").size(), 2u);
  EXPECT_EQ(runs_of(dir), (std::vector<int>{1, 2, 3, 4, 5, 6}));

  const fs::path episodes = options.out / "episodes";
  fs::remove(episodes / "seed_3.json");
  fs::remove(episodes / "seed_4.json");
  std::ofstream(episodes / "seed_4.crash.json") << R"({"seed": 4, "exit_code": 137, "crash": "killed by signal 9", "interrupted": true})";
  std::ofstream(episodes / "seed_5.json") << R"({"success": tr)";
  fs::remove(dir / "runs.txt");
  options.resume = true;
  const json resumed = thorgrasp::app::run_stress(dir / "scene.json", options);
  EXPECT_EQ(runs_of(dir), (std::vector<int>{3, 4, 5}));
  EXPECT_EQ(without_timing(resumed), without_timing(first));
  EXPECT_FALSE(fs::exists(episodes / "seed_4.crash.json"));  // superseded by its summary

  // A crash of the episode itself is a result: kept, not run again.
  std::ofstream(episodes / "seed_2.crash.json") << R"x({"seed": 2, "exit_code": 139, "crash": "killed by signal 11 (Segmentation fault)", "interrupted": false})x";
  fs::remove(episodes / "seed_2.json");
  fs::remove(dir / "runs.txt");
  const json with_crash = thorgrasp::app::run_stress(dir / "scene.json", options);
  EXPECT_TRUE(runs_of(dir).empty());
  EXPECT_EQ(with_crash.at("failure_seeds").at("crashed"), (json{2}));
}

TEST(StressRun, AResumeOfAnotherCampaignIsRefused) {
  const fs::path dir = fresh_dir("resume_other");
  counting_child(dir);
  std::ofstream(dir / "scene.json") << "{}";
  thorgrasp::app::StressOptions options = stand_in_options(dir, "out", 2);
  thorgrasp::app::run_stress(dir / "scene.json", options);
  options.resume = true;
  options.first_seed = 5;
  try {
    thorgrasp::app::run_stress(dir / "scene.json", options);
    FAIL() << "resumed another campaign";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("first_seed 1 vs 5"), std::string::npos) << e.what();
  }
}

TEST(StressRun, ShardsMergedAreTheCampaignInOnePiece) {
  // Seeds 1..7 in one piece (one child at a time), and as shards 0/3, 1/3, 2/3 (two at a time),
  // merged: the same records and the same summary, but for the wall times.
  const fs::path dir = fresh_dir("shards");
  counting_child(dir);
  std::ofstream(dir / "scene.json") << "{}";
  thorgrasp::app::StressOptions whole = stand_in_options(dir, "whole", 7);
  whole.jobs = 1;
  const json one_piece = thorgrasp::app::run_stress(dir / "scene.json", whole);
  std::vector<fs::path> shards;
  for (int k = 0; k < 3; ++k) {
    thorgrasp::app::StressOptions shard = stand_in_options(dir, "shard_" + std::to_string(k), 7);
    shard.shard = thorgrasp::app::Shard{k, 3};
    const json part = thorgrasp::app::run_stress(dir / "scene.json", shard);
    EXPECT_EQ(part.at("episodes"), k == 0 ? 3 : 2);
    EXPECT_EQ(part.at("shard"), (json{k, 3}));
    shards.push_back(shard.out);
  }
  const json merged = thorgrasp::app::merge_campaigns({shards[2], shards[0], shards[1]}, dir / "merged");
  json expected = without_timing(one_piece);
  EXPECT_EQ(without_timing(merged), expected);
  EXPECT_EQ(read_text(dir / "merged" / "episodes.csv"), read_text(whole.out / "episodes.csv"));
  // The report: the headline, the failures with their seeds and replay commands, the plots.
  const std::string report = read_text(dir / "merged" / "report.md");
  EXPECT_NE(report.find("**Success: 5 / 7 = 71.4 %**"), std::string::npos) << report;
  EXPECT_NE(report.find("| missed | 2 | 3, 6 |"), std::string::npos) << report;
  EXPECT_NE(report.find("--seed 6 --randomize"), std::string::npos) << report;
  EXPECT_TRUE(fs::exists(dir / "merged" / "report" / "success_by_parameter.png"));
  EXPECT_TRUE(fs::exists(dir / "merged" / "report" / "time_to_grasp.png"));
  for (int seed = 1; seed <= 7; ++seed) {
    const std::string name = "episodes/seed_" + std::to_string(seed) + ".json";
    EXPECT_EQ(read_text(dir / "merged" / name), read_text(whole.out / name)) << name;
  }

  // Refused: a shard missing, one twice, a shard of another campaign.
  const auto refusal = [&](const std::vector<fs::path>& folders) {
    try {
      thorgrasp::app::merge_campaigns(folders, dir / "refused");
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("merged");
  };
  EXPECT_NE(refusal({shards[0], shards[1]}).find("shard 2/3 missing"), std::string::npos);
  EXPECT_NE(refusal({shards[0], shards[1], shards[1]}).find("both shard 1/3"), std::string::npos);
  thorgrasp::app::StressOptions other = stand_in_options(dir, "other", 7);
  other.shard = thorgrasp::app::Shard{2, 3};
  other.randomize = false;
  thorgrasp::app::run_stress(dir / "scene.json", other);
  EXPECT_NE(refusal({shards[0], shards[1], other.out}).find("randomized true vs false"), std::string::npos)
      << refusal({shards[0], shards[1], other.out});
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

// `thorgrasp stress ARGS` started in a process group of its own (so that a "node reboot" can kill it
// with all its episodes); returns its pid.
pid_t start_stress(const std::vector<std::string>& args, const fs::path& err) {
  std::vector<std::string> all = {THORGRASP_BINARY, "stress"};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, err.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawnattr_t attributes;
  posix_spawnattr_init(&attributes);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP);
  posix_spawnattr_setpgroup(&attributes, 0);
  pid_t pid = -1;
  if (posix_spawn(&pid, argv[0], &actions, &attributes, argv.data(), environ) != 0) pid = -1;
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attributes);
  return pid;
}

int summaries_in(const fs::path& episodes) {
  int n = 0;
  std::error_code ignored;
  for (const auto& entry : fs::directory_iterator(episodes, ignored)) {
    const std::string name = entry.path().filename().string();
    if (name.ends_with(".json") && !name.ends_with(".crash.json")) ++n;
  }
  return n;
}

// Waits until `episodes` holds at least n summaries (at most a minute).
void wait_for_summaries(const fs::path& episodes, int n) {
  for (int i = 0; i < 1200 && summaries_in(episodes) < n; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
}

// The pids whose parent is `parent`.
std::vector<pid_t> children_of(pid_t parent) {
  std::vector<pid_t> out;
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream stat(entry.path() / "stat");
    std::string text;
    std::getline(stat, text);
    const std::size_t close = text.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream rest(text.substr(close + 2));
    char state = 0;
    pid_t ppid = 0;
    rest >> state >> ppid;
    if (ppid == parent) out.push_back(static_cast<pid_t>(std::stoi(name)));
  }
  return out;
}

TEST(StressCommand, KilledWithSigkillAndResumedEveryEpisodeIsThereOnce) {
  // An 8-episode campaign killed twice with SIGKILL, resumed each time with the same command:
  // first one episode's child and then the parent alone (its episodes run on as orphans), then the
  // parent with all its episodes at once (a node going down). The third run finishes it: every
  // seed recorded once, none crashed, and the outcomes those of the same campaign run in one go.
  const fs::path dir = fresh_dir("kill");
  const std::string scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/yellow_cuboid.json";
  const auto args = [&](const fs::path& out) {
    return std::vector<std::string>{scene, "--episodes", "8", "--jobs", "2", "--duration", "0.6", "--out", out.string()};
  };
  const Result reference = run("stress " + scene + " --episodes 8 --jobs 2 --duration 0.6 --quiet --out " + (dir / "reference").string(), dir);
  ASSERT_EQ(reference.exit_code, 0) << reference.stderr_text;

  const fs::path out = dir / "killed", episodes = out / "episodes";
  std::vector<std::string> resume = args(out);
  resume.push_back("--resume");
  pid_t parent = start_stress(resume, dir / "killed.err");
  ASSERT_GT(parent, 0);
  wait_for_summaries(episodes, 2);
  // The next episodes start once the parent has reaped the finished ones: wait for one (5 s at most)
  std::vector<pid_t> running = children_of(parent);
  for (int i = 0; i < 500 && running.empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    running = children_of(parent);
  }
  ASSERT_FALSE(running.empty()) << "no episode running after two finished";
  kill(running.front(), SIGKILL);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  kill(parent, SIGKILL);
  waitpid(parent, nullptr, 0);

  parent = start_stress(resume, dir / "killed.err");
  wait_for_summaries(episodes, 5);
  kill(-parent, SIGKILL);  // the whole process group
  waitpid(parent, nullptr, 0);

  parent = start_stress(resume, dir / "killed.err");
  int status = 0;
  waitpid(parent, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << read_text(dir / "killed.err");
  EXPECT_NE(read_text(dir / "killed.err").find("stress: resuming"), std::string::npos);

  const json a = json::parse(read_text(dir / "reference" / "summary.json"));
  const json b = json::parse(read_text(out / "summary.json"));
  EXPECT_EQ(summaries_in(episodes), 8);
  EXPECT_EQ(b.at("episodes"), 8);
  EXPECT_EQ(b.at("failures").count("crashed"), 0u) << b.dump(2);
  ASSERT_EQ(b.at("per_episode").size(), 8u);
  for (std::size_t i = 0; i < 8; ++i) {
    const json& x = a.at("per_episode")[i];
    const json& y = b.at("per_episode")[i];
    for (const char* key : {"seed", "success", "failure", "time_to_grasp_s", "retries", "backsteps", "target_lift_m",
                            "tracking_position_error_m_median"}) {
      EXPECT_EQ(x.at(key), y.at(key)) << "seed " << x.at("seed") << ": " << key;
    }
  }
  for (const char* key : {"successes", "failures", "failure_seeds", "wilson95", "time_to_grasp_s", "retries", "backsteps"}) {
    EXPECT_EQ(a.at(key), b.at(key)) << key;
  }
  std::error_code ignored;
  for (const auto& entry : fs::directory_iterator(episodes, ignored)) {
    EXPECT_EQ(entry.path().filename().string().find(".partial"), std::string::npos) << entry.path();
  }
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
