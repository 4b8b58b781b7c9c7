// The world keys of a scene: physics, table, light, objects, robots, cameras, perturbations
// (docs/scene-format.md), read into physics::WorldSpec.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <numbers>
#include <set>

#include "app/scene_parts.hpp"
#include "grasp/collision_model.hpp"
#include "grasp/grasp_phase.hpp"
#include "grasp/kinematics.hpp"
#include "grasp/robot_model.hpp"
#include "physics/mesh.hpp"
#include "physics/robot_description.hpp"

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

namespace {

/// Grasp controller phases a trigger can wait for: all of them.
std::vector<std::string_view> phase_names() {
  std::vector<std::string_view> names;
  for (grasp::GraspPhase phase : grasp::kGraspPhases) names.emplace_back(grasp::phase_name(phase));
  return names;
}

}  // namespace

// ---- Geometry ----

/// A robot's home may touch the table by this much (its collision shapes are conservative).
constexpr double kHomePenetration_m = 0.005;

/// Meshes of objects, hands and occluders: at most this many triangles.
constexpr std::size_t kMaxMeshTriangles = 1'000'000;

namespace {
/// The "position" and "rpy_deg" of a pose node (its keys checked by the caller).
Eigen::Isometry3d pose_keys(const Node& node) {
  Eigen::Vector3d rpy_deg = Eigen::Vector3d::Zero();
  node.read("rpy_deg", rpy_deg);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = node.at("position").vector<3>();
  T.linear() = rotation_from_rpy_deg(rpy_deg);
  return T;
}
}  // namespace

/// {"position": [x, y, z], "rpy_deg": [r, p, y]}.
Eigen::Isometry3d read_pose(const Node& node) {
  node.expect_keys({"position", "rpy_deg"});
  return pose_keys(node);
}

/// A pose of an object (where it starts, where a person puts it): read_pose's keys and "on_table".
/// With "on_table": true the position's z is the height of the object's lowest point above the
/// table top (0: standing on it), whatever its shape, scale and orientation.
Eigen::Isometry3d read_object_pose(const Node& node, const ShapeSpec& shape, const TableSpec& table) {
  node.expect_keys({"position", "rpy_deg", "on_table"});
  bool on_table = false;
  node.read("on_table", on_table);
  Eigen::Isometry3d T = pose_keys(node);
  if (on_table) {
    if (T.translation().z() < 0.0) {
      node.at("position").fail("expected the lowest point's height above the table top (>= 0, \"on_table\": true), got " +
                               format_number(T.translation().z()));
    }
    T.translation().z() += table.top_z_m + reach_below_origin(shape, T.linear());
  }
  return T;
}

/// A direction that is not zero, normalized.
Eigen::Vector3d read_direction(const Node& node) {
  const Eigen::Vector3d v = node.vector<3>();
  if (v.norm() < 1e-9) node.fail("expected a non-zero direction vector");
  return v.normalized();
}

/// {"eye": [...], "target": [...], "up": [0, 0, 1]} -> camera pose (x right, y down, z forward).
perception::Pose read_look_at(const Node& node) {
  node.expect_keys({"eye", "target", "up"});
  const Eigen::Vector3d eye = node.at("eye").vector<3>();
  const Eigen::Vector3d target = node.at("target").vector<3>();
  if ((target - eye).norm() < 1e-6) node.at("target").fail("expected a target different from the eye");
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  node.read("up", up);
  if (up.norm() < 1e-9 || (target - eye).normalized().cross(up.normalized()).norm() < 1e-6) {
    (node.has("up") ? node.at("up") : node)
        .fail("expected an up vector [" + format_number(up.x()) + ", " + format_number(up.y()) + ", " +
              format_number(up.z()) + "] that is not parallel to the viewing direction (target - eye)");
  }
  return perception::look_at(eye, target, up);
}

// ---- Scene parts ----

/// {"box": {...}} | {"cylinder": {...}} | {"sphere": {...}} | {"capsule": {...}} | {"mesh": {...}}.
ShapeSpec read_shape(const Node& node) {
  const std::vector<std::string_view> kinds = {"box", "cylinder", "sphere", "capsule", "mesh"};
  node.expect_keys(kinds);
  const std::string kind = node.exactly_one_of(kinds);
  const Node body = node.at(kind);
  ShapeSpec shape;
  if (kind == "box") {
    body.expect_keys({"size_m"});
    shape.kind = ShapeSpec::Kind::Box;
    shape.size_m = body.at("size_m").vector<3>(Range::positive());
  } else if (kind == "cylinder") {
    body.expect_keys({"radius_m", "height_m"});
    shape.kind = ShapeSpec::Kind::Cylinder;
    shape.radius_m = body.at("radius_m").number(Range::positive());
    shape.height_m = body.at("height_m").number(Range::positive());
  } else if (kind == "sphere") {
    body.expect_keys({"radius_m"});
    shape.kind = ShapeSpec::Kind::Sphere;
    shape.radius_m = body.at("radius_m").number(Range::positive());
  } else if (kind == "capsule") {
    body.expect_keys({"radius_m", "length_m"});
    shape.kind = ShapeSpec::Kind::Capsule;
    shape.radius_m = body.at("radius_m").number(Range::positive());
    shape.height_m = body.at("length_m").number(Range::positive());
  } else {
    body.expect_keys({"file", "scale"});
    shape.kind = ShapeSpec::Kind::Mesh;
    shape.mesh_file = body.at("file").existing_file();
    body.read("scale", shape.mesh_scale, Range::positive());
    // The mesh must load as the simulator and the renderer will load it, and be a solid body.
    physics::TriangleMesh mesh;
    try {
      mesh = physics::load_mesh(shape.mesh_file, shape.mesh_scale);
    } catch (const std::runtime_error& e) {
      body.at("file").fail(std::string("expected a mesh that can be read: ") + e.what());
    }
    if (mesh.triangle_count() > kMaxMeshTriangles) {
      body.at("file").fail("expected at most " + std::to_string(kMaxMeshTriangles) + " triangles, got " +
                           std::to_string(mesh.triangle_count()) + " (simplify the mesh: every contact query walks its hull)");
    }
    const auto [lo, hi] = physics::bounds(mesh);
    const Eigen::Vector3d extent = hi - lo;
    if (extent.minCoeff() < 1e-3) {
      body.at("file").fail("expected a solid of at least 1 mm in every direction, got a mesh of " + format_number(extent.x()) +
                           " x " + format_number(extent.y()) + " x " + format_number(extent.z()) + " m (after the scale)");
    }
  }
  return shape;
}

Surface read_surface(const Node& node) {
  return node.one_of(std::array{"matte", "reflective"}) == "matte" ? Surface::Matte : Surface::Reflective;
}

ObjectSpec read_object(const Node& node, const TableSpec& table) {
  node.expect_keys({"name", "shape", "mass_kg", "friction", "spinning_friction", "rolling_friction", "restitution",
                    "color_rgb", "texture", "surface", "symmetry", "pose"});
  ObjectSpec object;
  object.name = node.at("name").name();
  object.shape = read_shape(node.at("shape"));
  node.read("mass_kg", object.mass_kg, Range::positive());
  node.read("friction", object.friction, Range::non_negative());
  node.read("spinning_friction", object.spinning_friction, Range::non_negative());
  node.read("rolling_friction", object.rolling_friction, Range::non_negative());
  node.read("restitution", object.restitution, Range::unit());
  node.read_color("color_rgb", object.color_rgb);
  if (const auto texture = node.find("texture")) object.texture_file = texture->existing_file();
  if (const auto surface = node.find("surface")) object.surface = read_surface(*surface);
  object.symmetry = object.shape.kind == ShapeSpec::Kind::Cylinder ? Symmetry::Axial : Symmetry::None;
  if (const auto symmetry = node.find("symmetry")) {
    object.symmetry = symmetry->one_of(std::array{"none", "axial"}) == "none" ? Symmetry::None : Symmetry::Axial;
  }
  object.T_world_object = read_object_pose(node.at("pose"), object.shape, table);
  return object;
}

void read_physics(const Node& node, PhysicsSpec& physics) {
  node.expect_keys({"dt_s", "solver_iterations", "gravity_mps2"});
  // At least 10 us: a smaller step would run an episode for ever (1e-300 s was accepted once).
  node.read("dt_s", physics.dt_s, Range::interval(1e-5, false, 0.01, false));
  node.read("solver_iterations", physics.solver_iterations, 1, 1000);
  node.read("gravity_mps2", physics.gravity_mps2);
}

void read_table(const Node& node, TableSpec& table) {
  node.expect_keys({"size_m", "center_xy_m", "top_z_m", "friction", "color_rgb", "floor_z_m"});
  node.read("size_m", table.size_m, Range::positive());
  node.read("center_xy_m", table.center_xy_m);
  node.read("top_z_m", table.top_z_m);
  node.read("friction", table.friction, Range::non_negative());
  node.read_color("color_rgb", table.color_rgb);
  const double bottom_z_m = table.top_z_m - table.size_m.z();
  node.read("floor_z_m", table.floor_z_m, Range::at_most(bottom_z_m, "the table's bottom face"));
  if (table.floor_z_m > bottom_z_m) {
    node.fail("expected the table's bottom face (top_z_m - size_m[2] = " + format_number(bottom_z_m) +
              ") above the floor at floor_z_m = " + format_number(table.floor_z_m));
  }
}

void read_light(const Node& node, Light& light) {
  node.expect_keys({"direction_world", "ambient", "diffuse", "specular", "shininess"});
  if (const auto direction = node.find("direction_world")) light.direction_world = read_direction(*direction);
  node.read("ambient", light.ambient, Range::unit());
  node.read("diffuse", light.diffuse, Range::unit());
  node.read("specular", light.specular, Range::non_negative());
  node.read("shininess", light.shininess, Range::positive());
}

/// Yield torques of the arm's motors for `dof` joints: shoulder and elbow 12 Nm, wrist 4 Nm. Gravity is
/// compensated separately, so these only resist motion; a firm human pull (~100 N) displaces the arm.
std::vector<double> default_motor_torques_nm(std::size_t dof) {
  std::vector<double> torques(dof, 4.0);
  std::fill_n(torques.begin(), std::min<std::size_t>(dof, 4), 12.0);
  return torques;
}

/// Fails unless the array at `node` has one value per arm joint.
void expect_joint_count(const Node& node, std::size_t count, std::size_t dof) {
  if (count != dof) {
    node.fail("expected " + std::to_string(dof) + " values (one per joint in q_home_rad), got " +
              std::to_string(count));
  }
}

RobotEntry read_robot(const Node& node) {
  node.expect_keys({"name", "urdf", "tcp_link", "tcp_offset", "package_paths", "base", "q_home_rad", "gripper_width_m",
                    "motor_max_torque_nm", "grip_force_n", "script", "grasp"});
  RobotSpec robot;
  robot.name = node.at("name").name();
  robot.urdf_file = node.at("urdf").existing_file();
  if (const auto tcp = node.find("tcp_link")) {
    robot.tcp_link = tcp->string();
    if (robot.tcp_link.empty()) tcp->fail("expected the name of a link, got an empty string");
  }
  if (const auto offset = node.find("tcp_offset")) robot.T_link_tcp = read_pose(*offset);
  // package://NAME/... meshes: the scene's folders first, then THORGRASP_PACKAGE_PATH's (':'-separated).
  if (const auto paths = node.find("package_paths")) {
    for (const Node& path : paths->elements()) robot.package_paths.push_back(path.existing_folder());
  }
  if (const char* env = std::getenv("THORGRASP_PACKAGE_PATH")) {
    std::string list = env;
    for (std::size_t start = 0; start <= list.size();) {
      const std::size_t end = std::min(list.find(':', start), list.size());
      if (end > start) robot.package_paths.emplace_back(list.substr(start, end - start));
      start = end + 1;
    }
  }
  if (const auto base = node.find("base")) robot.T_world_base = read_pose(*base);

  // The URDF as the simulator and as the controllers will read it: both must load it (meshes, the
  // TCP link, the finger joints), and it says how many arm joints there are.
  std::size_t urdf_dof = 0;
  std::vector<std::string> link_names;
  RobotDescription description;
  grasp::RobotModel model;
  try {
    description = read_robot_description(robot.urdf_file, robot.tcp_link, robot.package_paths);
    urdf_dof = static_cast<std::size_t>(description.dof());
    for (const RobotLink& l : description.links) link_names.push_back(l.name);
    model = grasp::load_urdf(robot.urdf_file, urdf_options(robot));
    // Visual meshes that show their own materials: each must read, with its textures present.
    for (const RobotLink& l : description.links) {
      for (const LinkShape& visual : l.visuals) {
        if (visual.shape.kind != ShapeSpec::Kind::Mesh || visual.urdf_color) continue;
        for (const MeshMaterialPart& part : load_mesh_materials(visual.shape.mesh_file)) {
          if (!part.texture_file.empty() && !std::filesystem::is_regular_file(part.texture_file)) {
            throw std::runtime_error(visual.shape.mesh_file.string() + ": texture " + part.texture_file.string() + " not found");
          }
        }
      }
    }
  } catch (const std::runtime_error& e) {
    node.at("urdf").fail(std::string("expected a usable robot description: ") + e.what());
  }

  // Home configuration: one angle per arm joint of the URDF.
  const Node q_home = node.at("q_home_rad");
  robot.q_home_rad = q_home.numbers();
  if (robot.q_home_rad.size() != urdf_dof) {
    q_home.fail("expected " + std::to_string(urdf_dof) + " joint angles (the arm joints of " + robot.urdf_file.filename().string() +
                "), got " + std::to_string(robot.q_home_rad.size()));
  }
  const std::size_t dof = robot.q_home_rad.size();
  for (std::size_t i = 0; i < dof; ++i) {  // within the joint limits of the URDF
    const RobotLink& joint = description.links[static_cast<std::size_t>(description.arm_links[i])];
    if (robot.q_home_rad[i] < joint.lower - 1e-9 || robot.q_home_rad[i] > joint.upper + 1e-9) {
      q_home.elements()[i].fail("expected an angle within the limits of " + joint.joint_name + ", [" + format_number(joint.lower) +
                             ", " + format_number(joint.upper) + "] rad, got " + format_number(robot.q_home_rad[i]));
    }
  }
  node.read("gripper_width_m", robot.gripper_width_home_m, Range::non_negative());
  robot.motor_max_torque_nm = default_motor_torques_nm(dof);
  if (const auto torques = node.find("motor_max_torque_nm")) {
    robot.motor_max_torque_nm = torques->numbers(Range::positive());
    expect_joint_count(*torques, robot.motor_max_torque_nm.size(), dof);
  }
  node.read("grip_force_n", robot.grip_force_n, Range::positive());
  return {std::move(robot), std::move(link_names), std::move(model)};
}

void check_home_clear_of_table(const Node& node, const RobotSpec& robot, const grasp::RobotModel& model, const TableSpec& table) {
  // The controllers' own model of the arm (grasp/), at home, against the table top.
  grasp::Kinematics kin(model, robot.T_world_base);
  kin.update(Eigen::Map<const Eigen::VectorXd>(robot.q_home_rad.data(), static_cast<Eigen::Index>(robot.q_home_rad.size())));
  grasp::Cuboid top;
  top.T_world_box.translation() = Eigen::Vector3d(table.center_xy_m.x(), table.center_xy_m.y(), table.top_z_m - 0.5 * table.size_m.z());
  top.half_extents_m = 0.5 * table.size_m;
  const grasp::CollisionModel collision(model);
  std::vector<int> base_links;  // the links fixed to the base stand on the table by design
  for (std::size_t l = 0; l < model.links.size(); ++l) {  // links are in tree order: parents first
    const int j = model.links[l].parent_joint;
    const bool fixed_to_base = j >= 0 && model.joints[static_cast<std::size_t>(j)].type == grasp::Joint::Type::Fixed &&
                               std::find(base_links.begin(), base_links.end(), model.joints[static_cast<std::size_t>(j)].parent_link) !=
                                   base_links.end();
    if (j < 0 || fixed_to_base) base_links.push_back(static_cast<int>(l));
  }
  for (const grasp::Distance& d : collision.distances(kin, top, base_links)) {
    if (d.distance_m < -kHomePenetration_m) {
      node.at("q_home_rad")
          .fail("expected a home configuration clear of the table, but " + model.links[static_cast<std::size_t>(d.link)].name +
                " reaches " + format_number(std::round(-1e3 * d.distance_m)) + " mm into it");
    }
  }
}

std::vector<JointKeyframe> read_script(const Node& node, const RobotSpec& robot) {
  // Keyframes strictly increasing in time; the gripper keeps its last width unless given.
  std::vector<JointKeyframe> keyframes;
  if (const auto script = node.find("script")) {
    double gripper_width_m = robot.gripper_width_home_m;
    for (const Node& entry : script->elements()) {
      entry.expect_keys({"t_s", "q_rad", "gripper_width_m"});
      JointKeyframe keyframe;
      keyframe.t_s = entry.at("t_s").number(keyframes.empty()
                                                ? Range::non_negative()
                                                : Range::above(keyframes.back().t_s, "the previous keyframe's t_s"));
      const Node q = entry.at("q_rad");
      keyframe.q_rad = q.numbers();
      expect_joint_count(q, keyframe.q_rad.size(), robot.q_home_rad.size());
      entry.read("gripper_width_m", gripper_width_m, Range::non_negative());
      keyframe.gripper_width_m = gripper_width_m;
      keyframes.push_back(std::move(keyframe));
    }
  }
  return keyframes;
}

perception::CameraIntrinsics read_intrinsics(const Node& node) {
  node.expect_keys({"fx", "fy", "cx", "cy", "width", "height", "fov_y_deg"});
  perception::CameraIntrinsics K;
  K.width = node.at("width").integer(16, 8192);
  K.height = node.at("height").integer(16, 8192);

  // Either a vertical field of view (square pixels, centred principal point) or all four numbers.
  const std::vector<std::string_view> pinhole = {"fx", "fy", "cx", "cy"};
  const bool any_pinhole = std::any_of(pinhole.begin(), pinhole.end(), [&](auto key) { return node.has(key); });
  if (node.has("fov_y_deg")) {
    if (any_pinhole) node.fail("expected either \"fov_y_deg\" or \"fx\", \"fy\", \"cx\", \"cy\", not both");
    const double fov_y_deg = node.at("fov_y_deg").number(Range::interval(0.0, true, 180.0, true));
    K.fy = 0.5 * K.height / std::tan(0.5 * fov_y_deg * std::numbers::pi / 180.0);
    K.fx = K.fy;
    K.cx = 0.5 * (K.width - 1);
    K.cy = 0.5 * (K.height - 1);
  } else if (!any_pinhole) {
    node.fail("expected either \"fov_y_deg\" or \"fx\", \"fy\", \"cx\", \"cy\"");
  } else {
    K.fx = node.at("fx").number();
    K.fy = node.at("fy").number();
    K.cx = node.at("cx").number();
    K.cy = node.at("cy").number();
  }
  if (const std::string problem = perception::intrinsics_problem(K); !problem.empty()) node.fail(problem);
  return K;
}

NoiseModel read_noise(const Node& node) {
  node.expect_keys({"enabled", "depth_sigma_k_per_m", "edge_threshold_m", "edge_dropout_prob", "rgb_sigma"});
  NoiseModel noise;
  node.read("enabled", noise.enabled);
  node.read("depth_sigma_k_per_m", noise.depth_sigma_k_per_m, Range::non_negative());
  node.read("edge_threshold_m", noise.edge_threshold_m, Range::positive());
  node.read("edge_dropout_prob", noise.edge_dropout_prob, Range::unit());
  node.read("rgb_sigma", noise.rgb_sigma, Range::non_negative());
  return noise;
}

CameraSpec::Role read_role(const Node& node) {
  const std::string role = node.one_of(std::array{"tracking", "detection", "overview"});
  if (role == "tracking") return CameraSpec::Role::Tracking;
  return role == "detection" ? CameraSpec::Role::Detection : CameraSpec::Role::Overview;
}

CameraSpec read_camera(const Node& node) {
  node.expect_keys({"name", "role", "intrinsics", "pose", "look_at", "rate_hz", "min_range_m", "max_range_m", "noise"});
  CameraSpec camera;
  camera.name = node.at("name").name();
  camera.role = read_role(node.at("role"));
  if (const auto intrinsics = node.find("intrinsics")) camera.model.K = read_intrinsics(*intrinsics);
  camera.model.T_world_cam =
      node.exactly_one_of({"pose", "look_at"}) == "pose" ? read_pose(node.at("pose")) : read_look_at(node.at("look_at"));
  node.read("rate_hz", camera.rate_hz, Range::positive());

  // Depth range: 0 < min < max.
  node.read("min_range_m", camera.model.min_range_m, Range::positive());
  node.read("max_range_m", camera.model.max_range_m, Range::above(camera.model.min_range_m, "min_range_m"));
  if (camera.model.max_range_m <= camera.model.min_range_m) {
    node.at("min_range_m")
        .fail("expected a number below max_range_m (" + format_number(camera.model.max_range_m) + "), got " +
              format_number(camera.model.min_range_m));
  }
  if (const auto noise = node.find("noise")) camera.noise = read_noise(*noise);
  return camera;
}

/// {"shape": {...}, "color_rgb": [...]}; absent = the default hand.
HandSpec read_hand(const Node& perturbation) {
  HandSpec hand;
  if (const auto node = perturbation.find("hand")) {
    node->expect_keys({"shape", "color_rgb"});
    if (const auto shape = node->find("shape")) hand.shape = read_shape(*shape);
    node->read_color("color_rgb", hand.color_rgb);
  }
  return hand;
}



Trigger read_trigger(const Node& node, std::size_t index, Timeline& timeline) {
  Trigger trigger;
  if (node.exactly_one_of({"at_s", "when"}) == "at_s") {
    trigger.kind = Trigger::Kind::AtTime;
    trigger.at_s = node.at("at_s").number(
        Range::interval(0.0, false, timeline.scene.duration_s, true, "within duration_s"));
  } else {
    // The condition's kind is the key it has; each kind allows only its own keys.
    const Node when = node.at("when");
    when.expect_object();
    const std::string kind = when.exactly_one_of({"tcp_within_m", "phase", "after"});
    if (kind == "tcp_within_m") {
      when.expect_keys({"tcp_within_m", "robot", "object"});
      trigger.kind = Trigger::Kind::TcpWithin;
      trigger.distance_m = when.at("tcp_within_m").number(Range::positive());
      trigger.robot = reference(when.at("robot"), timeline.robot_names, "a robot");
      trigger.object = reference(when.at("object"), timeline.object_names, "an object");
    } else if (kind == "phase") {
      // Physics knows no controller: the episode raises the trigger when the phase is entered.
      when.expect_keys({"phase", "robot"});
      trigger.kind = Trigger::Kind::Signal;
      PhaseTrigger waits{index, std::nullopt, *grasp::parse_phase(when.at("phase").one_of(phase_names()))};
      if (const auto robot = when.find("robot")) {
        waits.robot = timeline.scene.find_robot(reference(*robot, timeline.robot_names, "a robot"));
      }
      timeline.phase_triggers.push_back(waits);
    } else {
      when.expect_keys({"after"});
      trigger.kind = Trigger::Kind::After;
      const Node after = when.at("after");
      trigger.after = after.name();
      timeline.after_pointers.emplace_back(index, after.pointer());
    }
  }
  node.read("delay_s", trigger.delay_s, Range::non_negative());
  return trigger;
}

PushObject read_push(const Node& node, const Timeline& timeline) {
  PushObject push;
  push.object = reference(node.at("object"), timeline.object_names, "an object");
  if (const auto direction = node.find("direction")) push.direction = read_direction(*direction);
  node.read("distance_m", push.distance_m, Range::positive());
  node.read("speed_mps", push.speed_mps, Range::positive());
  node.read("height_m", push.height_m);
  node.read("clearance_m", push.clearance_m, Range::non_negative());
  push.hand = read_hand(node);
  return push;
}

MoveObject read_move(const Node& node, const Timeline& timeline) {
  MoveObject move;
  move.object = reference(node.at("object"), timeline.object_names, "an object");
  const ObjectSpec& moved = timeline.scene.objects[*timeline.scene.find_object(move.object)];
  move.T_world_goal = read_object_pose(node.at("goal"), moved.shape, timeline.scene.table);
  node.read("duration_s", move.duration_s, Range::positive());
  node.read("max_force_n", move.max_force_n, Range::positive());
  move.hand = read_hand(node);
  return move;
}

/// The person's pull of displace_arm and drag: a spring-damper clipped at a force.
void read_spring(const Node& node, double& stiffness_n_per_m, double& damping_n_s_per_m, double& max_force_n) {
  node.read("stiffness_n_per_m", stiffness_n_per_m, Range::positive());
  node.read("damping_n_s_per_m", damping_n_s_per_m, Range::non_negative());
  node.read("max_force_n", max_force_n, Range::positive());
}

/// The link `node` names must be a link of that robot's URDF.
std::string read_link(const Node& node, const std::string& robot_name, const Timeline& timeline) {
  const std::string link = node.name();
  const std::size_t index = *timeline.scene.find_robot(robot_name);
  const std::vector<std::string>& links = timeline.robot_links[index];
  if (std::find(links.begin(), links.end(), link) == links.end()) {
    node.fail("expected a link of robot " + quote_json(robot_name) + " (one of " + join_quoted(links) + "), got " +
              quote_json(link));
  }
  return link;
}

DisplaceArm read_displace(const Node& node, const Timeline& timeline) {
  DisplaceArm displace;
  displace.robot = reference(node.at("robot"), timeline.robot_names, "a robot");

  displace.link = read_link(node.at("link"), displace.robot, timeline);

  node.read("offset_m", displace.offset_m);
  node.read("displacement_m", displace.displacement_m);
  node.read("move_s", displace.move_s, Range::positive());
  node.read("hold_s", displace.hold_s, Range::non_negative());
  read_spring(node, displace.stiffness_n_per_m, displace.damping_n_s_per_m, displace.max_force_n);
  displace.hand = read_hand(node);
  return displace;
}

Occluder read_occluder(const Node& node) {
  Occluder occluder;
  if (const auto shape = node.find("shape")) occluder.shape = read_shape(*shape);
  node.read_color("color_rgb", occluder.color_rgb);
  const Node waypoints = node.at("waypoints_m");
  for (const Node& waypoint : waypoints.elements()) occluder.waypoints_m.push_back(waypoint.vector<3>());
  if (occluder.waypoints_m.size() < 2) {
    waypoints.fail("expected at least 2 waypoints, got " + std::to_string(occluder.waypoints_m.size()));
  }
  node.read("segment_s", occluder.segment_s, Range::positive());
  node.read("hold_s", occluder.hold_s, Range::non_negative());
  node.read("collides", occluder.collides);
  return occluder;
}

DragBody read_drag(const Node& node, const Timeline& timeline) {
  // Either an object, or a robot and one of its links; the spring's defaults depend on which.
  DragBody drag;
  if (node.exactly_one_of({"object", "robot"}) == "object") {
    drag.object = reference(node.at("object"), timeline.object_names, "an object");
  } else {
    drag = DragBody::for_link();
    drag.robot = reference(node.at("robot"), timeline.robot_names, "a robot");
    drag.link = read_link(node.at("link"), drag.robot, timeline);
  }
  if (!drag.object.empty() && node.find("link")) node.at("link").fail("expected no link when dragging an object");
  node.read("grab_m", drag.grab_m);

  // The target's path: {t_s, position_m} entries from t = 0, in time order.
  const Node path = node.at("path");
  for (const Node& entry : path.elements()) {
    entry.expect_keys({"t_s", "position_m"});
    DragBody::Target target;
    target.t_s = entry.at("t_s").number(Range::non_negative());
    target.position_m = entry.at("position_m").vector<3>();
    if (!drag.path.empty() && target.t_s < drag.path.back().t_s) {
      entry.at("t_s").fail("expected a time at or after the previous entry's (" + format_number(drag.path.back().t_s) +
                           "), got " + format_number(target.t_s));
    }
    drag.path.push_back(target);
  }
  if (drag.path.empty()) path.fail("expected at least one target, got none");
  node.read("duration_s", drag.duration_s, Range::positive());
  read_spring(node, drag.stiffness_n_per_m, drag.damping_n_s_per_m, drag.max_force_n);
  drag.hand = read_hand(node);
  return drag;
}

PerturbationSpec read_perturbation(const Node& node, std::size_t index, Timeline& timeline) {
  // The type decides which keys are allowed besides the common ones.
  node.expect_object();
  const std::string type = node.at("type").one_of(kPerturbationTypes);
  std::vector<std::string_view> keys = {"type", "name", "at_s", "when", "delay_s"};
  const std::map<std::string_view, std::vector<std::string_view>> specific = {
      {"push_object", {"object", "direction", "distance_m", "speed_mps", "height_m", "clearance_m", "hand"}},
      {"move_object", {"object", "goal", "duration_s", "max_force_n", "hand"}},
      {"displace_arm",
       {"robot", "link", "offset_m", "displacement_m", "move_s", "hold_s", "stiffness_n_per_m", "damping_n_s_per_m",
        "max_force_n", "hand"}},
      {"occluder", {"shape", "color_rgb", "waypoints_m", "segment_s", "hold_s", "collides"}},
      {"drag",
       {"object", "robot", "link", "grab_m", "path", "duration_s", "stiffness_n_per_m", "damping_n_s_per_m",
        "max_force_n", "hand"}}};
  const auto& own = specific.at(type);
  keys.insert(keys.end(), own.begin(), own.end());
  node.expect_keys(keys);

  // Name, trigger, then the action itself.
  PerturbationSpec perturbation;
  perturbation.name = type + std::to_string(index);
  if (const auto name = node.find("name")) perturbation.name = name->name();
  perturbation.trigger = read_trigger(node, index, timeline);
  if (type == "push_object") {
    perturbation.action = read_push(node, timeline);
  } else if (type == "move_object") {
    perturbation.action = read_move(node, timeline);
  } else if (type == "displace_arm") {
    perturbation.action = read_displace(node, timeline);
  } else if (type == "drag") {
    perturbation.action = read_drag(node, timeline);
  } else {
    perturbation.action = read_occluder(node);
  }
  return perturbation;
}

/// "after" triggers must name another perturbation and must not wait on each other in a cycle.
void resolve_after(const Context& context, const std::vector<PerturbationSpec>& perturbations,
                   const Timeline& timeline) {
  std::map<std::string, std::size_t> index_of;
  for (std::size_t i = 0; i < perturbations.size(); ++i) index_of[perturbations[i].name] = i;
  for (const auto& [i, pointer] : timeline.after_pointers) {
    const std::string& after = perturbations[i].trigger.after;
    if (!index_of.contains(after) || index_of.at(after) == i) {
      std::vector<std::string> others;
      for (const auto& other : perturbations) {
        if (other.name != perturbations[i].name) others.push_back(other.name);
      }
      context.fail(pointer, "expected the name of another perturbation (" +
                                (others.empty() ? std::string("the scene has none") : "one of " + join_quoted(others)) +
                                "), got " + quote_json(after));
    }
  }
  for (const auto& [i, pointer] : timeline.after_pointers) {
    std::vector<std::string> chain = {perturbations[i].name};
    std::set<std::size_t> seen = {i};
    std::size_t current = i;
    while (perturbations[current].trigger.kind == Trigger::Kind::After) {
      current = index_of.at(perturbations[current].trigger.after);
      chain.push_back(perturbations[current].name);
      if (current == i) {
        std::string cycle;
        for (const auto& name : chain) cycle += (cycle.empty() ? "" : " -> ") + name;
        context.fail(pointer, "expected a chain of \"after\" triggers that starts somewhere, got the cycle " + cycle);
      }
      if (!seen.insert(current).second) break;
    }
  }
}

}  // namespace thorgrasp::app::scene_io

namespace thorgrasp::app {

grasp::UrdfOptions urdf_options(const physics::RobotSpec& robot) {
  grasp::UrdfOptions options;
  options.tcp_link = robot.tcp_link;
  options.T_link_tcp = robot.T_link_tcp;
  options.package_paths = robot.package_paths;
  return options;
}

Eigen::Matrix3d rotation_from_rpy_deg(const Eigen::Vector3d& rpy_deg) {
  const Eigen::Vector3d rpy_rad = rpy_deg * std::numbers::pi / 180.0;
  return (Eigen::AngleAxisd(rpy_rad.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(rpy_rad.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy_rad.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

Eigen::Vector3d rpy_deg_from_rotation(const Eigen::Matrix3d& R) {
  // R = Rz(y) Ry(p) Rx(r): pitch from R(2, 0), then roll and yaw (roll = 0 at the poles).
  const double pitch = std::asin(std::clamp(-R(2, 0), -1.0, 1.0));
  double roll = 0.0, yaw = 0.0;
  if (std::abs(R(2, 0)) < 1.0 - 1e-12) {
    roll = std::atan2(R(2, 1), R(2, 2));
    yaw = std::atan2(R(1, 0), R(0, 0));
  } else {
    yaw = std::atan2(-R(0, 1), R(1, 1));
  }
  return Eigen::Vector3d(roll, pitch, yaw) * 180.0 / std::numbers::pi;
}

}  // namespace thorgrasp::app
