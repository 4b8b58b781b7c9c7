#pragma once
// Draws a World with the Renderer: meshes are uploaded once, poses are read every frame.

#include <map>
#include <random>
#include <vector>

#include "physics/renderer.hpp"
#include "physics/world_spec.hpp"
#include "physics/world.hpp"

namespace thorgrasp::physics {

/// Segmentation ids: objects are 1..N in scene order; everything else has a fixed range.
namespace segment {
constexpr std::int32_t kBackground = 0;
constexpr std::int32_t kFloor = 1000;
constexpr std::int32_t kTable = 1001;
constexpr std::int32_t kRobotBase = 2000;  ///< + 100 * robot index + link index
constexpr std::int32_t kHand = 3000;       ///< + event index
constexpr std::int32_t kOccluder = 4000;   ///< + event index
inline std::int32_t object(std::size_t index) { return static_cast<std::int32_t>(index) + 1; }
}  // namespace segment

/// What a view needs of a world at one instant to draw it: the poses of everything that moves.
/// Taken on the thread that steps the world, drawn anywhere (the video's overview is rendered on a
/// worker thread from one).
struct WorldSnapshot {
  double t_s = 0.0;
  std::vector<Eigen::Isometry3d> object_poses;
  std::vector<std::vector<Eigen::Isometry3d>> link_poses;  ///< per robot, per link
  std::vector<ProxyVisual> proxies;                        ///< hands and occluders present now
  std::vector<std::int32_t> proxy_events;                  ///< index of each proxy's perturbation
};

/// The snapshot of the world as it is now.
WorldSnapshot snapshot(const World& world);

class WorldView {
 public:
  /// Uploads the meshes and textures of the world's table, objects and robots.
  /// Throws std::runtime_error naming the file when a mesh or texture cannot be read.
  WorldView(Renderer& renderer, const World& world);

  /// Draw items for the world as it is now, or as a snapshot saw it.
  std::vector<DrawItem> draw_items(const World& world);
  std::vector<DrawItem> draw_items(const WorldSnapshot& world);

  /// Renders one camera of the scene, with its noise model applied (rng: the camera's own stream).
  RenderOutput render(const CameraSpec& camera, const World& world, std::mt19937_64& rng);
  /// Same, without noise and at the given pose/intrinsics (for overview images).
  RenderOutput render_clean(const perception::CameraModel& camera, const World& world);
  RenderOutput render_clean(const perception::CameraModel& camera, const WorldSnapshot& world,
                            RenderImages images = RenderImages::All);

 private:
  int mesh_for(const ShapeSpec& shape);  // cached proxy meshes

  struct LinkVisual {
    std::size_t robot;
    int link;
    int mesh;
    Eigen::Isometry3d T_link_visual;
    Eigen::Vector3d scale;
    Material material;
  };
  Renderer& renderer_;
  Light light_;
  int table_mesh_ = -1, floor_mesh_ = -1;
  Eigen::Isometry3d T_world_table_ = Eigen::Isometry3d::Identity();
  Eigen::Vector3f table_color_ = Eigen::Vector3f::Constant(0.5f);
  double floor_z_m_ = 0.0;
  std::vector<int> object_meshes_;
  std::vector<Material> object_materials_;
  std::vector<LinkVisual> link_visuals_;
  std::map<std::string, int> proxy_meshes_;
};

}  // namespace thorgrasp::physics
