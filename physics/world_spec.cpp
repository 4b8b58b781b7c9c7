#include "physics/world_spec.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

#include "physics/mesh.hpp"

namespace thorgrasp::physics {

double reach_below_origin(const ShapeSpec& shape, const Eigen::Matrix3d& R) {
  // The world's -z seen in the shape's frame: the support distance of the shape in that direction.
  const Eigen::Vector3d down = -R.row(2).transpose();
  const double axial = std::abs(down.z()), radial = down.head<2>().norm();
  switch (shape.kind) {
    case ShapeSpec::Kind::Box: return 0.5 * shape.size_m.dot(down.cwiseAbs());
    case ShapeSpec::Kind::Cylinder: return 0.5 * shape.height_m * axial + shape.radius_m * radial;
    case ShapeSpec::Kind::Sphere: return shape.radius_m;
    case ShapeSpec::Kind::Capsule: return 0.5 * shape.height_m * axial + shape.radius_m;
    case ShapeSpec::Kind::Mesh: {
      double reach = -std::numeric_limits<double>::infinity();
      for (const Eigen::Vector3f& p : load_mesh(shape.mesh_file, shape.mesh_scale).positions) {
        reach = std::max(reach, down.dot(p.cast<double>()));
      }
      return reach;
    }
  }
  throw std::logic_error("reach_below_origin: unknown shape kind");
}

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
