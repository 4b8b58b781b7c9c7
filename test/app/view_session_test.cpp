// The viewer's simulation half: untouched it is the `run` episode; touched, the scene it saves
// replays the episode exactly.
#include "app/view_session.hpp"

#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include "app/run.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {
namespace {

namespace fs = std::filesystem;
const fs::path kPringles = fs::path(THORGRASP_SOURCE_DIR) / "scenes/pringles_push.json";

fs::path fresh_dir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() / ("thorgrasp_view_session_test_" + name);
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<std::string> lines_of(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(line);
  return lines;
}

// `ticks` control ticks of a paused session, and back when they are stepped.
// The index of the first line that differs, or -1 when the files have the same lines.
long first_difference(const std::vector<std::string>& a, const std::vector<std::string>& b) {
  for (std::size_t i = 0; i < std::min(a.size(), b.size()); ++i) {
    if (a[i] != b[i]) return static_cast<long>(i);
  }
  return a.size() == b.size() ? -1 : static_cast<long>(std::min(a.size(), b.size()));
}

void step(ViewSession& session, int ticks) {
  const std::uint64_t until = session.latest().tick + static_cast<std::uint64_t>(ticks);
  for (int i = 0; i < ticks; ++i) session.step_once();
  session.wait_for_tick(until);
}

TEST(ViewSession, UntouchedItIsTheRunEpisode) {
  // As fast as it goes, 240 control ticks (2 s): the log of `run --duration 2`, line by line.
  const fs::path dir = fresh_dir("untouched");
  const Scene scene = load_scene(kPringles);
  ViewSessionOptions options;
  options.speed = 0.0;
  options.max_ticks = 240;
  options.log = dir / "view.jsonl";
  {
    ViewSession session(scene, kPringles, options);
    session.start();
    session.wait_done();
    EXPECT_NEAR(session.latest().t_s, 2.0, 1e-9);
  }
  RunOptions run;
  run.duration_s = 2.0;
  run.progress = false;
  run.log = dir / "run.jsonl";
  run_episode(scene, run);
  const std::vector<std::string> viewed = lines_of(dir / "view.jsonl"), ran = lines_of(dir / "run.jsonl");
  ASSERT_EQ(viewed.size(), 60u);
  EXPECT_EQ(first_difference(viewed, ran), -1);
}

TEST(ViewSession, TheSceneItSavesReplaysWhatThePersonDid) {
  // Paused, tick by tick: grab the can, pull it sideways, let go, carry it back with a move, hold
  // the board in front of the camera and take it away; then run to the end. `run` on the saved
  // scene writes the same log, line for line, and the can went where it was pulled.
  const fs::path dir = fresh_dir("replay");
  const Scene scene = load_scene(kPringles);
  ViewSessionOptions options;
  options.paused = true;
  options.speed = 0.0;
  options.settings.duration_s = 4.0;
  options.log = dir / "view.jsonl";
  fs::path saved;
  Eigen::Vector3d grabbed_at, final_can;
  {
    ViewSession session(scene, kPringles, options);
    session.start();
    step(session, 120);
    const Eigen::Vector3d can = session.latest().world.object_poses[0].translation();
    grabbed_at = can + Eigen::Vector3d(0.0, 0.0, 0.05);
    session.grab(physics::segment::object(0), grabbed_at);
    step(session, 1);
    ASSERT_EQ(session.latest().dragging, std::optional<std::string>("pringles_can"));
    for (int k = 1; k <= 12; ++k) {
      session.drag_to(grabbed_at + Eigen::Vector3d(0.0, 0.01 * k, 0.0));
      step(session, 3);
    }
    step(session, 60);
    session.release();
    step(session, 30);
    EXPECT_FALSE(session.latest().dragging);
    session.toggle_occluder();
    step(session, 40);
    EXPECT_TRUE(session.latest().occluder);
    session.toggle_occluder();
    session.move_object(physics::segment::object(0), Eigen::Vector3d(0.0, -0.05, 0.0));
    session.set_paused(false);
    session.wait_done();
    final_can = session.latest().world.object_poses[0].translation();
    saved = session.save_scene(dir / "saved");
    EXPECT_TRUE(session.summary().contains("success"));
  }

  // The saved scene: the interactions as perturbations, paths rebased to its folder.
  std::ifstream in(saved);
  const nlohmann::json document = nlohmann::json::parse(in);
  ASSERT_EQ(document["perturbations"].size(), 4u);  // the scene's push, then the drag, the board, the move
  EXPECT_EQ(document["perturbations"][1]["type"], "drag");
  EXPECT_EQ(document["perturbations"][1]["path"].size(), 13u);
  EXPECT_EQ(document["perturbations"][2]["type"], "occluder");
  EXPECT_EQ(document["perturbations"][3]["type"], "move_object");

  RunOptions run;
  run.progress = false;
  run.log = dir / "replay.jsonl";
  run_episode(load_scene(saved), run);
  const std::vector<std::string> viewed = lines_of(dir / "view.jsonl"), replayed = lines_of(dir / "replay.jsonl");
  ASSERT_EQ(viewed.size(), 120u);
  const long differs = first_difference(viewed, replayed);
  EXPECT_EQ(differs, -1) << "viewed:   " << viewed[static_cast<std::size_t>(std::max(differs, 0L))].substr(0, 400)
                         << "\nreplayed: " << replayed[static_cast<std::size_t>(std::max(differs, 0L))].substr(0, 400);
  EXPECT_GT((final_can - (grabbed_at - Eigen::Vector3d(0, 0, 0.05))).head<2>().norm(), 0.04);  // it moved
}

TEST(ViewSession, GrabbingNothingChangesNothing) {
  // A click on the table or the floor adds no perturbation.
  const Scene scene = load_scene(kPringles);
  ViewSessionOptions options;
  options.paused = true;
  ViewSession session(scene, kPringles, options);
  session.start();
  session.grab(physics::segment::kTable, Eigen::Vector3d(0.4, 0.0, 0.0));
  session.grab(physics::segment::kFloor, Eigen::Vector3d(0.4, 0.0, -0.7));
  step(session, 2);
  EXPECT_FALSE(session.latest().dragging);
  EXPECT_EQ(session.latest().world.proxies.size(), 0u);
}

}  // namespace
}  // namespace thorgrasp::app
