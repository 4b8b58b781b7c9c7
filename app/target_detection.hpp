#pragma once
// The start of tracking in an episode: detect the objects from the top-down camera (paper step 1)
// and pick the one nearest the target's true pose (the only use of ground truth: choosing which
// detection is scored).

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>
#include <random>

#include "app/scene.hpp"
#include "perception/tracker.hpp"
#include "physics/world.hpp"
#include "physics/world_view.hpp"

namespace thorgrasp::app {

struct TargetDetection {
  perception::DetectedObject object;
  Eigen::Isometry3d T_detected_true = Eigen::Isometry3d::Identity();  ///< fixed offset, removed from errors
  nlohmann::json error;  ///< the detection error: position, rotation (modulo box axes), size, count
};

/// Renders the scene's detection camera now and detects the target. Throws std::runtime_error when
/// the scene has no detection camera or nothing is detected.
TargetDetection detect_target(const Scene& scene, const physics::World& world, physics::WorldView& view,
                              std::size_t target, std::mt19937_64& rng);

}  // namespace thorgrasp::app
