// End to end: `thorgrasp bench --json` measures the demo scene as `run` runs it and compares the
// tracking stages with the PCL baselines; every figure is present and consistent with the others.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

TEST(BenchJson, MeasuresRunAndTheBaselinesSideBySide) {
  const fs::path dir = fs::temp_directory_path() / "thorgrasp_bench_json_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const fs::path out = dir / "b.json";
  const std::string command = std::string(THORGRASP_BINARY) + " bench --json " + out.string() + " --scene " +
                              THORGRASP_SOURCE_DIR + "/scenes/pringles_push.json --duration 0.5 > " +
                              (dir / "stdout.txt").string() + " 2> " + (dir / "stderr.txt").string();
  ASSERT_EQ(std::system(command.c_str()), 0);
  std::ifstream in(out);
  const json b = json::parse(in);

  // Real-time factors of `run`: simulated over wall time, each a positive finite number
  for (const char* key : {"video", "no_video", "video_one_core", "two_workers"}) {
    const double rtf = b.at("real_time_factor").at(key).at("median").get<double>();
    EXPECT_GT(rtf, 0.0) << key;
    EXPECT_LT(rtf, 1e4) << key;
  }
  EXPECT_EQ(b.at("real_time_factor").at("two_workers").at("runs").size(), 2u);
  EXPECT_GT(b.at("episodes_per_minute").at("median").get<double>(), 0.0);

  // Every stage of the tick ran and was timed: 15 frames in 0.5 s at 30 Hz, 8 physics steps each
  const json& stages = b.at("stages_ms");
  for (const char* stage : {"camera_render", "camera_noise", "overview_render", "video_encode", "tracker_2d",
                            "tracker_mask_cloud", "registration", "observer", "controller", "physics_step"}) {
    ASSERT_TRUE(stages.contains(stage)) << stage;
    EXPECT_GE(stages.at(stage).at("median").get<double>(), 0.0) << stage;
    EXPECT_LE(stages.at(stage).at("median").get<double>(), stages.at(stage).at("p95").get<double>() + 1e-12) << stage;
  }
  EXPECT_EQ(stages.at("camera_render").at("count"), 15);
  EXPECT_EQ(stages.at("overview_render").at("count"), 15);
  EXPECT_EQ(stages.at("physics_step").at("count"), 120);
  EXPECT_FALSE(b.at("stages_ms_no_video").contains("overview_render"));

  // Registration and tracking against the PCL baselines: the ratios are those of the medians, and
  // each backend lands within a few millimetres of the truth
  const json& reg = b.at("registration");
  EXPECT_NEAR(reg.at("speedup").get<double>(),
              reg.at("pcl_gicp").at("ms_median").get<double>() / reg.at("fast_gicp").at("ms_median").get<double>(), 1e-9);
  EXPECT_NEAR(reg.at("speedup_both_ways").get<double>(),
              reg.at("pcl_gicp").at("ms_median").get<double>() / reg.at("fast_gicp_both_ways").at("ms_median").get<double>(), 1e-9);
  for (const char* backend : {"fast_gicp", "fast_gicp_both_ways", "pcl_gicp"}) {
    EXPECT_LT(reg.at(backend).at("error_mm").get<double>(), 2.0) << backend;
  }
  const json& trk = b.at("tracker_vs_particle");
  EXPECT_NEAR(trk.at("speedup").get<double>(),
              trk.at("particle").at("ms_per_frame_median").get<double>() / trk.at("thor_gicp").at("ms_per_frame_median").get<double>(),
              1e-9);
  EXPECT_EQ(trk.at("frames"), 15);
  EXPECT_LT(trk.at("thor_gicp").at("position_error_m_median").get<double>(), 0.005);
}

}  // namespace
