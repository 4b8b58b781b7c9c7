#include "physics/robot_description.hpp"

#include <console_bridge/console.h>

#include <urdf_parser/urdf_parser.h>

#include <deque>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace thorgrasp::physics {

namespace {

namespace fs = std::filesystem;

// urdfdom reports problems through console_bridge, which prints them on stderr: while one lives,
// they are collected instead (warnings and errors), for the one message the loader gives.
class UrdfdomMessages : public console_bridge::OutputHandler {
 public:
  UrdfdomMessages() { console_bridge::useOutputHandler(this); }
  ~UrdfdomMessages() override { console_bridge::restorePreviousOutputHandler(); }
  UrdfdomMessages(const UrdfdomMessages&) = delete;
  UrdfdomMessages& operator=(const UrdfdomMessages&) = delete;
  void log(const std::string& text, console_bridge::LogLevel level, const char*, int) override {
    if (level < console_bridge::CONSOLE_BRIDGE_LOG_WARN) return;
    std::string line = text;
    while (!line.empty() && (line.back() == '\n' || line.back() == ' ')) line.pop_back();
    text_ += (text_.empty() ? "" : "; ") + line;
  }
  const std::string& text() const { return text_; }

 private:
  std::string text_;
};

Eigen::Isometry3d pose_of(const urdf::Pose& pose) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  T.linear() = Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z)
                   .normalized()
                   .toRotationMatrix();
  return T;
}

// Where a URDF mesh name points on disk: package://NAME/rest is looked for in each package path
// (a folder that is NAME or holds it), then from the URDF's folder up to the root; file:// and
// plain names are paths.
fs::path mesh_path(const std::string& name, const fs::path& urdf_file, const std::vector<fs::path>& package_paths) {
  const fs::path urdf_dir = fs::absolute(urdf_file).parent_path();
  fs::path found;
  if (name.starts_with("package://")) {
    const std::string rest = name.substr(10);
    const std::size_t slash = rest.find('/');
    const std::string package = rest.substr(0, slash);
    const fs::path inside = slash == std::string::npos ? fs::path() : fs::path(rest.substr(slash + 1));
    const auto look = [&](const fs::path& dir) {
      if (!found.empty()) return;
      if (dir.filename() == package && fs::exists(dir / inside)) found = dir / inside;
      else if (fs::exists(dir / package / inside)) found = dir / package / inside;
    };
    for (const fs::path& dir : package_paths) look(fs::absolute(dir));
    for (fs::path dir = urdf_dir; found.empty(); dir = dir.parent_path()) {
      look(dir);
      if (dir == dir.root_path()) break;
    }
  } else {
    const fs::path plain = name.starts_with("file://") ? fs::path(name.substr(7)) : fs::path(name);
    found = plain.is_absolute() ? plain : urdf_dir / plain;
  }
  if (found.empty() || !fs::is_regular_file(found)) {
    throw std::runtime_error(urdf_file.string() + ": mesh '" + name + "' not found" +
                             (found.empty() ? " (looked for its package in the package paths and the URDF's folder and ancestors)"
                                            : " (looked for " + found.string() + ")"));
  }
  return fs::weakly_canonical(found);
}

LinkShape link_shape(const urdf::GeometrySharedPtr& geometry, const urdf::Pose& origin, const fs::path& urdf_file,
                     const std::string& link, const std::vector<fs::path>& package_paths) {
  if (!geometry) throw std::runtime_error(urdf_file.string() + ": link '" + link + "' has a shape without geometry");
  LinkShape out;
  out.T_link_shape = pose_of(origin);
  switch (geometry->type) {
    case urdf::Geometry::BOX: {
      const urdf::Vector3& dim = static_cast<const urdf::Box&>(*geometry).dim;
      out.shape = ShapeSpec::box({dim.x, dim.y, dim.z});
      break;
    }
    case urdf::Geometry::CYLINDER: {
      const auto& cylinder = static_cast<const urdf::Cylinder&>(*geometry);
      out.shape.kind = ShapeSpec::Kind::Cylinder;
      out.shape.radius_m = cylinder.radius;
      out.shape.height_m = cylinder.length;
      break;
    }
    case urdf::Geometry::SPHERE: out.shape = ShapeSpec::sphere(static_cast<const urdf::Sphere&>(*geometry).radius); break;
    case urdf::Geometry::MESH: {
      const auto& mesh = static_cast<const urdf::Mesh&>(*geometry);
      out.shape.kind = ShapeSpec::Kind::Mesh;
      out.shape.mesh_file = mesh_path(mesh.filename, urdf_file, package_paths);
      out.scale = {mesh.scale.x, mesh.scale.y, mesh.scale.z};
      break;
    }
  }
  return out;
}

// The joint of a link from its URDF joint: type, frame, axis, limits.
void read_joint(const urdf::Joint& joint, const fs::path& urdf_file, RobotLink& link) {
  const auto fail = [&](const std::string& what) {
    throw std::runtime_error(urdf_file.string() + ": joint '" + joint.name + "' " + what);
  };
  link.joint_name = joint.name;
  link.T_parent_joint = pose_of(joint.parent_to_joint_origin_transform);
  switch (joint.type) {
    case urdf::Joint::FIXED: link.joint = RobotLink::Joint::Fixed; return;
    case urdf::Joint::REVOLUTE:
    case urdf::Joint::CONTINUOUS: link.joint = RobotLink::Joint::Revolute; break;
    case urdf::Joint::PRISMATIC: link.joint = RobotLink::Joint::Prismatic; break;
    default: fail("has an unsupported type (expected revolute, continuous, prismatic or fixed)");
  }
  link.axis = Eigen::Vector3d(joint.axis.x, joint.axis.y, joint.axis.z);
  if (link.axis.norm() < 1e-9) fail("has a zero axis");
  link.axis.normalize();
  if (!joint.limits || joint.limits->velocity <= 0.0 || joint.limits->effort <= 0.0) {
    fail("needs <limit> with positive effort and velocity");
  }
  const bool continuous = joint.type == urdf::Joint::CONTINUOUS;
  link.lower = continuous ? -1e9 : joint.limits->lower;
  link.upper = continuous ? 1e9 : joint.limits->upper;
  link.max_velocity = joint.limits->velocity;
  link.max_effort = joint.limits->effort;
  if (joint.mimic) link.mimic_multiplier = joint.mimic->multiplier;
}

}  // namespace

int RobotDescription::link_index(const std::string& link_name) const {
  for (std::size_t i = 0; i < links.size(); ++i) {
    if (links[i].name == link_name) return static_cast<int>(i);
  }
  return -1;
}

RobotDescription read_robot_description(const fs::path& urdf_file, const std::string& tcp_link_name,
                                        const std::vector<fs::path>& package_paths) {
  std::ifstream in(urdf_file);
  if (!in) throw std::runtime_error(urdf_file.string() + ": cannot open the URDF");
  std::stringstream xml;
  xml << in.rdbuf();
  urdf::ModelInterfaceSharedPtr urdf;
  std::string why;
  {
    UrdfdomMessages messages;  // what urdfdom would print on stderr goes into our message
    urdf = urdf::parseURDF(xml.str());
    why = messages.text();
  }
  if (!urdf || !urdf->getRoot()) {
    throw std::runtime_error(urdf_file.string() + ": not a valid URDF (" + (why.empty() ? "urdfdom could not parse it" : why) + ")");
  }

  RobotDescription robot;
  robot.name = urdf->getName();
  robot.urdf_file = urdf_file;

  // Breadth-first from the root: each link with the joint from its parent, its inertia about the
  // COM in its own axes, its shapes.
  std::deque<std::pair<urdf::LinkConstSharedPtr, int>> queue{{urdf->getRoot(), -1}};
  std::vector<std::string> mimicked;   // per link: the joint its joint mimics
  while (!queue.empty()) {
    const auto [source, parent] = queue.front();
    queue.pop_front();
    RobotLink link;
    link.name = source->name;
    link.parent = parent;
    mimicked.emplace_back();
    if (const urdf::JointConstSharedPtr joint = source->parent_joint) {
      read_joint(*joint, urdf_file, link);
      if (joint->mimic) mimicked.back() = joint->mimic->joint_name;
    }
    if (const urdf::InertialSharedPtr inertial = source->inertial) {
      const Eigen::Isometry3d T_link_inertial = pose_of(inertial->origin);
      Eigen::Matrix3d I;
      I << inertial->ixx, inertial->ixy, inertial->ixz, inertial->ixy, inertial->iyy, inertial->iyz, inertial->ixz,
          inertial->iyz, inertial->izz;
      link.mass_kg = inertial->mass;
      link.com_m = T_link_inertial.translation();
      link.inertia_kgm2 = T_link_inertial.linear() * I * T_link_inertial.linear().transpose();
    }
    for (const auto& c : source->collision_array) link.collisions.push_back(link_shape(c->geometry, c->origin, urdf_file, link.name, package_paths));
    for (const auto& v : source->visual_array) {
      link.visuals.push_back(link_shape(v->geometry, v->origin, urdf_file, link.name, package_paths));
      if (v->material) {
        link.visuals.back().color_rgb = {v->material->color.r, v->material->color.g, v->material->color.b};
        link.visuals.back().urdf_color = true;
      }
    }
    const int index = static_cast<int>(robot.links.size());
    robot.links.push_back(std::move(link));
    for (const auto& joint : source->child_joints) queue.emplace_back(urdf->getLink(joint->child_link_name), index);
  }

  // Mimic joints by the link they move; the arm and the fingers.
  for (std::size_t l = 0; l < robot.links.size(); ++l) {
    if (mimicked[l].empty()) continue;
    for (std::size_t m = 0; m < robot.links.size(); ++m) {
      if (robot.links[m].joint_name == mimicked[l] && m != 0) robot.links[l].mimics = static_cast<int>(m);
    }
    if (robot.links[l].mimics < 0) {
      throw std::runtime_error(urdf_file.string() + ": joint '" + robot.links[l].joint_name + "' mimics unknown joint '" +
                               mimicked[l] + "'");
    }
  }
  for (std::size_t l = 1; l < robot.links.size(); ++l) {
    if (robot.links[l].joint == RobotLink::Joint::Revolute && robot.links[l].mimics < 0) robot.arm_links.push_back(static_cast<int>(l));
  }
  for (const bool independent : {true, false}) {
    for (std::size_t l = 1; l < robot.links.size(); ++l) {
      if (robot.links[l].joint == RobotLink::Joint::Prismatic && (robot.links[l].mimics < 0) == independent) {
        robot.finger_links.push_back(static_cast<int>(l));
      }
    }
  }
  if (robot.arm_links.empty()) throw std::runtime_error(urdf_file.string() + ": the robot has no revolute joints");
  std::string tcp = tcp_link_name;
  if (tcp.empty()) tcp = robot.link_index("panda_hand_tcp") >= 0 ? "panda_hand_tcp" : "panda_grasptarget";
  robot.tcp_link = robot.link_index(tcp);
  if (robot.tcp_link < 0) {
    throw std::runtime_error(urdf_file.string() + (tcp_link_name.empty() ? ": no link named panda_hand_tcp or panda_grasptarget: name the TCP link (tcp_link)"
                                                                         : ": no link named '" + tcp + "' for the TCP (tcp_link)"));
  }
  return robot;
}

}  // namespace thorgrasp::physics
