cmake_minimum_required(VERSION 3.25)
project(thorgrasp VERSION 0.1.0 LANGUAGES C CXX)

# Release by default: the simulator and the tracker are far too slow unoptimized.
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(THORGRASP_BUILD_TESTS "Build the GoogleTest suites and benchmarks" ON)
option(THORGRASP_SANITIZE "Build with AddressSanitizer and UBSan" OFF)
option(THORGRASP_FUZZ "Build test/fuzz/scene_fuzz with libFuzzer, ASan and UBSan (clang)" OFF)
if(THORGRASP_SANITIZE)
  # Every report fails the run: UBSan does not carry on past undefined behaviour.
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
if(THORGRASP_SANITIZE OR THORGRASP_FUZZ)
  # Under ASan, Eigen stops trusting malloc's 16-byte alignment and pads its own allocations, while
  # the Debian PCL libraries, built without ASan, do not: a cloud allocated on one side and freed on
  # the other is "free of an address not malloc()-ed". glibc's and ASan's malloc both align to 16,
  # which is all Eigen needs here (no AVX): keep Eigen on malloc as in the release build.
  add_compile_definitions(EIGEN_MALLOC_ALREADY_ALIGNED=1)
endif()
if(THORGRASP_FUZZ)  # coverage for libFuzzer in every library the target links
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- Third-party dependencies (Debian 12 packages, see setup.sh) ----
find_package(Threads REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs videoio dnn)
set(OpenGL_GL_PREFERENCE GLVND)
find_package(OpenGL REQUIRED COMPONENTS EGL OpenGL)
find_package(assimp REQUIRED)
find_package(Qhull REQUIRED CONFIG)  # convex hulls of collision meshes (grasp/convex_hull.cpp)
find_package(urdfdom REQUIRED)
find_package(console_bridge REQUIRED)  # urdfdom's logging, routed into our messages
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(OpenMP REQUIRED)

# PCL without VTK (VTK drags in MPI and slows configure from 0.2 s to 3.5 s); wrapped in one target.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK ON)
find_package(PCL 1.12 REQUIRED COMPONENTS common filters registration tracking kdtree search octree)
add_library(thorgrasp_pcl INTERFACE)
target_include_directories(thorgrasp_pcl SYSTEM INTERFACE ${PCL_INCLUDE_DIRS})
target_link_libraries(thorgrasp_pcl INTERFACE ${PCL_LIBRARIES})
target_compile_definitions(thorgrasp_pcl INTERFACE ${PCL_DEFINITIONS})

# Bullet in double precision (see docs/design.md: float GJK misreports mm-scale contacts).
# The float64 config gives relative paths and no imported target; wrap it in one.
find_package(Bullet REQUIRED CONFIG CONFIGS BulletConfig-float64.cmake)
add_library(thorgrasp_bullet INTERFACE)
target_include_directories(thorgrasp_bullet SYSTEM INTERFACE "${BULLET_ROOT_DIR}/${BULLET_INCLUDE_DIR}")
target_compile_definitions(thorgrasp_bullet INTERFACE BT_USE_DOUBLE_PRECISION)
foreach(lib LinearMath BulletCollision BulletDynamics)
  find_library(THORGRASP_${lib}_LIB NAMES ${lib}-float64
               PATHS "${BULLET_ROOT_DIR}/${BULLET_LIBRARY_DIRS}" NO_DEFAULT_PATH REQUIRED)
  list(APPEND THORGRASP_BULLET_LIBS "${THORGRASP_${lib}_LIB}")
endforeach()
target_link_libraries(thorgrasp_bullet INTERFACE ${THORGRASP_BULLET_LIBS})

# Warnings for the project's own code only.
add_library(thorgrasp_warnings INTERFACE)
target_compile_options(thorgrasp_warnings INTERFACE -Wall -Wextra -Wpedantic -Wno-unused-parameter -Wno-deprecated-enum-enum-conversion)

# Where the repository's data lives, for tests and for default asset paths.
set(THORGRASP_SOURCE_DIR "${CMAKE_CURRENT_SOURCE_DIR}")

add_subdirectory(perception)
add_subdirectory(grasp)
add_subdirectory(physics)
add_subdirectory(app)

if(THORGRASP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(test)
endif()

# The scene loader's libFuzzer target (tools/fuzz_scene.sh): clang only, never in the normal build.
if(THORGRASP_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "THORGRASP_FUZZ needs clang (CMAKE_CXX_COMPILER=clang++), got ${CMAKE_CXX_COMPILER_ID}")
  endif()
  add_executable(scene_fuzz test/fuzz/scene_fuzz.cpp)
  target_compile_definitions(scene_fuzz PRIVATE THORGRASP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_compile_options(scene_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_options(scene_fuzz PRIVATE -fsanitize=fuzzer)
  target_link_libraries(scene_fuzz PRIVATE thorgrasp_scene thorgrasp_warnings)
  set_target_properties(scene_fuzz PROPERTIES RUNTIME_OUTPUT_DIRECTORY "${PROJECT_BINARY_DIR}")
endif()
