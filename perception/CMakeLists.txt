# What a real robot runs too: no Bullet, no ground truth. PCL stays inside pcl_registration.cpp
# and particle_tracker.cpp (slow to compile); no public header includes it.
add_library(thorgrasp_perception
  camera_model.cpp
  detection.cpp
  fast_gicp.cpp
  features.cpp
  fft_correlation.cpp
  obstacle_map.cpp
  particle_tracker.cpp
  peak_refinement.cpp
  pcl_registration.cpp
  point_cloud.cpp
  siamese_tracker.cpp
  target_mask.cpp
  thor_gicp_tracker.cpp
  thor_memory.cpp
)
target_include_directories(thorgrasp_perception PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_perception
  PUBLIC Eigen3::Eigen opencv_core opencv_imgproc opencv_dnn
  PRIVATE thorgrasp_pcl OpenMP::OpenMP_CXX thorgrasp_warnings)
