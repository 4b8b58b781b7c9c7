# Robot kinematics, the collision model, the grasp observer, backstepping and the grasp phases. Public interface: Eigen only.
# urdfdom is a private dependency of the one file that reads robot descriptions; assimp and qhull
# of the one that reads collision meshes and computes their hulls.
add_library(thorgrasp_grasp
  backstepping.cpp
  carry_plan.cpp
  collision_model.cpp
  convex_hull.cpp
  grasp_approach.cpp
  grasp_carry.cpp
  grasp_close.cpp
  grasp_controller.cpp
  grasp_hand_over.cpp
  ik.cpp
  kinematics.cpp
  observer.cpp
  robot_model.cpp
)
target_include_directories(thorgrasp_grasp PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(thorgrasp_grasp
  PUBLIC Eigen3::Eigen Threads::Threads
  PRIVATE urdfdom::urdfdom_model assimp::assimp Qhull::qhull_r thorgrasp_warnings)
