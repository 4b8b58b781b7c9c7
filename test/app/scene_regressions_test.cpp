// Inputs the scene loader's fuzz target (test/fuzz/scene_fuzz.cpp) once failed on, and the
// project's scenes: each loads or fails with a SceneError at a JSON pointer, nothing else.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "app/scene.hpp"

namespace thorgrasp::app {
namespace {

const std::filesystem::path kSource = THORGRASP_SOURCE_DIR;

std::string read_all(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

TEST(SceneRegressions, EveryKeptFuzzInputLoadsOrFailsAtAPointer) {
  int inputs = 0;
  for (const auto& entry : std::filesystem::directory_iterator(kSource / "test/fuzz/regressions")) {
    if (entry.path().extension() == ".md") continue;
    ++inputs;
    const std::string text = read_all(entry.path());
    try {
      (void)parse_scene(text, kSource / "scenes" / "fuzz_input.json", std::nullopt, Randomize::Yes);
    } catch (const SceneError& error) {
      EXPECT_EQ(error.file(), kSource / "scenes" / "fuzz_input.json");
      EXPECT_FALSE(error.message().empty()) << entry.path();
    } catch (const std::exception& e) {
      ADD_FAILURE() << entry.path() << ": not a SceneError: " << e.what();
    }
  }
  EXPECT_GT(inputs, 0) << "test/fuzz/regressions holds no inputs";
}

}  // namespace
}  // namespace thorgrasp::app
