find_package(GTest REQUIRED)
include(GoogleTest)

# The unit tests: no episode, no command line, no cluster. Label "unit"; target unit_tests builds
# only them (the sanitizer build of .ci/run: cmake --build --preset debug --target unit_tests,
# then ctest --preset debug-unit). The others run whole episodes and stay release-only.
set(THORGRASP_UNIT_TESTS
    robot_model_test kinematics_test observer_test ik_test backstepping_test carry_plan_test grasp_controller_test
    collision_model_test convex_hull_test world_test robot_description_test camera_model_test mesh_test renderer_test
    camera_noise_test normal_stream_test scene_test scene_regressions_test features_test thor_memory_test siamese_tracker_test
    registration_test target_mask_test detection_test obstacle_map_test particle_tracker_test thor_gicp_tracker_test
    worker_test media_test)
add_custom_target(unit_tests)
# Tests that drive a real-time window with xdotool on a virtual display: run alone (RUN_SERIAL). Two
# such viewers, or one beside a test running episodes on both cores, starve each other, and an X
# request of the script then fails (about one run in three of `ctest -j2` on the 2-core machine).
set(THORGRASP_SERIAL_TESTS view_window_test)

# thorgrasp_add_test(<name> <source> <libraries...>): one GoogleTest executable registered with ctest.
function(thorgrasp_add_test name source)
  set(labels "")
  add_executable(${name} ${source})
  if(name IN_LIST THORGRASP_UNIT_TESTS)
    set(labels unit)
    add_dependencies(unit_tests ${name})
  endif()
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main thorgrasp_warnings)
  target_compile_definitions(${name} PRIVATE THORGRASP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  if(TARGET thorgrasp)
    target_compile_definitions(${name} PRIVATE THORGRASP_BINARY="$<TARGET_FILE:thorgrasp>")
  endif()
  set(serial FALSE)
  if(name IN_LIST THORGRASP_SERIAL_TESTS)
    set(serial TRUE)
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 RUN_SERIAL ${serial} LABELS "${labels}")
endfunction()

thorgrasp_add_test(robot_model_test grasp/robot_model_test.cpp thorgrasp_grasp)
thorgrasp_add_test(kinematics_test grasp/kinematics_test.cpp thorgrasp_grasp)
thorgrasp_add_test(observer_test grasp/observer_test.cpp thorgrasp_grasp)
thorgrasp_add_test(ik_test grasp/ik_test.cpp thorgrasp_grasp)
thorgrasp_add_test(backstepping_test grasp/backstepping_test.cpp thorgrasp_grasp)
thorgrasp_add_test(carry_plan_test grasp/carry_plan_test.cpp thorgrasp_grasp)
thorgrasp_add_test(grasp_controller_test grasp/grasp_controller_test.cpp thorgrasp_grasp)
thorgrasp_add_test(collision_model_test grasp/collision_model_test.cpp thorgrasp_grasp thorgrasp_bullet)
thorgrasp_add_test(convex_hull_test grasp/convex_hull_test.cpp thorgrasp_grasp)
thorgrasp_add_test(media_test physics/media_test.cpp thorgrasp_physics opencv_core)
thorgrasp_add_test(world_test physics/world_test.cpp thorgrasp_physics thorgrasp_scene thorgrasp_bullet opencv_imgcodecs)
thorgrasp_add_test(robot_description_test physics/robot_description_test.cpp thorgrasp_physics thorgrasp_grasp)
thorgrasp_add_test(run_test app/run_test.cpp nlohmann_json::nlohmann_json opencv_videoio opencv_core)
thorgrasp_add_test(stress_test app/stress_test.cpp thorgrasp_app)
thorgrasp_add_test(slurm_test app/slurm_test.cpp nlohmann_json::nlohmann_json)
thorgrasp_add_test(episode_test app/episode_test.cpp thorgrasp_app opencv_videoio opencv_core)
# The worker alone (app/worker.cpp needs only the standard library), so that the unit build does
# not build the app library for it
find_package(Threads REQUIRED)
thorgrasp_add_test(worker_test app/worker_test.cpp Threads::Threads)
target_sources(worker_test PRIVATE ${PROJECT_SOURCE_DIR}/app/worker.cpp)
target_include_directories(worker_test PRIVATE ${PROJECT_SOURCE_DIR})
thorgrasp_add_test(video_writer_test app/video_writer_test.cpp thorgrasp_app opencv_videoio opencv_core)
thorgrasp_add_test(view_session_test app/view_session_test.cpp thorgrasp_app)
thorgrasp_add_test(view_window_test app/view_window_test.cpp nlohmann_json::nlohmann_json Eigen3::Eigen opencv_imgcodecs opencv_core)
thorgrasp_add_test(camera_model_test perception/camera_model_test.cpp thorgrasp_perception)
thorgrasp_add_test(mesh_test physics/mesh_test.cpp thorgrasp_physics)
thorgrasp_add_test(renderer_test physics/renderer_test.cpp thorgrasp_physics opencv_imgproc)
thorgrasp_add_test(camera_noise_test physics/camera_noise_test.cpp thorgrasp_physics opencv_imgproc)
thorgrasp_add_test(normal_stream_test physics/normal_stream_test.cpp thorgrasp_physics opencv_core)
thorgrasp_add_test(scene_test app/scene_test.cpp thorgrasp_scene nlohmann_json::nlohmann_json)
thorgrasp_add_test(scene_regressions_test app/scene_regressions_test.cpp thorgrasp_scene)
thorgrasp_add_test(features_test perception/features_test.cpp thorgrasp_perception opencv_imgproc)
thorgrasp_add_test(thor_memory_test perception/thor_memory_test.cpp thorgrasp_perception)
thorgrasp_add_test(siamese_tracker_test perception/siamese_tracker_test.cpp thorgrasp_perception opencv_imgproc)
thorgrasp_add_test(registration_test perception/registration_test.cpp thorgrasp_perception)
thorgrasp_add_test(target_mask_test perception/target_mask_test.cpp thorgrasp_perception)
thorgrasp_add_test(detection_test perception/detection_test.cpp thorgrasp_physics thorgrasp_perception opencv_imgproc)
thorgrasp_add_test(obstacle_map_test perception/obstacle_map_test.cpp thorgrasp_physics thorgrasp_perception opencv_imgproc)
thorgrasp_add_test(particle_tracker_test perception/particle_tracker_test.cpp thorgrasp_physics thorgrasp_perception)
thorgrasp_add_test(thor_gicp_tracker_test perception/thor_gicp_tracker_test.cpp thorgrasp_scene thorgrasp_physics thorgrasp_perception)
thorgrasp_add_test(bench_json_test app/bench_json_test.cpp nlohmann_json::nlohmann_json)
thorgrasp_add_test(track_eval_test app/track_eval_test.cpp nlohmann_json::nlohmann_json opencv_imgcodecs opencv_core)
