#include "grasp/robot_model.hpp"

#include "grasp/convex_hull.hpp"

#include <urdf_parser/urdf_parser.h>

#include <deque>
#include <fstream>
#include <sstream>

namespace thorgrasp::grasp {
namespace {

Eigen::Isometry3d to_isometry(const urdf::Pose& pose) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = Eigen::Vector3d(pose.position.x, pose.position.y, pose.position.z);
  T.linear() = Eigen::Quaterniond(pose.rotation.w, pose.rotation.x, pose.rotation.y, pose.rotation.z)
                   .normalized()
                   .toRotationMatrix();
  return T;
}

Geometry to_geometry(const urdf::GeometrySharedPtr& g, const urdf::Pose& origin, const std::filesystem::path& urdf_file,
                     const std::string& link_name, const UrdfOptions& options, bool collision) {
  Geometry out;
  out.T_link_geometry = to_isometry(origin);
  if (!g) throw RobotModelError(urdf_file.string() + ": link '" + link_name + "' has a shape without geometry");
  switch (g->type) {
    case urdf::Geometry::BOX: {
      const auto& box = static_cast<const urdf::Box&>(*g);
      out.kind = Geometry::Kind::Box;
      out.size_m = {box.dim.x, box.dim.y, box.dim.z};
      break;
    }
    case urdf::Geometry::CYLINDER: {
      const auto& cyl = static_cast<const urdf::Cylinder&>(*g);
      out.kind = Geometry::Kind::Cylinder;
      out.radius_m = cyl.radius;
      out.length_m = cyl.length;
      break;
    }
    case urdf::Geometry::SPHERE:
      out.kind = Geometry::Kind::Sphere;
      out.radius_m = static_cast<const urdf::Sphere&>(*g).radius;
      break;
    case urdf::Geometry::MESH: {
      const auto& mesh = static_cast<const urdf::Mesh&>(*g);
      out.kind = Geometry::Kind::Mesh;
      try {
        out.mesh_file = resolve_mesh_uri(mesh.filename, urdf_file, options.package_paths);
      } catch (const std::runtime_error& e) {
        throw RobotModelError(e.what());
      }
      out.mesh_scale = {mesh.scale.x, mesh.scale.y, mesh.scale.z};
      if (!out.mesh_scale.allFinite() || out.mesh_scale.minCoeff() <= 0.0) {
        throw RobotModelError(urdf_file.string() + ": link '" + link_name + "': mesh '" + mesh.filename +
                              "' needs a positive scale");
      }
      if (collision) {
        try {
          out.hulls = mesh_hulls(out.mesh_file, out.mesh_scale, options.hull_max_vertices);
        } catch (const std::runtime_error& e) {
          throw RobotModelError(urdf_file.string() + ": link '" + link_name + "': " + e.what());
        }
      }
      break;
    }
  }
  return out;
}

}  // namespace

std::filesystem::path resolve_mesh_uri(const std::string& name, const std::filesystem::path& urdf_file,
                                       const std::vector<std::filesystem::path>& package_paths) {
  namespace fs = std::filesystem;
  const fs::path urdf_dir = fs::absolute(urdf_file).parent_path();
  fs::path resolved;
  std::string looked;
  if (name.rfind("package://", 0) == 0) {
    const std::string rest = name.substr(10);
    const auto slash = rest.find('/');
    const std::string package = rest.substr(0, slash);
    const fs::path inside = slash == std::string::npos ? fs::path() : fs::path(rest.substr(slash + 1));
    const auto look = [&](const fs::path& dir) {
      if (!resolved.empty()) return;
      if (dir.filename() == package && fs::exists(dir / inside)) resolved = dir / inside;
      else if (fs::exists(dir / package / inside)) resolved = dir / package / inside;
    };
    for (const fs::path& dir : package_paths) look(fs::absolute(dir));
    for (fs::path dir = urdf_dir; resolved.empty(); dir = dir.parent_path()) {
      look(dir);
      if (dir == dir.root_path()) break;
    }
    looked = " (package '" + package + "' looked for in " +
             (package_paths.empty() ? std::string() : std::to_string(package_paths.size()) + " package path(s) and ") +
             "the URDF's folder and its ancestors)";
  } else {
    const fs::path plain = name.rfind("file://", 0) == 0 ? fs::path(name.substr(7)) : fs::path(name);
    resolved = plain.is_absolute() ? plain : urdf_dir / plain;
    looked = " (looked for " + resolved.string() + ")";
  }
  if (resolved.empty() || !fs::is_regular_file(resolved)) {
    throw std::runtime_error(urdf_file.string() + ": mesh '" + name + "' not found" + looked);
  }
  return fs::weakly_canonical(resolved);
}

RobotModel load_urdf(const std::filesystem::path& file, const UrdfOptions& options) {
  // Parse the XML.
  std::ifstream in(file);
  if (!in) throw RobotModelError(file.string() + ": cannot open the URDF");
  std::stringstream xml;
  xml << in.rdbuf();
  const urdf::ModelInterfaceSharedPtr urdf_model = urdf::parseURDF(xml.str());
  if (!urdf_model || !urdf_model->getRoot()) {
    throw RobotModelError(file.string() + ": not a valid URDF (urdfdom could not parse it)");
  }
  RobotModel model;
  model.name = urdf_model->getName();
  model.urdf_file = file;

  // Walk the tree breadth-first so that parents precede children.
  std::deque<std::pair<urdf::LinkConstSharedPtr, int>> queue{{urdf_model->getRoot(), -1}};
  std::vector<std::string> mimic_names;
  while (!queue.empty()) {
    const auto [ulink, parent_joint] = queue.front();
    queue.pop_front();
    const int link_index = static_cast<int>(model.links.size());
    Link link;
    link.name = ulink->name;
    link.parent_joint = parent_joint;
    if (ulink->inertial) {
      const auto& I = *ulink->inertial;
      link.mass_kg = I.mass;
      const Eigen::Isometry3d T_link_inertial = to_isometry(I.origin);
      link.com_m = T_link_inertial.translation();
      Eigen::Matrix3d inertia;
      inertia << I.ixx, I.ixy, I.ixz, I.ixy, I.iyy, I.iyz, I.ixz, I.iyz, I.izz;
      link.inertia_kgm2 = T_link_inertial.linear() * inertia * T_link_inertial.linear().transpose();
    }
    for (const auto& c : ulink->collision_array) {
      link.collisions.push_back(to_geometry(c->geometry, c->origin, file, link.name, options, true));
    }
    for (const auto& v : ulink->visual_array) {
      Geometry g = to_geometry(v->geometry, v->origin, file, link.name, options, false);
      if (v->material) {
        const auto& c = v->material->color;
        g.color_rgba = {c.r, c.g, c.b, c.a};
      }
      link.visuals.push_back(std::move(g));
    }
    model.links.push_back(std::move(link));
    if (parent_joint >= 0) model.joints[parent_joint].child_link = link_index;

    for (const auto& ujoint : ulink->child_joints) {
      Joint joint;
      joint.name = ujoint->name;
      joint.parent_link = link_index;
      joint.T_parent_joint = to_isometry(ujoint->parent_to_joint_origin_transform);
      switch (ujoint->type) {
        case urdf::Joint::REVOLUTE:
        case urdf::Joint::CONTINUOUS: joint.type = Joint::Type::Revolute; break;
        case urdf::Joint::PRISMATIC: joint.type = Joint::Type::Prismatic; break;
        case urdf::Joint::FIXED: joint.type = Joint::Type::Fixed; break;
        default:
          throw RobotModelError(file.string() + ": joint '" + joint.name +
                                "' has an unsupported type (expected revolute, continuous, prismatic or fixed)");
      }
      if (joint.movable()) {
        joint.axis = Eigen::Vector3d(ujoint->axis.x, ujoint->axis.y, ujoint->axis.z);
        if (joint.axis.norm() < 1e-9) throw RobotModelError(file.string() + ": joint '" + joint.name + "' has a zero axis");
        joint.axis.normalize();
        if (ujoint->type == urdf::Joint::CONTINUOUS) {
          joint.lower = -1e9;
          joint.upper = 1e9;
        } else if (ujoint->limits) {
          joint.lower = ujoint->limits->lower;
          joint.upper = ujoint->limits->upper;
        }
        if (ujoint->limits) {
          joint.max_velocity = ujoint->limits->velocity;
          joint.max_effort = ujoint->limits->effort;
        }
        if (joint.max_velocity <= 0.0 || joint.max_effort <= 0.0) {
          throw RobotModelError(file.string() + ": joint '" + joint.name +
                                "' needs <limit> with positive effort and velocity");
        }
      }
      if (ujoint->mimic) {
        joint.mimic_multiplier = ujoint->mimic->multiplier;
        joint.mimic_offset = ujoint->mimic->offset;
      }
      mimic_names.push_back(ujoint->mimic ? ujoint->mimic->joint_name : "");
      const int joint_index = static_cast<int>(model.joints.size());
      model.joints.push_back(std::move(joint));
      queue.emplace_back(urdf_model->getLink(ujoint->child_link_name), joint_index);
    }
  }

  // Resolve mimic references, then classify the movable joints.
  for (std::size_t j = 0; j < model.joints.size(); ++j) {
    if (mimic_names[j].empty()) continue;
    model.joints[j].mimic_of = model.joint_index(mimic_names[j]);
    if (model.joints[j].mimic_of < 0) {
      throw RobotModelError(file.string() + ": joint '" + model.joints[j].name + "' mimics unknown joint '" +
                            mimic_names[j] + "'");
    }
  }
  for (std::size_t j = 0; j < model.joints.size(); ++j) {
    const Joint& joint = model.joints[j];
    if (joint.type == Joint::Type::Revolute && joint.mimic_of < 0) model.arm_joints.push_back(static_cast<int>(j));
  }
  for (int pass = 0; pass < 2; ++pass) {  // independent fingers first, then mimics
    for (std::size_t j = 0; j < model.joints.size(); ++j) {
      const Joint& joint = model.joints[j];
      if (joint.type == Joint::Type::Prismatic && (joint.mimic_of < 0) == (pass == 0)) {
        model.finger_joints.push_back(static_cast<int>(j));
      }
    }
  }
  if (model.arm_joints.empty()) throw RobotModelError(file.string() + ": the robot has no revolute joints");

  // The gripper's opening from its finger joints' limits.
  for (int j : model.finger_joints) {
    const Joint& joint = model.joints[static_cast<std::size_t>(j)];
    model.max_opening_m += joint.mimic_of < 0 ? joint.upper
                                              : joint.mimic_multiplier * model.joints[static_cast<std::size_t>(joint.mimic_of)].upper +
                                                    joint.mimic_offset;
  }

  // The TCP: the named link, else one of the usual names; with an offset, a frame fixed to it.
  std::string tcp_name = options.tcp_link;
  if (tcp_name.empty()) {
    for (const char* usual : {"panda_hand_tcp", "panda_grasptarget"}) {
      if (model.link_index(usual) >= 0) {
        tcp_name = usual;
        break;
      }
    }
    if (tcp_name.empty()) {
      throw RobotModelError(file.string() + ": no link named panda_hand_tcp or panda_grasptarget: name the TCP link (tcp_link)");
    }
  }
  model.tcp_link = model.link_index(tcp_name);
  if (model.tcp_link < 0) throw RobotModelError(file.string() + ": no link named '" + tcp_name + "' for the TCP (tcp_link)");
  if (options.T_link_tcp.matrix() != Eigen::Matrix4d::Identity()) {
    Joint offset;
    offset.name = tcp_name + "_offset_joint";
    offset.type = Joint::Type::Fixed;
    offset.parent_link = model.tcp_link;
    offset.child_link = static_cast<int>(model.links.size());
    offset.T_parent_joint = options.T_link_tcp;
    Link frame;
    frame.name = tcp_name + "_offset";
    frame.parent_joint = static_cast<int>(model.joints.size());
    model.joints.push_back(offset);
    model.links.push_back(frame);
    model.tcp_link = offset.child_link;
  }
  return model;
}

int RobotModel::link_index(const std::string& link_name) const {
  for (std::size_t i = 0; i < links.size(); ++i) {
    if (links[i].name == link_name) return static_cast<int>(i);
  }
  return -1;
}

int RobotModel::joint_index(const std::string& joint_name) const {
  for (std::size_t i = 0; i < joints.size(); ++i) {
    if (joints[i].name == joint_name) return static_cast<int>(i);
  }
  return -1;
}

namespace {
template <class F>
Eigen::VectorXd arm_property(const RobotModel& m, F f) {
  Eigen::VectorXd v(m.dof());
  for (int i = 0; i < m.dof(); ++i) v[i] = f(m.joints[m.arm_joints[i]]);
  return v;
}
}  // namespace

Eigen::VectorXd RobotModel::lower_limits() const { return arm_property(*this, [](const Joint& j) { return j.lower; }); }
Eigen::VectorXd RobotModel::upper_limits() const { return arm_property(*this, [](const Joint& j) { return j.upper; }); }
Eigen::VectorXd RobotModel::velocity_limits() const {
  return arm_property(*this, [](const Joint& j) { return j.max_velocity; });
}
Eigen::VectorXd RobotModel::effort_limits() const { return arm_property(*this, [](const Joint& j) { return j.max_effort; }); }

Eigen::VectorXd joint_positions(const RobotModel& model, const Eigen::VectorXd& q_arm, double finger_m) {
  if (q_arm.size() != model.dof()) {
    throw std::invalid_argument("joint_positions: q has " + std::to_string(q_arm.size()) + " entries, the arm has " +
                                std::to_string(model.dof()) + " joints");
  }
  Eigen::VectorXd q = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(model.joints.size()));
  for (int i = 0; i < model.dof(); ++i) q[model.arm_joints[i]] = q_arm[i];
  for (int j : model.finger_joints) {
    if (model.joints[j].mimic_of < 0) q[j] = finger_m;
  }
  for (std::size_t j = 0; j < model.joints.size(); ++j) {
    const Joint& joint = model.joints[j];
    if (joint.mimic_of >= 0) q[j] = joint.mimic_multiplier * q[joint.mimic_of] + joint.mimic_offset;
  }
  return q;
}

std::vector<Eigen::Isometry3d> forward_kinematics(const RobotModel& model, const Eigen::VectorXd& q_arm,
                                                  double finger_m) {
  const Eigen::VectorXd q = joint_positions(model, q_arm, finger_m);
  std::vector<Eigen::Isometry3d> T_base_link(model.links.size(), Eigen::Isometry3d::Identity());
  for (std::size_t l = 1; l < model.links.size(); ++l) {
    const Joint& joint = model.joints[model.links[l].parent_joint];
    Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
    if (joint.type == Joint::Type::Revolute) {
      motion.linear() = Eigen::AngleAxisd(q[model.links[l].parent_joint], joint.axis).toRotationMatrix();
    } else if (joint.type == Joint::Type::Prismatic) {
      motion.translation() = q[model.links[l].parent_joint] * joint.axis;
    }
    T_base_link[l] = T_base_link[joint.parent_link] * joint.T_parent_joint * motion;
  }
  return T_base_link;
}

Eigen::VectorXd gravity_torques(const RobotModel& model, const Eigen::VectorXd& q_arm,
                                const Eigen::Vector3d& gravity_base_mps2, double finger_m) {
  const std::vector<Eigen::Isometry3d> T = forward_kinematics(model, q_arm, finger_m);
  Eigen::VectorXd tau = Eigen::VectorXd::Zero(model.dof());
  // Each link's weight acts at its COM; every arm joint on its path to the root must hold it.
  for (std::size_t l = 1; l < model.links.size(); ++l) {
    const Link& link = model.links[l];
    if (link.mass_kg <= 0.0) continue;
    const Eigen::Vector3d com = T[l] * link.com_m;
    const Eigen::Vector3d weight = link.mass_kg * gravity_base_mps2;
    for (int j = link.parent_joint; j >= 0; j = model.links[model.joints[j].parent_link].parent_joint) {
      const Joint& joint = model.joints[j];
      if (joint.type != Joint::Type::Revolute || joint.mimic_of >= 0) continue;
      const Eigen::Isometry3d T_joint = T[joint.parent_link] * joint.T_parent_joint;
      const Eigen::Vector3d axis = T_joint.linear() * joint.axis;
      const double gravity_torque = axis.dot((com - T_joint.translation()).cross(weight));
      for (int i = 0; i < model.dof(); ++i) {
        if (model.arm_joints[i] == j) tau[i] -= gravity_torque;
      }
    }
  }
  return tau;
}

}  // namespace thorgrasp::grasp
