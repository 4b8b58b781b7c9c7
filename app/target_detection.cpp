#include "app/target_detection.hpp"

#include <stdexcept>

#include "app/metrics.hpp"
#include "perception/detection.hpp"

namespace thorgrasp::app {

TargetDetection detect_target(const Scene& scene, const physics::World& world, physics::WorldView& view,
                              std::size_t target, std::mt19937_64& rng) {
  const physics::CameraSpec* camera = scene.camera_with_role(physics::CameraSpec::Role::Detection);
  if (!camera) throw std::runtime_error(scene.file.string() + ": tracking needs a camera with role \"detection\"");
  const physics::RenderOutput top = view.render(*camera, world, rng);
  const std::vector<perception::DetectedObject> detected = perception::detect_objects(top.frame, scene.tracker.detection);
  if (detected.empty()) throw std::runtime_error(scene.file.string() + ": detection found no object on the table");

  // The detection nearest the target's true position is the one to score.
  const Eigen::Isometry3d T_true = world.object_pose(target);
  const auto distance = [&](const perception::DetectedObject& d) {
    return (d.T_world_box.translation() - T_true.translation()).norm();
  };
  const perception::DetectedObject* chosen = &detected.front();
  for (const auto& d : detected) {
    if (distance(d) < distance(*chosen)) chosen = &d;
  }
  TargetDetection out;
  out.object = *chosen;
  out.T_detected_true = chosen->T_world_box.inverse() * T_true;
  out.error = {{"position_error_m", distance(*chosen)},
               {"rotation_error_rad", box_frame_angle_rad(chosen->T_world_box.linear(), T_true.linear())},
               {"size_m", {chosen->size_m.x(), chosen->size_m.y(), chosen->size_m.z()}},
               {"objects_detected", detected.size()}};
  return out;
}

}  // namespace thorgrasp::app
