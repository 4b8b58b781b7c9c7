#include "physics/world_spec.hpp"

namespace thorgrasp::physics {

std::string PerturbationSpec::type_name() const { return std::string(kPerturbationTypes.at(action.index())); }

std::optional<std::size_t> WorldSpec::find_object(const std::string& object_name) const {
  for (std::size_t i = 0; i < objects.size(); ++i) {
    if (objects[i].name == object_name) return i;
  }
  return std::nullopt;
}

std::optional<std::size_t> WorldSpec::find_robot(const std::string& robot_name) const {
  for (std::size_t i = 0; i < robots.size(); ++i) {
    if (robots[i].name == robot_name) return i;
  }
  return std::nullopt;
}

const CameraSpec* WorldSpec::camera_with_role(CameraSpec::Role role) const {
  for (const CameraSpec& camera : cameras) {
    if (camera.role == role) return &camera;
  }
  return nullptr;
}

}  // namespace thorgrasp::physics
