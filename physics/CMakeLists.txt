# The simulated world: its description, Bullet (the robots built from their URDFs by physics
# itself), the perturbation actors, the EGL renderer. Bullet stays inside this module: no public
# header includes it (world_impl.hpp is private to physics/). It knows nothing of grasp/.
add_library(thorgrasp_physics
  camera_noise.cpp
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
          opencv_imgproc opencv_imgcodecs thorgrasp_warnings)
