#include "physics/world_spec.hpp"

#include <algorithm>

namespace thorgrasp::physics {

std::string PerturbationSpec::type_name() const { return std::string(kPerturbationTypes.at(action.index())); }

std::string PerturbationSpec::body() const {
  return std::visit(
      [](const auto& a) -> std::string {
        using T = std::decay_t<decltype(a)>;
        if constexpr (std::is_same_v<T, PushObject> || std::is_same_v<T, MoveObject>) return a.object;
        if constexpr (std::is_same_v<T, DisplaceArm>) return a.robot + "/" + a.link;
        if constexpr (std::is_same_v<T, DragBody>) return a.object.empty() ? a.robot + "/" + a.link : a.object;
        return "";
      },
      action);
}

const Eigen::Vector3d& DragBody::target_at(double t_s) const {
  // The path is short (one entry per control tick of a mouse drag at most): a binary search.
  const auto after = std::upper_bound(path.begin(), path.end(), t_s + 1e-12,
                                      [](double t, const Target& target) { return t < target.t_s; });
  return after == path.begin() ? path.front().position_m : std::prev(after)->position_m;
}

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
