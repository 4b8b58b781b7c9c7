# The simulated world: its description, Bullet (the robots built from their URDFs by physics
# itself), the perturbation actors, the EGL renderer. Bullet stays inside this module: no public
# header includes it (world_impl.hpp is private to physics/). It knows nothing of grasp/.
add_library(thorgrasp_physics
  camera_noise.cpp
  media.cpp
  normal_stream.cpp
  mesh.cpp
  perturbation.cpp
  renderer.cpp
  robot_description.cpp
  world.cpp
  world_spec.cpp
  world_view.cpp
)
target_include_directories(thorgrasp_physics PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_physics
  PUBLIC thorgrasp_perception Eigen3::Eigen opencv_core
  PRIVATE thorgrasp_bullet assimp::assimp OpenGL::EGL OpenGL::OpenGL urdfdom::urdfdom_model console_bridge::console_bridge
          opencv_imgproc ${CMAKE_DL_LIBS} thorgrasp_warnings)

# Image and video files (OpenCV's codecs, FFmpeg) in a plugin that physics/media.cpp loads at the
# first such file: linked into the executables, those libraries would add some 200 shared objects
# and 0.17 s to the start of every process. Nothing links it; it is built with physics and written
# next to the thorgrasp executable.
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libswscale libavutil)
add_library(thorgrasp_media SHARED media_plugin.cpp)
target_include_directories(thorgrasp_media PRIVATE "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_media PRIVATE Eigen3::Eigen opencv_core opencv_imgcodecs PkgConfig::FFMPEG thorgrasp_warnings)
set_target_properties(thorgrasp_media PROPERTIES OUTPUT_NAME thorgrasp_media LIBRARY_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}"
                                                 CXX_VISIBILITY_PRESET hidden)
add_dependencies(thorgrasp_physics thorgrasp_media)
set_source_files_properties(media.cpp PROPERTIES COMPILE_DEFINITIONS
                            "THORGRASP_MEDIA_PLUGIN_BUILT=\"$<TARGET_FILE:thorgrasp_media>\"")
