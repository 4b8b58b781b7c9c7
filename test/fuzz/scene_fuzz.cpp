// libFuzzer target of the scene loader: any text, read as a scene in scenes/ (so that the
// project's relative asset paths resolve), must load or fail with a SceneError naming the file
// and a JSON pointer. Any other exception, a crash, a sanitizer report, a hang or a blown memory
// limit is a finding. Built by tools/fuzz_scene.sh (clang, -DTHORGRASP_FUZZ=ON), not by the
// normal build; what it found lives on as inputs in test/fuzz/regressions/ (scene_regressions_test).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "app/scene.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  const std::filesystem::path file = std::filesystem::path(THORGRASP_SOURCE_DIR) / "scenes" / "fuzz_input.json";
  try {
    (void)thorgrasp::app::parse_scene(text, file, std::nullopt, thorgrasp::app::Randomize::Yes);
  } catch (const thorgrasp::app::SceneError&) {
    // The one way a bad scene may fail: exit code 2 with its pointer.
  } catch (const std::exception& e) {
    std::fprintf(stderr, "not a SceneError: %s\n", e.what());
    std::abort();
  }
  return 0;
}
