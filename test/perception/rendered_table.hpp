#pragma once
// What the perception tests that render share: a table whose top face is at kTableZ, drawn with
// the project's EGL renderer, the objects each test adds, and a camera 1 m above the table.
// Segment ids: 1 the table, the objects' own otherwise.

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "perception/camera_model.hpp"
#include "perception/obstacle_map.hpp"
#include "physics/mesh.hpp"
#include "physics/renderer.hpp"

namespace thorgrasp::perception::test_support {

inline constexpr double kTableZ = 0.25;          ///< table top height (m), not 0 so that plane offsets matter
inline constexpr std::int32_t kTableId = 1;      ///< the table's segment id

inline const Eigen::Vector3f kRed{0.8f, 0.3f, 0.2f};  ///< the objects' colour unless a test gives another

/// An object on the table: mesh, footprint yaw and position, true box. The mesh is first turned by
/// R_box_mesh (a box or a cylinder laid on its side), and size_m is its box in the yawed frame (z up).
struct TrueObject {
  int mesh = -1;
  Eigen::Vector3d size_m;  ///< bounding box edge lengths
  double yaw_rad = 0.0;
  Eigen::Vector2d xy_m;
  std::int32_t id = 2;
  Eigen::Vector3f colour_rgb = kRed;
  Eigen::Matrix3d R_box_mesh = Eigen::Matrix3d::Identity();
  bool standing_cylinder = false;  ///< its footprint is its mesh's 48-gon, not its box

  Pose T_world_box() const {
    Pose T = Pose::Identity();
    T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(xy_m.x(), xy_m.y(), kTableZ + 0.5 * size_m.z());
    return T;
  }
  Pose T_world_object() const {
    Pose T = T_world_box();
    T.linear() = T.linear() * R_box_mesh;
    return T;
  }
  OrientedBox box() const { return {T_world_box(), size_m}; }
  /// The same object moved on the table by `delta_m`.
  TrueObject moved(const Eigen::Vector2d& delta_m) const {
    TrueObject object = *this;
    object.xy_m += delta_m;
    return object;
  }
};

/// A camera 1 m above the table looking straight down, image right along world -y.
inline CameraModel top_down_camera() {
  CameraModel camera;
  camera.T_world_cam = look_at({0.0, 0.0, kTableZ + 1.0}, {0.0, 0.0, kTableZ}, Eigen::Vector3d::UnitX());
  return camera;
}

/// An object to draw: a mesh of the table's renderer at a pose, with a colour and a segment id.
inline physics::DrawItem object_item(int mesh, const Eigen::Isometry3d& T_world_object, const Eigen::Vector3f& colour_rgb,
                                     std::int32_t segment_id) {
  physics::DrawItem item;
  item.mesh = mesh;
  item.T_world_item = T_world_object;
  item.material.color_rgb = colour_rgb;
  item.segment_id = segment_id;
  return item;
}

/// The renderer with the table (the top face of a thin 2 m box).
class RenderedTable {
 public:
  RenderedTable() : table_mesh_(renderer_.add_mesh(physics::make_box({2.0, 2.0, 0.02}))) {}

  /// Uploads a mesh; its id goes into object_item().
  int add_mesh(const physics::TriangleMesh& mesh) { return renderer_.add_mesh(mesh); }

  /// Renders the table and `objects` (RGB, depth, segmentation).
  physics::RenderOutput render(const CameraModel& camera, const std::vector<physics::DrawItem>& objects,
                               double stamp_s = 0.0) {
    std::vector<physics::DrawItem> items(1);
    items[0].mesh = table_mesh_;
    items[0].T_world_item.translation() = Eigen::Vector3d(0.0, 0.0, kTableZ - 0.01);
    items[0].segment_id = kTableId;
    items.insert(items.end(), objects.begin(), objects.end());
    return renderer_.render(camera, items, physics::Light{}, stamp_s);
  }

  physics::Renderer& renderer() { return renderer_; }

 private:
  physics::Renderer renderer_;
  int table_mesh_;
};

}  // namespace thorgrasp::perception::test_support
