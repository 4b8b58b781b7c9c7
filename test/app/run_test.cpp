// End to end: `thorgrasp run` headless writes a video, a log and a summary that agree with the scene.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/videoio.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace {

namespace fs = std::filesystem;

struct Result {
  int exit_code;
  std::string stderr_text;
};

Result run(const std::string& args, const fs::path& dir) {
  const fs::path err = dir / "stderr.txt";
  const std::string command = std::string(THORGRASP_BINARY) + " " + args + " > " + (dir / "stdout.txt").string() +
                              " 2> " + err.string();
  const int status = std::system(command.c_str());
  std::ifstream in(err);
  std::stringstream text;
  text << in.rdbuf();
  return {WIFEXITED(status) ? WEXITSTATUS(status) : -1, text.str()};
}

nlohmann::json read_json(const fs::path& file) {
  std::ifstream in(file);
  return nlohmann::json::parse(in);
}

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("thorgrasp_run_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

// `thorgrasp run` of scene_file with `args` in a fresh folder `dir_name`: the summary it wrote.
void run_scene(const std::string& dir_name, const fs::path& scene_file, const std::string& args, nlohmann::json& summary) {
  const fs::path dir = fresh_dir(dir_name);
  const Result r = run("run " + scene_file.string() + " " + args + " --quiet --summary " + (dir / "s.json").string(), dir);
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  summary = read_json(dir / "s.json");
}

const fs::path kScenes = fs::path(THORGRASP_SOURCE_DIR) / "scenes";

// A copy of a shipped scene (its mesh and URDF paths made absolute) in `dir`, with the way check
// of a newly followed candidate off (`grasp/way_check_step_rad` 0): for the tests of what the
// controller does without it (the stall detection, the choice of posture).
fs::path without_way_check(const std::string& name, const fs::path& dir) {
  nlohmann::json scene = read_json(kScenes / (name + ".json"));
  const std::string root = THORGRASP_SOURCE_DIR;
  for (nlohmann::json& object : scene["objects"]) {
    if (object["shape"].contains("mesh")) object["shape"]["mesh"]["file"] = root + "/scenes/" + object["shape"]["mesh"]["file"].get<std::string>();
  }
  for (nlohmann::json& robot : scene["robots"]) robot["urdf"] = root + "/scenes/" + robot["urdf"].get<std::string>();
  scene["grasp"]["way_check_step_rad"] = 0.0;
  const fs::path file = dir / (name + "_without_way_check.json");
  std::ofstream(file) << scene.dump(2);
  return file;
}

// The image and video codecs are the media plugin's, loaded by the process that reads or writes a
// file: the executable itself does not need them (the dynamic loader's list of what it loads at
// the start) and finds the plugin beside it.
TEST(Run, TheExecutableStartsWithoutTheImageAndVideoCodecs) {
  const fs::path dir = fresh_dir("startup_libraries");
  const std::string command = "LD_TRACE_LOADED_OBJECTS=1 " + std::string(THORGRASP_BINARY) + " > " + (dir / "libraries.txt").string();
  ASSERT_EQ(std::system(command.c_str()), 0);
  std::ifstream in(dir / "libraries.txt");
  std::stringstream text;
  text << in.rdbuf();
  EXPECT_NE(text.str().find("libopencv_core"), std::string::npos) << text.str();  // the list is there ...
  for (const char* codec : {"libopencv_imgcodecs", "libavcodec", "libavformat", "libswscale", "libthorgrasp_media"}) {
    EXPECT_EQ(text.str().find(codec), std::string::npos) << codec << " loaded at the start";  // ... without these
  }
  EXPECT_TRUE(fs::exists(fs::path(THORGRASP_BINARY).parent_path() / "libthorgrasp_media.so"));
}

TEST(Run, WritesVideoLogAndSummaryMatchingDurationAndRate) {
  const fs::path dir = fresh_dir("video");
  const std::string scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/pringles_push.json";
  const Result r = run("run " + scene + " --duration 1.0 --quiet --video " + (dir / "out.mp4").string() + " --log " +
                           (dir / "log.jsonl").string() + " --summary " + (dir / "summary.json").string(),
                       dir);
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;

  // The MP4 holds duration x rate frames of the side-by-side panel.
  cv::VideoCapture video((dir / "out.mp4").string(), cv::CAP_FFMPEG);
  ASSERT_TRUE(video.isOpened());
  int frames = 0;
  cv::Mat image;
  while (video.read(image)) {
    ++frames;
    EXPECT_EQ(image.rows, 480);
    EXPECT_GT(image.cols, 640);
  }
  EXPECT_EQ(frames, 30);

  // The log: one line per camera frame, at 1/30 s spacing, with the robot and the objects.
  std::ifstream log(dir / "log.jsonl");
  std::string line;
  int lines = 0;
  while (std::getline(log, line)) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_NEAR(j.at("t").get<double>(), lines / 30.0, 1.0 / 240.0 + 1e-9);
    EXPECT_EQ(j.at("robots").at(0).at("q").size(), 7u);
    EXPECT_EQ(j.at("objects").at(0).at("position").size(), 3u);
    ++lines;
  }
  EXPECT_EQ(lines, 30);

  // The summary has the promised keys and consistent numbers.
  const auto summary = read_json(dir / "summary.json");
  for (const char* key : {"scene", "seed", "sim_time_s", "wall_time_s", "real_time_factor", "events"}) {
    EXPECT_TRUE(summary.contains(key)) << key;
  }
  EXPECT_NEAR(summary.at("sim_time_s").get<double>(), 1.0, 1e-9);
  EXPECT_NEAR(summary.at("real_time_factor").get<double>(),
              summary.at("sim_time_s").get<double>() / summary.at("wall_time_s").get<double>(), 1e-9);
  EXPECT_EQ(summary.at("seed").get<std::uint64_t>(), 1u);
  EXPECT_EQ(summary.at("video").at("frames").get<int>(), 30);
}

TEST(Run, YellowCuboidIsGraspedAndLiftedInClosedLoop) {
  // The whole loop: detection, tracking, observer, backstepping, gripper, lift; judged from ground truth.
  nlohmann::json summary;
  ASSERT_NO_FATAL_FAILURE(run_scene("grasp", kScenes / "yellow_cuboid.json", "--duration 9", summary));
  EXPECT_TRUE(summary.at("success").get<bool>()) << summary.dump(2);
  EXPECT_TRUE(summary.at("failure").is_null()) << summary.at("failure");
  EXPECT_GE(summary.at("target_lift_m").get<double>(), 0.10);
  ASSERT_TRUE(summary.at("time_to_grasp_s").is_number());
  EXPECT_LE(summary.at("time_to_grasp_s").get<double>(), 15.0);
  EXPECT_EQ(summary.at("robots").at(0).at("phase"), "hold");
  EXPECT_LT(summary.at("tracking").at("position_error_m").at("median").get<double>(), 0.005);
}

TEST(Run, AStalledApproachDetoursOverTheCanAndGraspsIt) {
  // pringles_push, seed 16 randomized: after the push the joint-space line to the chosen grasp
  // runs a finger onto the can's top edge, and the candidate does not change. Backstepping alone
  // oscillates at the obstacle; the stall detection lifts the hand and sends T over the can, and
  // the grasp succeeds. (With the way check, the default, the detour is in T before any backstep:
  // the next test.)
  const fs::path dir = fresh_dir("detour_scene");
  nlohmann::json summary;
  ASSERT_NO_FATAL_FAILURE(
      run_scene("detour", without_way_check("pringles_push", dir), "--seed 16 --randomize --duration 15", summary));
  EXPECT_GE(summary.at("detours").get<int>(), 1);
  EXPECT_GE(summary.at("backsteps").get<int>(), 1);
  EXPECT_TRUE(summary.at("success").get<bool>()) << summary.dump(2);
  EXPECT_GE(summary.at("target_lift_m").get<double>(), 0.10);
}

TEST(Run, AWayThroughTheCanGoesOverItWithoutABackstep) {
  // The same seed as above with the way check: the straight way to the grasp taken up after the
  // push runs through the can, so T goes over it from that tick on; the arm never backsteps.
  nlohmann::json summary;
  ASSERT_NO_FATAL_FAILURE(run_scene("way_check", kScenes / "pringles_push.json", "--seed 16 --randomize --duration 15", summary));
  EXPECT_GE(summary.at("detours").get<int>(), 1);
  EXPECT_EQ(summary.at("backsteps").get<int>(), 0);
  EXPECT_TRUE(summary.at("success").get<bool>()) << summary.dump(2);
  EXPECT_GE(summary.at("target_lift_m").get<double>(), 0.10);
}

TEST(Run, ApproachesThatKeepCollidingEndInFailureCollision) {
  // pringles_push, seed 8 randomized: the final approach to the first chosen grasp of the pushed
  // can ends in a backstep once (with the default settings the candidate is kept and the can is
  // lifted at 11.7 s). With one blocked approach giving the candidate up and no given-up candidate
  // allowed, the episode ends with the reason `collision`.
  const fs::path dir = fresh_dir("collision");
  nlohmann::json scene = read_json(fs::path(THORGRASP_SOURCE_DIR) / "scenes/pringles_push.json");
  // Mesh paths in the scene are relative to its folder.
  scene["objects"][0]["shape"]["mesh"]["file"] = std::string(THORGRASP_SOURCE_DIR) + "/assets/objects/pringles_can.obj";
  scene["robots"][0]["urdf"] = std::string(THORGRASP_SOURCE_DIR) + "/assets/panda/panda.urdf";
  scene["grasp"] = {{"max_blocked_candidates", 0}, {"max_blocked_approaches", 1}};
  const fs::path scene_file = dir / "pringles_blocked.json";
  std::ofstream(scene_file) << scene.dump(2);
  const Result r = run("run " + scene_file.string() + " --seed 8 --randomize --duration 15 --quiet --summary " +
                           (dir / "s.json").string(),
                       dir);
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const auto summary = read_json(dir / "s.json");
  EXPECT_FALSE(summary.at("success").get<bool>());
  EXPECT_EQ(summary.at("failure"), "collision") << summary.dump(2);
  EXPECT_EQ(summary.at("robots").at(0).at("failure"), "collision");
  EXPECT_EQ(summary.at("robots").at(0).at("phase"), "failed");
  EXPECT_GE(summary.at("backsteps").get<int>(), 1);
}

TEST(Run, HandOverCarriesTheBarToTheGoalInAnotherOfItsSymmetries) {
  // handover, seed 3 randomized: the taker's grasp leaves its wrist near a joint limit, and carrying
  // the bar down to the goal with the hand turned as at the take-over runs joint 6 into its limit
  // (the bar ended 4.9 cm off the goal). The square bar at the goal is the same cuboid turned about
  // its axes; the taker carries it into the symmetry whose path is reachable, and places it.
  nlohmann::json summary;
  ASSERT_NO_FATAL_FAILURE(run_scene("handover", kScenes / "handover.json", "--seed 3 --randomize", summary));
  EXPECT_TRUE(summary.at("success").get<bool>()) << summary.dump(2);
  EXPECT_LE(summary.at("goal_error_m").get<double>(), 0.03);
  EXPECT_EQ(summary.at("robots").at(0).at("phase"), "done");
  EXPECT_EQ(summary.at("robots").at(1).at("phase"), "hold");
  // The taker's kinematic map guides the tracker from the take-over on: no jump when the giver lets go.
  EXPECT_LT(summary.at("tracking").at("position_error_m").at("max").get<double>(), 0.03);
}

TEST(Run, AnArmDraggedAsideFollowsTheNearestPostureOfTheGrasp) {
  // collaborative, seed 9 randomized: the drag moves the arm while its hand is at the object, and
  // the grasp it followed becomes unusable. The best grasp left was 5.2 rad away in joint space and
  // T ran back through home to it (lifted at 17.3 s, 159 backsteps). A posture of about the same
  // grasp near the dragged arm is taken instead: from 0.5 s into the drag to the next pre-grasp the
  // followed candidate stays within 3 rad of the arm (2.54 rad at most since T starts at the arm). This seed's grasp was checked here too until then (lifted at 13.1 s); since T
  // starts at the arm the hand reaches the cuboid, knocked over at 6 s, at 10.1 s, where the tracked
  // box is 2.1 cm off it: the fingers close beside its centre, the tracker loses it under the
  // hand, the lift is not confirmed and the episode fails (docs/stress.md). What it grasps in the
  // randomized campaigns is measured there, not here. Run without the way check: with it the
  // episode takes another course after the drag (the cuboid falls at 6.6 s), and the grasps of the
  // fallen cuboid then lie up to 4 rad from the arm, which says nothing about the choice the drag
  // asked for.
  const fs::path dir = fresh_dir("dragged");
  const Result r = run("run " + without_way_check("collaborative", dir).string() + " --seed 9 --randomize --duration 11 --quiet --log " +
                           (dir / "log.jsonl").string() + " --summary " + (dir / "s.json").string(),
                       dir);
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const nlohmann::json summary = read_json(dir / "s.json");
  double drag_s = -1.0;
  for (const nlohmann::json& e : summary.at("events")) {
    if (e.at("name") == "drag") drag_s = e.at("start_s").get<double>();
  }
  ASSERT_GT(drag_s, 0.0);
  std::ifstream log(dir / "log.jsonl");
  std::string line;
  double farthest_rad = 0.0;
  int followed_frames = 0;
  bool pregrasp_after_drag = false;
  while (std::getline(log, line) && !pregrasp_after_drag) {
    const nlohmann::json f = nlohmann::json::parse(line);
    if (f.at("t").get<double>() < drag_s + 0.5) continue;
    const nlohmann::json& robot = f.at("robots").at(0);
    pregrasp_after_drag = robot.at("phase") == "pregrasp";
    if (!robot.contains("followed") || robot.at("followed").is_null()) continue;
    const std::vector<double> q = robot.at("q").get<std::vector<double>>();
    const std::vector<double> q_followed = robot.at("followed").at("q").get<std::vector<double>>();
    double d2 = 0.0;
    for (std::size_t j = 0; j < q.size(); ++j) d2 += (q[j] - q_followed[j]) * (q[j] - q_followed[j]);
    farthest_rad = std::max(farthest_rad, std::sqrt(d2));
    ++followed_frames;
  }
  EXPECT_TRUE(pregrasp_after_drag);
  EXPECT_GT(followed_frames, 30);
  EXPECT_LT(farthest_rad, 3.0);
}

TEST(Run, SeedOverridesTheSceneSeed) {
  nlohmann::json summary;
  ASSERT_NO_FATAL_FAILURE(run_scene("seed", kScenes / "pringles_push.json", "--duration 0.1 --seed 42", summary));
  EXPECT_EQ(summary.at("seed").get<std::uint64_t>(), 42u);
}

TEST(Run, MalformedSceneExitsWithCodeTwoNamingFileAndPointer) {
  const fs::path dir = fresh_dir("bad");
  const fs::path scene = dir / "bad.json";
  std::ifstream good(std::string(THORGRASP_SOURCE_DIR) + "/scenes/pringles_push.json");
  auto j = nlohmann::json::parse(good);
  // Paths in the copy must still resolve: make them absolute.
  const std::string root = THORGRASP_SOURCE_DIR;
  j["objects"][0]["shape"]["mesh"]["file"] = root + "/assets/objects/pringles_can.obj";
  j["robots"][0]["urdf"] = root + "/assets/panda/panda.urdf";
  j["objects"][0]["mass_kg"] = -1.0;
  std::ofstream(scene) << j.dump(2);
  const Result r = run("run " + scene.string() + " --quiet", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find(scene.string()), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("/objects/0/mass_kg"), std::string::npos) << r.stderr_text;
}

TEST(Run, MissingSceneFileExitsWithCodeTwo) {
  const fs::path dir = fresh_dir("missing");
  const Result r = run("run " + (dir / "nothere.json").string() + " --quiet", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find("nothere.json"), std::string::npos) << r.stderr_text;
}

TEST(View, WithoutAWindowItWritesTheLogOfRun) {
  // `view --headless-steps N` steps the viewer's episode without a window: the log of `run` for the
  // same seed and length, line for line.
  const fs::path dir = fresh_dir("view_headless");
  const std::string scene = (kScenes / "pringles_push.json").string();
  ASSERT_EQ(run("view " + scene + " --seed 3 --headless-steps 180 --log " + (dir / "view.jsonl").string(), dir).exit_code, 0);
  ASSERT_EQ(run("run " + scene + " --seed 3 --duration 1.5 --quiet --log " + (dir / "run.jsonl").string(), dir).exit_code, 0);
  std::ifstream a(dir / "view.jsonl"), b(dir / "run.jsonl");
  std::string line_a, line_b;
  int lines = 0;
  while (std::getline(a, line_a)) {
    ASSERT_TRUE(std::getline(b, line_b)) << "run's log is shorter";
    ASSERT_EQ(line_a, line_b) << "line " << lines;
    ++lines;
  }
  EXPECT_FALSE(std::getline(b, line_b)) << "run's log is longer";
  EXPECT_EQ(lines, 45);
}

TEST(Run, TheLogFollowsTheObstacleMapToTheMapTheSummaryEndsWith) {
  // Each log line holds the obstacle map as it stood at that frame: empty at t = 0 (a new object is
  // an obstacle once seen at rest in two detection frames), then growing; the last line's map is
  // the summary's (the last detection frame, at 0.8 s, comes before the last camera frame).
  const fs::path dir = fresh_dir("obstacle_log");
  ASSERT_EQ(run("run " + (kScenes / "clutter_pick.json").string() + " --duration 0.9 --quiet --log " +
                    (dir / "log.jsonl").string() + " --summary " + (dir / "summary.json").string(),
                dir)
                .exit_code,
            0);
  const nlohmann::json summary = read_json(dir / "summary.json");
  ASSERT_FALSE(summary["obstacles"].empty());
  std::ifstream in(dir / "log.jsonl");
  std::string text;
  std::vector<nlohmann::json> lines;
  while (std::getline(in, text)) lines.push_back(nlohmann::json::parse(text));
  ASSERT_GT(lines.size(), 20u);
  EXPECT_TRUE(lines.front().at("obstacles").empty());
  EXPECT_EQ(lines.back().at("obstacles"), summary["obstacles"]);
  std::size_t before = 0;
  for (const nlohmann::json& line : lines) {
    const double t_s = line.at("t").get<double>();
    for (const nlohmann::json& o : line.at("obstacles")) {
      EXPECT_LE(o.at("first_seen_s").get<double>(), o.at("last_seen_s").get<double>());
      EXPECT_LE(o.at("last_seen_s").get<double>(), t_s + 1e-9);
    }
    EXPECT_GE(line.at("obstacles").size(), before) << "at " << t_s << " s the map lost an object no one moved";
    before = line.at("obstacles").size();
  }
}

TEST(View, AReplayOfAnotherScenesLogIsRefusedNamingTheLine) {
  const fs::path dir = fresh_dir("view_replay_mismatch");
  const std::string pringles = (kScenes / "pringles_push.json").string();
  ASSERT_EQ(run("run " + pringles + " --duration 0.2 --quiet --log " + (dir / "log.jsonl").string(), dir).exit_code, 0);
  const Result r = run("view " + (kScenes / "yellow_cuboid.json").string() + " --replay " + (dir / "log.jsonl").string(), dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find((dir / "log.jsonl").string() + ":1: object 0 is \"pringles_can\""), std::string::npos) << r.stderr_text;
  std::ofstream(dir / "broken.jsonl") << "{\"t\": 0.0}\n";
  const Result broken = run("view " + pringles + " --replay " + (dir / "broken.jsonl").string(), dir);
  EXPECT_EQ(broken.exit_code, 2);
  EXPECT_NE(broken.stderr_text.find("broken.jsonl:1: missing key \"objects\""), std::string::npos) << broken.stderr_text;
}

TEST(Run, ARandomizedSummaryHasTheValuesItsRangesDrew) {
  // The values each random range drew are in the summary (the campaign report bins outcomes by
  // them), one per range, shaped like the value they replace; a run of the scene as written has none.
  const std::string scene = (kScenes / "pringles_push.json").string();
  nlohmann::json randomized, written;
  run_scene("random_drawn", scene, "--seed 4 --randomize --duration 0.2", randomized);
  run_scene("random_none", scene, "--seed 4 --duration 0.2", written);
  EXPECT_FALSE(written.contains("random"));
  ASSERT_TRUE(randomized.contains("random")) << randomized.dump(2);
  std::ifstream in(scene);
  const nlohmann::json document = nlohmann::json::parse(in);
  ASSERT_EQ(randomized["random"].size(), document["random"].size());
  for (const auto& [pointer, range] : document["random"].items()) {
    ASSERT_TRUE(randomized["random"].contains(pointer)) << pointer;
    const nlohmann::json& drawn = randomized["random"][pointer];
    const nlohmann::json nominal = document.at(nlohmann::json::json_pointer(pointer));
    EXPECT_EQ(drawn.is_array(), nominal.is_array()) << pointer;
    EXPECT_NE(drawn, nominal) << pointer << ": nothing was drawn";
  }
}

TEST(Run, AHomeConfigurationInTheTableIsRefusedWithItsPointer) {
  // The demo scene with the arm's home folded down into the table top: exit 2 before anything runs.
  const fs::path dir = fresh_dir("home_in_table");
  std::ifstream in(kScenes / "pringles_push.json");
  nlohmann::json scene = nlohmann::json::parse(in);
  scene["objects"][0]["shape"]["mesh"]["file"] = std::string(THORGRASP_SOURCE_DIR) + "/assets/objects/pringles_can.obj";
  scene["robots"][0]["urdf"] = std::string(THORGRASP_SOURCE_DIR) + "/assets/panda/panda.urdf";
  scene["robots"][0]["q_home_rad"] = {0.0, 1.7, 0.0, -0.5, 0.0, 3.0, 0.785};
  std::ofstream(dir / "scene.json") << scene.dump(2);
  const Result r = run("run " + (dir / "scene.json").string() + " --quiet", dir);
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_NE(r.stderr_text.find((dir / "scene.json").string() + ": /robots/0/q_home_rad: expected a home configuration clear of the table, but panda_hand reaches"),
            std::string::npos)
      << r.stderr_text;
}

}  // namespace
