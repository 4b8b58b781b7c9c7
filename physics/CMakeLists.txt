# The simulated world. Bullet stays inside this module: no public header includes it
# (world_impl.hpp is private to physics/).
add_library(thorgrasp_physics
  camera_noise.cpp
  mesh.cpp
  perturbation.cpp
  renderer.cpp
  world.cpp
  world_spec.cpp
  world_view.cpp
)
target_include_directories(thorgrasp_physics PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_physics
  PUBLIC thorgrasp_perception thorgrasp_grasp Eigen3::Eigen opencv_core
  PRIVATE thorgrasp_bullet assimp::assimp OpenGL::EGL OpenGL::OpenGL
          opencv_imgproc opencv_imgcodecs thorgrasp_warnings)
