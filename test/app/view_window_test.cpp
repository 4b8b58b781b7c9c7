// `thorgrasp view` as a person uses it: on a virtual X display (Xvfb), the mouse drags the can
// (xdotool sends the X events), P takes a screenshot, K saves the session, Esc quits. Needs the
// Debian packages xvfb and xdotool (setup.sh installs them).
#include <gtest/gtest.h>

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

bool on_path(const std::string& program) {
  return std::system(("command -v " + program + " > /dev/null 2>&1").c_str()) == 0;
}

// A child process, stopped when it goes out of scope: SIGTERM first, so that a server such as
// Xvfb removes its lock file and socket (a SIGKILLed Xvfb leaves /tmp/.X<n>-lock behind), then
// SIGKILL if it has not exited within two seconds.
class Child {
 public:
  /// `pass_fd`, when given, is handed to the child as its file descriptor 3.
  Child(const std::vector<std::string>& args, const fs::path& out, const fs::path& err, int pass_fd = -1) {
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_addopen(&actions, 2, err.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (pass_fd >= 0) posix_spawn_file_actions_adddup2(&actions, pass_fd, 3);
    std::vector<char*> argv;
    for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    if (posix_spawnp(&pid_, argv[0], &actions, nullptr, argv.data(), environ) != 0) pid_ = -1;
    posix_spawn_file_actions_destroy(&actions);
  }
  ~Child() {
    if (pid_ <= 0 || exited_) return;
    kill(pid_, SIGTERM);
    if (!wait(2.0)) {
      kill(pid_, SIGKILL);
      waitpid(pid_, nullptr, 0);
    }
  }
  bool started() const { return pid_ > 0; }
  /// The exit code, waiting at most `timeout_s`; nullopt when it is still running.
  std::optional<int> wait(double timeout_s) {
    if (exited_) return code_;
    const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    do {
      int status = 0;
      if (waitpid(pid_, &status, WNOHANG) == pid_) {
        exited_ = true;
        code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        return code_;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    } while (std::chrono::steady_clock::now() < until);
    return std::nullopt;
  }

 private:
  pid_t pid_ = -1;
  bool exited_ = false;
  int code_ = 0;
};

std::optional<json> read_json(const fs::path& file) {
  std::ifstream in(file);
  if (!in) return std::nullopt;
  try {
    return json::parse(in);
  } catch (const json::exception&) {
    return std::nullopt;
  }
}

std::vector<json> read_lines(const fs::path& file) {
  std::ifstream in(file);
  std::vector<json> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(json::parse(line));
  return lines;
}

Eigen::Vector3d position(const json& pose) {
  return {pose["position"][0].get<double>(), pose["position"][1].get<double>(), pose["position"][2].get<double>()};
}

// Runs a shell command: its exit status (as std::system gives it) and what it printed on stdout.
std::pair<int, std::string> run_command(const std::string& command) {
  FILE* pipe = popen(command.c_str(), "r");
  if (!pipe) return {-1, {}};
  std::string out;
  char buffer[256];
  while (std::fgets(buffer, sizeof buffer, pipe)) out += buffer;
  return {pclose(pipe), out};
}

// Runs xdotool; its exit status. What it printed is kept in xdotool_said() for a failure message.
std::string& xdotool_said() {
  static std::string said;
  return said;
}
int xdotool(const std::string& display, const std::string& args) {
  const auto [code, out] = run_command("DISPLAY=" + display + " xdotool " + args + " 2>&1");
  xdotool_said() = "xdotool " + args + ": " + out;
  return code;
}

// The first line xdotool printed (its own errors left out).
std::string xdotool_output(const std::string& display, const std::string& args) {
  const std::string out = run_command("DISPLAY=" + display + " xdotool " + args + " 2> /dev/null").second;
  return out.substr(0, out.find('\n'));
}

void sleep_s(double s) { std::this_thread::sleep_for(std::chrono::duration<double>(s)); }

// One virtual display for the suite.
class ViewWindow : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!on_path("Xvfb") || !on_path("xdotool")) return;
    // ctest may run two of these test processes at once: Xvfb picks a free display itself
    // (-displayfd) and writes its number to the pipe once it accepts connections, so that no two
    // processes race for one number (and none connects to the other's server, which goes away
    // when the other's tests end).
    int pipe_fds[2];
    if (pipe2(pipe_fds, O_CLOEXEC) != 0) return;
    const fs::path dir = fs::temp_directory_path() / ("thorgrasp_view_window_xvfb_" + std::to_string(getpid()));
    fs::create_directories(dir);
    xvfb_ = new Child({"Xvfb", "-displayfd", "3", "-screen", "0", "1280x800x24", "-nolisten", "tcp"}, dir / "out.txt",
                      dir / "err.txt", pipe_fds[1]);
    close(pipe_fds[1]);
    std::string number;
    char c = 0;
    while (read(pipe_fds[0], &c, 1) == 1 && c != '\n') number += c;  // EOF if Xvfb fails
    close(pipe_fds[0]);
    if (!number.empty()) {
      display_ = ":" + number;
      setenv("DISPLAY", display_.c_str(), 1);
    }
  }
  // The display's server goes with the suite (before, every run left its Xvfb behind).
  static void TearDownTestSuite() {
    delete xvfb_;
    xvfb_ = nullptr;
  }
  void SetUp() override {
    ASSERT_TRUE(on_path("Xvfb") && on_path("xdotool")) << "this test needs Xvfb and xdotool (Debian: xvfb, xdotool; setup.sh installs them)";
    ASSERT_TRUE(xvfb_ && xvfb_->started() && !display_.empty()) << "Xvfb did not start";
  }
  static fs::path fresh_dir(const std::string& name) {
    const fs::path dir = fs::temp_directory_path() / ("thorgrasp_view_window_test_" + name);
    fs::remove_all(dir);
    fs::create_directories(dir);
    return dir;
  }
  // Waits for the viewer's status file to say that t > t_s; returns it.
  static std::optional<json> wait_for_status(const fs::path& file, double t_s) {
    std::optional<json> status;
    for (int i = 0; i < 600; ++i) {  // up to a minute for the window and the first frames
      status = read_json(file);
      if (status && (*status)["t_s"].get<double>() > t_s) return status;
      sleep_s(0.1);
    }
    return status;
  }

  static inline std::string display_;
  static inline Child* xvfb_ = nullptr;
};

TEST_F(ViewWindow, DraggingTheCanWithTheMouseMovesItAndTheRobotFollows) {
  const fs::path dir = fresh_dir("drag");
  const std::string display = display_;

  // The viewer on the demo scene.
  const std::string scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/pringles_push.json";
  Child viewer({THORGRASP_BINARY, "view", scene, "--status", (dir / "status.json").string(), "--log",
                (dir / "log.jsonl").string(), "--save-dir", (dir / "saved").string()},
               dir / "stdout.txt", dir / "stderr.txt");
  ASSERT_TRUE(viewer.started());
  const std::optional<json> status = wait_for_status(dir / "status.json", 0.5);
  ASSERT_TRUE(status && (*status)["t_s"].get<double>() > 0.5) << "the viewer did not start simulating";
  const std::string window = xdotool_output(display, "search --sync --name \"thorgrasp view\"");
  ASSERT_FALSE(window.empty()) << "no window named \"thorgrasp view\"";

  // Press on the can, drag it 150 px to the right over a second, hold, let go.
  const json& can = (*status)["objects"][0];
  ASSERT_EQ(can["name"], "pringles_can");
  ASSERT_TRUE(can.contains("pixel")) << "the can is not in the view";
  const int x = static_cast<int>(can["pixel"][0].get<double>()), y = static_cast<int>(can["pixel"][1].get<double>());
  ASSERT_EQ(xdotool(display, "mousemove --window " + window + " " + std::to_string(x) + " " + std::to_string(y)), 0);
  sleep_s(0.2);
  ASSERT_EQ(xdotool(display, "mousedown 1"), 0);
  for (int k = 1; k <= 30; ++k) {
    xdotool(display, "mousemove --window " + window + " " + std::to_string(x + 5 * k) + " " + std::to_string(y));
    sleep_s(0.033);
  }
  sleep_s(0.8);
  ASSERT_EQ(xdotool(display, "mouseup 1"), 0);
  sleep_s(1.5);  // the robot re-plans on the moved can
  ASSERT_EQ(xdotool(display, "key --window " + window + " p"), 0);
  sleep_s(0.5);
  ASSERT_EQ(xdotool(display, "key --window " + window + " k"), 0);
  sleep_s(0.5);
  const auto viewer_stderr = [&] {
    std::ifstream in(dir / "stderr.txt");
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  ASSERT_FALSE(viewer.wait(0.0).has_value()) << "the viewer quit before Esc; its stderr:\n" << viewer_stderr();
  // Only the press: the viewer quits on it and destroys its window, so that a key release sent
  // after it (as `xdotool key` does) may find no window and fail with BadWindow.
  if (xdotool(display, "keydown --window " + window + " Escape") != 0) {
    const std::string said = xdotool_said();
    const std::optional<int> gone = viewer.wait(2.0);
    FAIL() << said << "\nthe viewer " << (gone ? "exited with " + std::to_string(*gone) : std::string("is running"))
           << "; windows named thorgrasp view: " << xdotool_output(display, "search --name \"thorgrasp view\"")
           << "\nits stderr:\n" << viewer_stderr();
  }
  const std::optional<int> code = viewer.wait(30.0);
  ASSERT_TRUE(code.has_value()) << "the viewer did not quit on Esc";
  EXPECT_EQ(*code, 0) << viewer_stderr();

  // The screenshot (read back from the window) shows the scene: not blank, the table's brown present.
  const cv::Mat shot = cv::imread((dir / "saved/screenshot_1.png").string());
  ASSERT_FALSE(shot.empty()) << "no screenshot";
  EXPECT_EQ(shot.cols, 1280);
  EXPECT_EQ(shot.rows, 720);
  int brown = 0;
  for (int r = 0; r < shot.rows; ++r) {
    for (int c = 0; c < shot.cols - 320; ++c) {
      const cv::Vec3b p = shot.at<cv::Vec3b>(r, c);  // BGR
      if (p[2] > 100 && p[2] > p[1] + 15 && p[1] > p[0] + 15) ++brown;
    }
  }
  EXPECT_GT(brown, shot.rows * (shot.cols - 320) / 10) << "the table is not in the 3-D view";

  // The saved scene has the drag; the log shows the can following it and the robot re-aiming.
  fs::path saved;
  for (const auto& entry : fs::directory_iterator(dir / "saved")) {
    if (entry.path().extension() == ".json") saved = entry.path();
  }
  ASSERT_FALSE(saved.empty()) << "no saved scene";
  const json document = *read_json(saved);
  const json& drag = document["perturbations"].back();
  ASSERT_EQ(drag["type"], "drag");
  const Eigen::Vector3d first(drag["path"].front()["position_m"][0].get<double>(), drag["path"].front()["position_m"][1].get<double>(),
                              drag["path"].front()["position_m"][2].get<double>());
  const Eigen::Vector3d last(drag["path"].back()["position_m"][0].get<double>(), drag["path"].back()["position_m"][1].get<double>(),
                             drag["path"].back()["position_m"][2].get<double>());
  const double drag_m = (last - first).norm();
  EXPECT_GT(drag_m, 0.15);
  const double start_s = drag["at_s"].get<double>(), end_s = start_s + drag["duration_s"].get<double>();

  const std::vector<json> log = read_lines(dir / "log.jsonl");
  std::optional<Eigen::Vector3d> can_before, followed_before, followed_after;
  std::vector<Eigen::Vector3d> can_during;  // from the press to half a second after the release
  for (const json& line : log) {
    const double t = line["t"].get<double>();
    const json& robot = line["robots"][0];
    if (t <= start_s) {
      can_before = position(line["objects"][0]);
      if (robot.contains("followed")) followed_before = position(robot["followed"]["tcp"]);
    } else if (t <= end_s + 0.5) {
      can_during.push_back(position(line["objects"][0]));
    }
    // The last candidate followed after the release: a can the pull tipped over may be lost later.
    if (t > end_s && robot.contains("followed")) followed_after = position(robot["followed"]["tcp"]);
  }
  ASSERT_TRUE(can_before && !can_during.empty());
  // The can trails the mouse by the spring's stretch, at most its force bound over its stiffness
  // (docs/viewer.md: objects 40 N over 1000 N/m, 4 cm), 1 cm more for friction. Where the robot's
  // hand reaches the can later it may push it on, so the test takes the can's farthest travel
  // while the mouse held it.
  const double max_trail_m = 40.0 / 1000.0;
  double travel_m = 0.0;
  for (const Eigen::Vector3d& p : can_during) travel_m = std::max(travel_m, (p - *can_before).head<2>().norm());
  EXPECT_GT(travel_m, drag_m - max_trail_m - 0.01) << "the can did not follow the mouse";
  ASSERT_TRUE(followed_before.has_value()) << "no followed grasp candidate before the drag (at " << start_s << " s)";
  ASSERT_TRUE(followed_after.has_value()) << "no followed grasp candidate after the drag (ended at " << end_s << " s; log to "
                                          << log.back()["t"].get<double>() << " s)";
  EXPECT_GT((*followed_after - *followed_before).norm(), 0.05) << "the followed candidate did not move with the can";

  // The input latency was measured (it is reported, not asserted: a timed figure).
  const json final_status = *read_json(dir / "status.json");
  EXPECT_GT(final_status["input_latency_ms"]["count"].get<int>(), 10);
}

TEST_F(ViewWindow, AReplayShowsTheLoggedFramesAndScrubsWithTheKeysAndTheBar) {
  // A 2-second log of `run`, replayed: End shows its last frame, Home its first, a click at the
  // middle of the timeline bar the frame at the middle of the episode; nothing is simulated.
  const fs::path dir = fresh_dir("replay");
  const std::string scene = std::string(THORGRASP_SOURCE_DIR) + "/scenes/pringles_push.json";
  ASSERT_EQ(std::system((std::string(THORGRASP_BINARY) + " run " + scene + " --duration 2 --quiet --log " +
                         (dir / "run.jsonl").string() + " > /dev/null").c_str()),
            0);
  const std::vector<json> log = read_lines(dir / "run.jsonl");
  ASSERT_EQ(log.size(), 60u);
  const double last_t = log.back()["t"].get<double>();

  Child viewer({THORGRASP_BINARY, "view", scene, "--replay", (dir / "run.jsonl").string(), "--status",
                (dir / "status.json").string(), "--save-dir", (dir / "saved").string()},
               dir / "stdout.txt", dir / "stderr.txt");
  ASSERT_TRUE(viewer.started());
  std::optional<json> status = wait_for_status(dir / "status.json", -1.0);
  ASSERT_TRUE(status) << "the replay did not start";
  EXPECT_DOUBLE_EQ((*status)["t_s"].get<double>(), 0.0);
  const std::string window = xdotool_output(display_, "search --sync --name \"thorgrasp view\"");
  ASSERT_FALSE(window.empty());

  const auto shown_t = [&] {
    sleep_s(1.2);  // the status is rewritten twice a second
    return (*read_json(dir / "status.json"))["t_s"].get<double>();
  };
  xdotool(display_, "key --window " + window + " End");
  EXPECT_DOUBLE_EQ(shown_t(), last_t);
  xdotool(display_, "key --window " + window + " Home");
  EXPECT_DOUBLE_EQ(shown_t(), 0.0);
  xdotool(display_, "key --window " + window + " Right Right Right");
  EXPECT_DOUBLE_EQ(shown_t(), log[3]["t"].get<double>());
  // The bar spans the 3-D view (960 px wide, 12 px margins) 21 px above its bottom edge.
  xdotool(display_, "mousemove --window " + window + " " + std::to_string(12 + 936 / 2) + " " + std::to_string(720 - 21));
  xdotool(display_, "click 1");
  EXPECT_NEAR(shown_t(), 0.5 * last_t, 0.05);
  // The can is where the log has it at that frame: replayed, not simulated.
  const json final_status = *read_json(dir / "status.json");
  const double t = final_status["t_s"].get<double>();
  bool found = false;
  for (const json& line : log) {
    if (line["t"].get<double>() != t) continue;
    found = true;
    EXPECT_EQ(final_status["objects"][0]["position"], line["objects"][0]["position"]);
  }
  EXPECT_TRUE(found) << "no logged frame at t = " << t;
  xdotool(display_, "keydown --window " + window + " Escape");  // the press only, as above
  const std::optional<int> code = viewer.wait(30.0);
  ASSERT_TRUE(code.has_value());
  EXPECT_EQ(*code, 0);
}

}  // namespace
