// A stress campaign on a real Slurm cluster: a one-node cluster on this machine
// (tools/slurm/local_cluster.sh), tools/slurm_campaign.sh submits a 2-task array and the merge job,
// and the merged campaign is the campaign run here in one piece. Needs root and Debian's slurm-wlm
// and munge (setup.sh installs them).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kSource = THORGRASP_SOURCE_DIR;

std::string output_of(const std::string& command) {
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return {};
  std::string out;
  char buffer[512];
  while (std::fgets(buffer, sizeof buffer, pipe)) out += buffer;
  pclose(pipe);
  return out;
}

std::string read_text(const fs::path& file) {
  std::ifstream in(file);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

bool on_path(const std::string& program) { return std::system(("command -v " + program + " > /dev/null 2>&1").c_str()) == 0; }

// An episode summary without what depends on the wall clock or the machine.
json without_timing(const json& value) {
  static const std::set<std::string> kTiming = {"wall_time_s", "real_time_factor", "render_ms_per_frame_median",
                                                "physics_us_per_step_median", "ms_per_frame", "control_ms_per_tick",
                                                "carry_plan_ms", "renderer", "stages_ms", "wall_s", "episodes_per_minute",
                                                "episode_wall_time_s", "control_ms_per_tick_p95", "summary"};
  if (value.is_object()) {
    json out = json::object();
    for (const auto& [key, v] : value.items()) {
      if (!kTiming.contains(key)) out[key] = without_timing(v);
    }
    return out;
  }
  if (value.is_array()) {
    json out = json::array();
    for (const json& v : value) out.push_back(without_timing(v));
    return out;
  }
  return value;
}

class Slurm : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_EQ(geteuid(), 0u) << "this test starts slurmd, which needs root";
    for (const char* program : {"munged", "slurmctld", "slurmd", "sbatch", "squeue", "sinfo", "scontrol"}) {
      ASSERT_TRUE(on_path(program)) << program << " not found: this test needs Debian's slurm-wlm and munge (setup.sh installs them)";
    }
    dir_ = fs::temp_directory_path() / ("thorgrasp_slurm_test_" + std::to_string(getpid()));
    fs::remove_all(dir_);
    const std::string started = output_of((kSource / "tools/slurm/local_cluster.sh").string() + " start " + (dir_ / "cluster").string() + " 2>&1");
    ASSERT_NE(started.find("export SLURM_CONF="), std::string::npos) << started;
    setenv("SLURM_CONF", (dir_ / "cluster" / "slurm.conf").c_str(), 1);
    running_ = true;
  }
  void TearDown() override {
    if (running_) std::system(((kSource / "tools/slurm/local_cluster.sh").string() + " stop " + (dir_ / "cluster").string()).c_str());
  }
  fs::path dir_;
  bool running_ = false;
};

TEST_F(Slurm, AJobArrayOfShardsMergedIsTheCampaignRunHere) {
  const std::string scene = (kSource / "scenes/yellow_cuboid.json").string();
  const fs::path out = dir_ / "campaign";
  const std::string ids = output_of("THORGRASP=" + std::string(THORGRASP_BINARY) + " " + (kSource / "tools/slurm_campaign.sh").string() +
                                    " " + scene + " 4 2 " + out.string() + " --duration 0.6 2>&1");
  unsigned long array = 0, merge = 0;
  ASSERT_EQ(std::sscanf(ids.c_str(), "%lu %lu", &array, &merge), 2) << ids;

  // Wait for the merge job to leave the queue (it runs after both array tasks succeeded).
  for (int i = 0; i < 1800; ++i) {
    const std::string queued = output_of("squeue -h -o %i 2>&1");
    if (queued.find_first_not_of(" \n") == std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(fs::exists(out / "all" / "summary.json")) << "no merged summary; the jobs said:\n"
                                                        << read_text(out / "slurm" / "shard_0.out") << read_text(out / "slurm" / "shard_1.out")
                                                        << read_text(out / "slurm" / "merge.out");
  EXPECT_TRUE(fs::exists(out / "shard_0" / "summary.json"));
  EXPECT_TRUE(fs::exists(out / "shard_1" / "summary.json"));

  // The same campaign here, in one piece.
  const fs::path local = dir_ / "local";
  ASSERT_EQ(std::system((std::string(THORGRASP_BINARY) + " stress " + scene + " --episodes 4 --jobs 2 --duration 0.6 --quiet --out " +
                         local.string() + " > /dev/null")
                            .c_str()),
            0);
  const json merged = json::parse(read_text(out / "all" / "summary.json"));
  const json here = json::parse(read_text(local / "summary.json"));
  EXPECT_EQ(merged.at("episodes"), 4);
  EXPECT_EQ(without_timing(merged), without_timing(here));
  for (int seed = 1; seed <= 4; ++seed) {
    const std::string name = "episodes/seed_" + std::to_string(seed) + ".json";
    EXPECT_EQ(without_timing(json::parse(read_text(out / "all" / name))), without_timing(json::parse(read_text(local / name))))
        << name;
  }
}

}  // namespace
