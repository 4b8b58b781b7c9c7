find_package(benchmark REQUIRED)
find_package(glfw3 3.3 REQUIRED)

# The scene loader (JSON -> Scene, every error a SceneError at its pointer): its own library, so
# that the fuzz target (test/fuzz) links it without the episode, the renderer's users and CLI11.
add_library(thorgrasp_scene
  scene_json.cpp
  scene_loader.cpp
  scene_random.cpp
  scene_settings.cpp
  scene_world.cpp
)
target_include_directories(thorgrasp_scene PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_scene
  PUBLIC thorgrasp_physics thorgrasp_perception thorgrasp_grasp nlohmann_json::nlohmann_json
  PRIVATE thorgrasp_warnings)

# The steppable episode, its stages and subscribers (log, video, summary), the commands and the
# benchmarks; main.cpp alone includes CLI11.
add_library(thorgrasp_app
  bench.cpp
  bench_grasp.cpp
  bench_json.cpp
  bench_registration.cpp
  bench_siamese.cpp
  collateral.cpp
  episode.cpp
  episode_log.cpp
  episode_model.cpp
  episode_summary.cpp
  episode_video.cpp
  metrics.cpp
  output.cpp
  plot.cpp
  run.cpp
  stage_camera.cpp
  stage_command.cpp
  stage_control.cpp
  stage_observe.cpp
  stage_obstacles.cpp
  stage_physics.cpp
  stage_track.cpp
  stress.cpp
  stress_report.cpp
  target_detection.cpp
  track_eval.cpp
  video.cpp
  video_writer.cpp
  worker.cpp
  view.cpp
  view_replay.cpp
  view_session.cpp
)
target_include_directories(thorgrasp_app PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_app
  PUBLIC thorgrasp_scene thorgrasp_physics thorgrasp_perception thorgrasp_grasp nlohmann_json::nlohmann_json
         opencv_core opencv_imgproc
  PRIVATE benchmark::benchmark glfw OpenGL::OpenGL thorgrasp_warnings)

add_executable(thorgrasp main.cpp)
target_compile_definitions(thorgrasp PRIVATE THORGRASP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp PRIVATE thorgrasp_app CLI11::CLI11 thorgrasp_warnings)
set_target_properties(thorgrasp PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}")
