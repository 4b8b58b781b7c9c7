#include "physics/world_view.hpp"

#include <sstream>
#include <stdexcept>

#include "physics/media.hpp"

namespace thorgrasp::physics {

namespace {
std::string shape_key(const ShapeSpec& s) {
  std::ostringstream key;
  key << static_cast<int>(s.kind) << ':' << s.size_m.transpose() << ':' << s.radius_m << ':' << s.height_m << ':'
      << s.mesh_file.string() << ':' << s.mesh_scale;
  return key.str();
}
}  // namespace

WorldView::WorldView(Renderer& renderer, const World& world) : renderer_(renderer) {
  const WorldSpec& scene = world.scene();
  light_ = scene.light;

  // Table and floor.
  table_mesh_ = renderer_.add_mesh(make_box(scene.table.size_m));
  T_world_table_ = Eigen::Translation3d(scene.table.center_xy_m.x(), scene.table.center_xy_m.y(),
                                        scene.table.top_z_m - 0.5 * scene.table.size_m.z()) *
                   Eigen::Isometry3d::Identity();
  floor_mesh_ = renderer_.add_mesh(make_box(Eigen::Vector3d(20.0, 20.0, 0.01)));
  table_color_ = scene.table.color_rgb;
  floor_z_m_ = scene.table.floor_z_m;

  // Objects: the full mesh for rendering (collision uses its convex hull).
  for (const ObjectSpec& object : scene.objects) {
    object_meshes_.push_back(renderer_.add_mesh(render_mesh(object.shape)));
    Material material;
    material.color_rgb = object.color_rgb;
    material.surface = object.surface;
    if (!object.texture_file.empty()) {
      const cv::Mat image = read_image(object.texture_file);
      if (image.empty()) throw std::runtime_error(object.texture_file.string() + ": cannot read the texture image");
      material.texture = renderer_.add_texture(image);
    }
    object_materials_.push_back(material);
  }

  // Robot links: their URDF visuals.
  for (std::size_t r = 0; r < world.robot_count(); ++r) {
    const RobotDescription& robot = world.robot_description(r);
    for (std::size_t l = 0; l < robot.links.size(); ++l) {
      for (const LinkShape& visual : robot.links[l].visuals) {
        LinkVisual v{r, static_cast<int>(l), -1, visual.T_link_shape, visual.scale, Material{}};
        if (visual.shape.kind != ShapeSpec::Kind::Mesh || visual.urdf_color) {
          v.mesh = mesh_for(visual.shape);
          v.material.color_rgb = visual.color_rgb;
          link_visuals_.push_back(v);
          continue;
        }
        // A mesh without a URDF colour shows its own materials: one draw per material.
        for (const MeshMaterialPart& part : load_mesh_materials(visual.shape.mesh_file, visual.shape.mesh_scale)) {
          v.mesh = renderer_.add_mesh(part.mesh);
          v.material = Material{};
          v.material.color_rgb = part.color_rgb;
          if (!part.texture_file.empty()) {
            const cv::Mat image = read_image(part.texture_file);
            if (image.empty()) {
              throw std::runtime_error(visual.shape.mesh_file.string() + ": cannot read its texture image " + part.texture_file.string());
            }
            v.material.texture = renderer_.add_texture(image);
          }
          link_visuals_.push_back(v);
        }
      }
    }
  }
}

int WorldView::mesh_for(const ShapeSpec& shape) {
  const std::string key = shape_key(shape);
  const auto it = proxy_meshes_.find(key);
  if (it != proxy_meshes_.end()) return it->second;
  const int id = renderer_.add_mesh(render_mesh(shape));
  proxy_meshes_.emplace(key, id);
  return id;
}

WorldSnapshot snapshot(const World& world) {
  WorldSnapshot snap;
  snap.t_s = world.time_s();
  for (std::size_t o = 0; o < world.scene().objects.size(); ++o) snap.object_poses.push_back(world.object_pose(o));
  for (std::size_t r = 0; r < world.robot_count(); ++r) snap.link_poses.push_back(world.link_poses(r));
  const auto& events = world.events();
  for (const ProxyVisual& proxy : world.proxies()) {
    std::int32_t event_index = 0;
    for (std::size_t e = 0; e < events.size(); ++e) {
      if (events[e].name == proxy.event) event_index = static_cast<std::int32_t>(e);
    }
    snap.proxies.push_back(proxy);
    snap.proxy_events.push_back(event_index);
  }
  return snap;
}

std::vector<DrawItem> WorldView::draw_items(const World& world) { return draw_items(snapshot(world)); }

// Front to back as far as the scene's layout tells: robots, hands and objects first, then the
// table, the floor last, so that the depth test rejects the pixels they cover before shading them
// (the image is the same in any order: every surface's depth is its own)
std::vector<DrawItem> WorldView::draw_items(const WorldSnapshot& world) {
  std::vector<DrawItem> items;
  for (const LinkVisual& v : link_visuals_) {
    DrawItem item;
    item.mesh = v.mesh;
    item.T_world_item = world.link_poses[v.robot][v.link] * v.T_link_visual;
    item.scale = v.scale;
    item.material = v.material;
    item.segment_id = segment::kRobotBase + 100 * static_cast<std::int32_t>(v.robot) + v.link;
    items.push_back(item);
  }
  for (std::size_t p = 0; p < world.proxies.size(); ++p) {
    const ProxyVisual& proxy = world.proxies[p];
    DrawItem item;
    item.mesh = mesh_for(proxy.shape);
    item.T_world_item = proxy.T_world_body;
    item.material.color_rgb = proxy.color_rgb;
    item.segment_id = (proxy.occluder ? segment::kOccluder : segment::kHand) + world.proxy_events[p];
    items.push_back(item);
  }
  for (std::size_t o = 0; o < object_meshes_.size(); ++o) {
    DrawItem item;
    item.mesh = object_meshes_[o];
    item.T_world_item = world.object_poses[o];
    item.material = object_materials_[o];
    item.segment_id = segment::object(o);
    items.push_back(item);
  }
  DrawItem table;
  table.mesh = table_mesh_;
  table.T_world_item = T_world_table_;
  table.material.color_rgb = table_color_;
  table.segment_id = segment::kTable;
  table.fixed = true;
  items.push_back(table);
  DrawItem floor;
  floor.mesh = floor_mesh_;
  floor.T_world_item = Eigen::Translation3d(0, 0, floor_z_m_ - 0.005) * Eigen::Isometry3d::Identity();
  floor.material.color_rgb = {0.45f, 0.47f, 0.5f};
  floor.segment_id = segment::kFloor;
  floor.fixed = true;
  items.push_back(floor);
  return items;
}

RenderOutput WorldView::render(const CameraSpec& camera, const World& world, std::mt19937_64& rng) {
  RenderOutput out = render_clean(camera.model, world);
  apply_noise(camera.noise, out.frame, rng);
  return out;
}

RenderOutput WorldView::render_clean(const perception::CameraModel& camera, const World& world) {
  return render_clean(camera, snapshot(world));
}

RenderOutput WorldView::render_clean(const perception::CameraModel& camera, const WorldSnapshot& world,
                                     RenderImages images) {
  const std::vector<DrawItem> items = draw_items(world);
  return renderer_.render(camera, items, light_, world.t_s, images);
}

}  // namespace thorgrasp::physics
