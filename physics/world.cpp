#include "physics/world.hpp"

#include <BulletDynamics/Featherstone/btMultiBodyGearConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "physics/mesh.hpp"
#include "physics/perturbation.hpp"
#include "physics/world_impl.hpp"

namespace thorgrasp::physics {

namespace {
constexpr double kMargin_m = 0.001;       // collision margin of every shape
constexpr double kFingerSpeed_mps = 0.05;  // how fast the gripper target moves (per finger)
// The gripper target leads the fingers by at most this: closed on an object, the force-limited
// motor still squeezes with its full force (the lead asks for more than its speed clamp), and an
// open command moves the fingers at once, as a real gripper does, instead of first winding the
// target back from where it ran on to while the fingers stood on the object.
constexpr double kFingerLead_m = 0.002;
constexpr double kArmMotorGain = 0.1;      // fraction of the position error corrected per step
constexpr double kMinLinkMass_kg = 1e-3;   // massless URDF links (frames) get this
constexpr double kMinInertia_kgm2 = 1e-6;
}  // namespace

btTransform to_bt(const Eigen::Isometry3d& T) {
  const Eigen::Quaterniond q(T.linear());
  return btTransform(btQuaternion(q.x(), q.y(), q.z(), q.w()), to_bt(Eigen::Vector3d(T.translation())));
}

Eigen::Isometry3d to_eigen(const btTransform& T) {
  const btQuaternion q = T.getRotation();
  Eigen::Isometry3d out = Eigen::Isometry3d::Identity();
  out.linear() = Eigen::Quaterniond(q.w(), q.x(), q.y(), q.z()).normalized().toRotationMatrix();
  out.translation() = to_eigen(T.getOrigin());
  return out;
}

TriangleMesh render_mesh(const ShapeSpec& shape) {
  switch (shape.kind) {
    case ShapeSpec::Kind::Box: return make_box(shape.size_m);
    case ShapeSpec::Kind::Cylinder: return make_cylinder(shape.radius_m, shape.height_m);
    case ShapeSpec::Kind::Sphere: return make_sphere(shape.radius_m);
    case ShapeSpec::Kind::Capsule: return make_capsule(shape.radius_m, shape.height_m);
    case ShapeSpec::Kind::Mesh: return load_mesh(shape.mesh_file, shape.mesh_scale);
  }
  throw std::logic_error("render_mesh: unknown shape kind");
}

BuiltShape build_shape(const ShapeSpec& spec) {
  BuiltShape out;
  switch (spec.kind) {
    case ShapeSpec::Kind::Box:
      out.shape = std::make_unique<btBoxShape>(to_bt(Eigen::Vector3d(0.5 * spec.size_m)));
      break;
    case ShapeSpec::Kind::Cylinder:
      out.shape = std::make_unique<btCylinderShapeZ>(btVector3(spec.radius_m, spec.radius_m, 0.5 * spec.height_m));
      break;
    case ShapeSpec::Kind::Sphere: out.shape = std::make_unique<btSphereShape>(spec.radius_m); break;
    case ShapeSpec::Kind::Capsule: out.shape = std::make_unique<btCapsuleShapeZ>(spec.radius_m, spec.height_m); break;
    case ShapeSpec::Kind::Mesh: {
      // Convex hull of the vertices, with the body frame at the solid's centroid.
      const TriangleMesh mesh = load_mesh(spec.mesh_file, spec.mesh_scale);
      double volume = 0.0;
      Eigen::Vector3d moment = Eigen::Vector3d::Zero();
      for (std::size_t t = 0; t + 2 < mesh.indices.size(); t += 3) {
        const Eigen::Vector3d a = mesh.positions[mesh.indices[t]].cast<double>();
        const Eigen::Vector3d b = mesh.positions[mesh.indices[t + 1]].cast<double>();
        const Eigen::Vector3d c = mesh.positions[mesh.indices[t + 2]].cast<double>();
        const double v = a.dot(b.cross(c)) / 6.0;
        volume += v;
        moment += v * (a + b + c) / 4.0;
      }
      const Eigen::Vector3d centroid = std::abs(volume) > 1e-12 ? Eigen::Vector3d(moment / volume)
                                                                : Eigen::Vector3d(bounds(mesh).first + bounds(mesh).second) / 2;
      auto hull = std::make_unique<btConvexHullShape>();
      for (const auto& p : mesh.positions) hull->addPoint(to_bt(Eigen::Vector3d(p.cast<double>() - centroid)), false);
      hull->optimizeConvexHull();  // keep the exact hull's vertices only
      hull->setMargin(kMargin_m);
      hull->recalcLocalAabb();     // the cached bounds include the margin
      out.shape = std::move(hull);
      out.T_body_shape = Eigen::Translation3d(-centroid) * Eigen::Isometry3d::Identity();
      break;
    }
  }
  out.shape->setMargin(kMargin_m);
  return out;
}

Eigen::VectorXd SimRobot::q() const {
  Eigen::VectorXd q(static_cast<Eigen::Index>(arm_links.size()));
  for (std::size_t i = 0; i < arm_links.size(); ++i) q[static_cast<Eigen::Index>(i)] = body->getJointPos(arm_links[i]);
  return q;
}

double SimRobot::finger_position_m() const {
  return finger_links.empty() ? 0.0 : body->getJointPos(finger_links.front());
}

std::vector<Eigen::Isometry3d> SimRobot::link_poses() const {
  // The multibody's links sit at their centres of mass with the URDF link's axes.
  std::vector<Eigen::Isometry3d> T(description.links.size());
  T[0] = to_eigen(body->getBaseWorldTransform()) * Eigen::Translation3d(-description.links[0].com_m);
  for (std::size_t l = 1; l < T.size(); ++l) {
    const int i = bullet_link(static_cast<int>(l));
    Eigen::Isometry3d T_world_com = Eigen::Isometry3d::Identity();
    T_world_com.linear() = to_eigen(body->localFrameToWorld(i, btMatrix3x3::getIdentity()));
    T_world_com.translation() = to_eigen(body->localPosToWorld(i, btVector3(0.0, 0.0, 0.0)));
    T[l] = T_world_com * Eigen::Translation3d(-description.links[l].com_m);
  }
  return T;
}

Eigen::VectorXd SimRobot::gravity_torques(const Eigen::Vector3d& gravity_mps2) const {
  // tau_i = -a_i . sum over the links k moved by joint i of (c_k - p_i) x m_k g, with the joint's
  // world axis a_i and pivot p_i and the links' centres c_k, all from the multibody's state.
  const int n = body->getNumLinks();
  std::vector<Eigen::Vector3d> com_world(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) com_world[static_cast<std::size_t>(k)] = to_eigen(body->localPosToWorld(k, btVector3(0.0, 0.0, 0.0)));
  Eigen::VectorXd tau = Eigen::VectorXd::Zero(static_cast<Eigen::Index>(arm_links.size()));
  for (std::size_t a = 0; a < arm_links.size(); ++a) {
    const int i = arm_links[a];
    const btMultibodyLink& joint = body->getLink(i);
    const Eigen::Vector3d axis = to_eigen(body->localDirToWorld(i, joint.getAxisTop(0)));
    const Eigen::Vector3d pivot = to_eigen(body->localPosToWorld(i, -joint.m_dVector));
    Eigen::Vector3d moment = Eigen::Vector3d::Zero();
    for (int k = 0; k < n; ++k) {
      int up = k;
      while (up != -1 && up != i) up = body->getParent(up);
      if (up == i) moment += (com_world[static_cast<std::size_t>(k)] - pivot).cross(body->getLinkMass(k) * gravity_mps2);
    }
    tau[static_cast<Eigen::Index>(a)] = -axis.dot(moment);
  }
  return tau;
}

namespace {

// The btCollisionShapes of one URDF shape, in its frame: a primitive exactly, a mesh as the convex
// hull of each of its parts (a non-convex link described as convex parts is their compound).
std::vector<std::unique_ptr<btCollisionShape>> urdf_shapes(const LinkShape& link_shape) {
  std::vector<std::unique_ptr<btCollisionShape>> out;
  if (link_shape.shape.kind != ShapeSpec::Kind::Mesh) {
    out.push_back(build_shape(link_shape.shape).shape);
    return out;
  }
  for (const std::vector<Eigen::Vector3d>& part : load_mesh_parts(link_shape.shape.mesh_file, link_shape.scale)) {
    auto hull = std::make_unique<btConvexHullShape>();
    for (const Eigen::Vector3d& p : part) hull->addPoint(to_bt(p), false);
    hull->optimizeConvexHull();  // keep the exact hull's vertices only
    hull->setMargin(kMargin_m);
    hull->recalcLocalAabb();
    out.push_back(std::move(hull));
  }
  return out;
}

void configure_material(btCollisionObject& body, double friction, double spinning, double rolling, double restitution) {
  body.setFriction(friction);
  body.setSpinningFriction(spinning);
  body.setRollingFriction(rolling);
  body.setRestitution(restitution);
}

}  // namespace

World::Impl::Impl(const WorldSpec& scene_in) : scene(scene_in) {
  // Bullet world: multibody dynamics with the sequential-impulse multibody solver.
  collision_config = std::make_unique<btDefaultCollisionConfiguration>();
  dispatcher = std::make_unique<btCollisionDispatcher>(collision_config.get());
  broadphase = std::make_unique<btDbvtBroadphase>();
  solver = std::make_unique<btMultiBodyConstraintSolver>();
  world = std::make_unique<btMultiBodyDynamicsWorld>(dispatcher.get(), broadphase.get(), solver.get(),
                                                     collision_config.get());
  world->setGravity(to_bt(scene.physics.gravity_mps2));
  world->getSolverInfo().m_numIterations = scene.physics.solver_iterations;

  // Floor and table: static bodies.
  auto add_static = [&](std::unique_ptr<btCollisionShape> shape, const Eigen::Isometry3d& T, double friction,
                        const std::string& name) {
    shape->setMargin(kMargin_m);
    btRigidBody::btRigidBodyConstructionInfo info(0.0, nullptr, shape.get());
    info.m_startWorldTransform = to_bt(T);
    auto body = std::make_unique<btRigidBody>(info);
    configure_material(*body, friction, 0.005, 0.0, 0.0);
    world->addRigidBody(body.get());
    names[body.get()] = name;
    static_shapes.push_back(std::move(shape));
    static_bodies.push_back(std::move(body));
  };
  add_static(std::make_unique<btStaticPlaneShape>(btVector3(0, 0, 1), 0.0),
             Eigen::Isometry3d(Eigen::Translation3d(0, 0, scene.table.floor_z_m)), 0.8, "floor");
  const TableSpec& table = scene.table;
  add_static(std::make_unique<btBoxShape>(to_bt(Eigen::Vector3d(0.5 * table.size_m))),
             Eigen::Isometry3d(Eigen::Translation3d(table.center_xy_m.x(), table.center_xy_m.y(),
                                                    table.top_z_m - 0.5 * table.size_m.z())),
             table.friction, "table");

  // Objects: dynamic rigid bodies.
  for (const ObjectSpec& spec : scene.objects) {
    SimObject obj;
    obj.name = spec.name;
    BuiltShape built = build_shape(spec.shape);
    obj.shape = std::move(built.shape);
    obj.T_body_object = built.T_body_shape;
    btVector3 inertia(0, 0, 0);
    obj.shape->calculateLocalInertia(spec.mass_kg, inertia);
    obj.motion = std::make_unique<btDefaultMotionState>(to_bt(spec.T_world_object * obj.T_body_object.inverse()));
    btRigidBody::btRigidBodyConstructionInfo info(spec.mass_kg, obj.motion.get(), obj.shape.get(), inertia);
    obj.body = std::make_unique<btRigidBody>(info);
    configure_material(*obj.body, spec.friction, spec.spinning_friction, spec.rolling_friction, spec.restitution);
    obj.body->setActivationState(DISABLE_DEACTIVATION);
    world->addRigidBody(obj.body.get());
    names[obj.body.get()] = spec.name;
    objects.push_back(std::move(obj));
  }

  // Robots: multibodies from their URDFs.
  const double dt = scene.physics.dt_s;
  for (const RobotSpec& spec : scene.robots) {
    SimRobot robot;
    robot.name = spec.name;
    try {
      robot.description = read_robot_description(spec.urdf_file, spec.tcp_link, spec.package_paths);
    } catch (const std::runtime_error& e) {
      throw std::runtime_error(scene.file.string() + ": robot '" + spec.name + "': " + e.what());
    }
    const RobotDescription& m = robot.description;
    if (static_cast<int>(spec.q_home_rad.size()) != m.dof()) {
      throw std::runtime_error(scene.file.string() + ": robot '" + spec.name + "' has " + std::to_string(m.dof()) +
                               " arm joints but q_home_rad has " + std::to_string(spec.q_home_rad.size()));
    }
    robot.T_world_base = spec.T_world_base;

    // Links: Bullet's link frame sits at the URDF link's COM with the URDF link's orientation.
    auto inertia_of = [](const RobotLink& link) {
      return btVector3(std::max(link.inertia_kgm2(0, 0), kMinInertia_kgm2), std::max(link.inertia_kgm2(1, 1), kMinInertia_kgm2),
                       std::max(link.inertia_kgm2(2, 2), kMinInertia_kgm2));
    };
    const int n_links = static_cast<int>(m.links.size()) - 1;
    robot.body = std::make_unique<btMultiBody>(n_links, std::max(m.links[0].mass_kg, kMinLinkMass_kg),
                                               inertia_of(m.links[0]), true, false);
    robot.body->setBaseWorldTransform(to_bt(spec.T_world_base * Eigen::Translation3d(m.links[0].com_m)));
    for (int l = 1; l <= n_links; ++l) {
      const RobotLink& link = m.links[l];
      const RobotLink& parent = m.links[link.parent];
      const Eigen::Quaterniond q_child_parent(link.T_parent_joint.linear().transpose());
      const btQuaternion rot(q_child_parent.x(), q_child_parent.y(), q_child_parent.z(), q_child_parent.w());
      const btVector3 parent_com_to_pivot = to_bt(Eigen::Vector3d(link.T_parent_joint.translation() - parent.com_m));
      const btVector3 pivot_to_com = to_bt(link.com_m);
      const double mass = std::max(link.mass_kg, kMinLinkMass_kg);
      const int parent_index = SimRobot::bullet_link(link.parent);
      switch (link.joint) {
        case RobotLink::Joint::Revolute:
          robot.body->setupRevolute(l - 1, mass, inertia_of(link), parent_index, rot, to_bt(link.axis),
                                    parent_com_to_pivot, pivot_to_com, true);
          break;
        case RobotLink::Joint::Prismatic:
          robot.body->setupPrismatic(l - 1, mass, inertia_of(link), parent_index, rot, to_bt(link.axis),
                                     parent_com_to_pivot, pivot_to_com, true);
          break;
        case RobotLink::Joint::Fixed:
          robot.body->setupFixed(l - 1, mass, inertia_of(link), parent_index, rot, parent_com_to_pivot, pivot_to_com);
          break;
      }
    }
    robot.body->finalizeMultiDof();
    robot.body->setHasSelfCollision(false);
    robot.body->setCanSleep(false);
    robot.body->setLinearDamping(0.0);
    robot.body->setAngularDamping(0.0);
    robot.body->setUseGyroTerm(true);

    // Initial configuration: home.
    for (int l : m.arm_links) robot.arm_links.push_back(SimRobot::bullet_link(l));
    for (int l : m.finger_links) robot.finger_links.push_back(SimRobot::bullet_link(l));
    robot.q_target = Eigen::Map<const Eigen::VectorXd>(spec.q_home_rad.data(), m.dof());
    for (int i = 0; i < m.dof(); ++i) robot.body->setJointPos(robot.arm_links[i], robot.q_target[i]);
    robot.finger_target_m = robot.finger_ramped_m = 0.5 * spec.gripper_width_home_m;
    for (int link : robot.finger_links) robot.body->setJointPos(link, robot.finger_target_m);
    world->addMultiBody(robot.body.get());

    // Colliders: one compound per link, children placed relative to the link's COM.
    for (int l = 0; l <= n_links; ++l) {
      const RobotLink& link = m.links[l];
      if (link.collisions.empty()) continue;
      auto compound = std::make_unique<btCompoundShape>();
      for (const LinkShape& shape : link.collisions) {
        for (std::unique_ptr<btCollisionShape>& part : urdf_shapes(shape)) {
          robot.shapes.push_back(std::move(part));
          compound->addChildShape(to_bt(Eigen::Translation3d(-link.com_m) * shape.T_link_shape), robot.shapes.back().get());
        }
      }
      compound->setMargin(kMargin_m);
      auto collider = std::make_unique<btMultiBodyLinkCollider>(robot.body.get(), SimRobot::bullet_link(l));
      collider->setCollisionShape(compound.get());
      collider->setActivationState(DISABLE_DEACTIVATION);  // a sleeping link would freeze the whole arm
      const bool finger = std::find(m.finger_links.begin(), m.finger_links.end(), l) != m.finger_links.end();
      configure_material(*collider, finger ? 1.0 : 0.5, 0.005, 0.0, 0.0);
      if (finger) collider->setCollisionFlags(collider->getCollisionFlags() | btCollisionObject::CF_HAS_FRICTION_ANCHOR);
      world->addCollisionObject(collider.get(), btBroadphaseProxy::DefaultFilter, btBroadphaseProxy::AllFilter);
      if (l == 0) {
        robot.body->setBaseCollider(collider.get());
      } else {
        robot.body->getLink(l - 1).m_collider = collider.get();
      }
      names[collider.get()] = spec.name + "/" + link.name;
      robot.shapes.push_back(std::move(compound));
      robot.colliders.push_back(std::move(collider));
    }

    // Joint limits and force-limited position motors (above the limit torque the arm yields).
    Eigen::VectorXd effort_limits(m.dof()), dq_max(m.dof());
    robot.q_lower.resize(m.dof());
    robot.q_upper.resize(m.dof());
    for (int i = 0; i < m.dof(); ++i) {
      const RobotLink& joint = m.links[m.arm_links[i]];
      effort_limits[i] = joint.max_effort;
      dq_max[i] = joint.max_velocity;
      robot.q_lower[i] = joint.lower;
      robot.q_upper[i] = joint.upper;
    }
    robot.motor_max_torque_nm = spec.motor_max_torque_nm.empty()
                                    ? effort_limits
                                    : Eigen::VectorXd(Eigen::Map<const Eigen::VectorXd>(spec.motor_max_torque_nm.data(),
                                                                                      static_cast<Eigen::Index>(spec.motor_max_torque_nm.size())));
    if (robot.motor_max_torque_nm.size() != m.dof()) {
      throw std::runtime_error(scene.file.string() + ": robot '" + spec.name + "' needs " + std::to_string(m.dof()) +
                               " motor torque limits");
    }
    for (int i = 0; i < m.dof(); ++i) {
      const RobotLink& joint = m.links[m.arm_links[i]];
      robot.constraints.push_back(
          std::make_unique<btMultiBodyJointLimitConstraint>(robot.body.get(), robot.arm_links[i], joint.lower, joint.upper));
      auto motor = std::make_unique<btMultiBodyJointMotor>(robot.body.get(), robot.arm_links[i], 0.0,
                                                           robot.motor_max_torque_nm[i] * dt);
      motor->setRhsClamp(dq_max[i]);
      robot.arm_motors.push_back(motor.get());
      robot.constraints.push_back(std::move(motor));
    }
    // Gripper: limits on each finger, one force-limited motor, fingers geared together.
    robot.grip_force_n = spec.grip_force_n;
    for (std::size_t f = 0; f < robot.finger_links.size(); ++f) {
      const RobotLink& joint = m.links[m.finger_links[f]];
      robot.constraints.push_back(std::make_unique<btMultiBodyJointLimitConstraint>(
          robot.body.get(), robot.finger_links[f], joint.lower, joint.upper));
    }
    if (!robot.finger_links.empty()) {
      auto motor = std::make_unique<btMultiBodyJointMotor>(robot.body.get(), robot.finger_links[0], 0.0,
                                                           robot.grip_force_n * dt);
      motor->setRhsClamp(2.0 * kFingerSpeed_mps);
      robot.finger_motor = motor.get();
      robot.constraints.push_back(std::move(motor));
      for (std::size_t f = 1; f < robot.finger_links.size(); ++f) {
        const RobotLink& joint = m.links[m.finger_links[f]];
        auto gear = std::make_unique<btMultiBodyGearConstraint>(
            robot.body.get(), robot.finger_links[0], robot.body.get(), robot.finger_links[f], btVector3(0, 0, 0),
            btVector3(0, 0, 0), btMatrix3x3::getIdentity(), btMatrix3x3::getIdentity());
        gear->setGearRatio(-1.0 / joint.mimic_multiplier);
        gear->setErp(1.0);
        gear->setMaxAppliedImpulse(10.0 * robot.grip_force_n * dt);
        robot.constraints.push_back(std::move(gear));
      }
    }
    for (auto& c : robot.constraints) {
      c->finalizeMultiDof();
      world->addMultiBodyConstraint(c.get());
    }

    // Place the colliders where the joints are.
    btAlignedObjectArray<btQuaternion> world_to_local;
    btAlignedObjectArray<btVector3> local_origin;
    robot.body->forwardKinematics(world_to_local, local_origin);
    robot.body->updateCollisionObjectWorldTransforms(world_to_local, local_origin);
    robots.push_back(std::move(robot));
  }

  // Timeline: every perturbation waits for its trigger.
  for (const PerturbationSpec& p : scene.perturbations) {
    events.push_back(EventState{p.name, p.type_name(), EventState::Status::Waiting, -1.0, -1.0, Eigen::Vector3d::Zero()});
  }
  actors.resize(scene.perturbations.size());
  trigger_time_s.assign(scene.perturbations.size(), -1.0);
  raised.assign(scene.perturbations.size(), false);
}

World::Impl::~Impl() {
  for (auto& actor : actors) {
    if (actor) actor->end(*this);
  }
  actors.clear();
  for (auto& robot : robots) {
    for (auto& c : robot.constraints) world->removeMultiBodyConstraint(c.get());
    for (auto& c : robot.colliders) world->removeCollisionObject(c.get());
    world->removeMultiBody(robot.body.get());
  }
  for (auto& obj : objects) world->removeRigidBody(obj.body.get());
  for (auto& body : static_bodies) world->removeRigidBody(body.get());
}

Eigen::Isometry3d World::Impl::object_pose(std::size_t i) const {
  const SimObject& obj = objects.at(i);
  return to_eigen(obj.body->getWorldTransform()) * obj.T_body_object;
}

std::vector<Eigen::Isometry3d> World::Impl::link_poses(std::size_t r) const { return robots.at(r).link_poses(); }

void World::Impl::update_timeline() {
  for (std::size_t i = 0; i < events.size(); ++i) {
    EventState& event = events[i];
    if (event.status != EventState::Status::Waiting) continue;
    const Trigger& trigger = scene.perturbations[i].trigger;

    // Does the trigger's condition hold now? Remember the first time it did.
    if (trigger_time_s[i] < 0.0) {
      bool holds = false;
      switch (trigger.kind) {
        case Trigger::Kind::AtTime: holds = time_s + 1e-9 >= trigger.at_s; break;
        case Trigger::Kind::TcpWithin: {
          const std::size_t r = *scene.find_robot(trigger.robot);
          const Eigen::Vector3d tcp = (link_poses(r)[robots[r].description.tcp_link] * scene.robots[r].T_link_tcp).translation();
          holds = (tcp - object_pose(*scene.find_object(trigger.object)).translation()).norm() < trigger.distance_m;
          break;
        }
        case Trigger::Kind::Signal: holds = raised[i]; break;
        case Trigger::Kind::After:
          for (const EventState& other : events) {
            if (other.name == trigger.after && other.status == EventState::Status::Done) holds = true;
          }
          break;
      }
      if (holds) trigger_time_s[i] = time_s + (trigger.kind == Trigger::Kind::AtTime ? 0.0 : trigger.delay_s);
    }

    // Start it when its time has come.
    if (trigger_time_s[i] >= 0.0 && time_s + 1e-9 >= trigger_time_s[i]) {
      actors[i] = make_actor(scene.perturbations[i], i);
      actors[i]->begin(*this);
      event.status = EventState::Status::Active;
      event.start_s = time_s;
    }
  }
}

World::World(const WorldSpec& scene) : impl_(std::make_unique<Impl>(scene)) {}
World::~World() = default;

void World::step() {
  Impl& w = *impl_;
  const double dt = w.scene.physics.dt_s;

  // Perturbations: start what is due, let the active actors act on this step.
  w.update_timeline();
  for (std::size_t i = 0; i < w.events.size(); ++i) {
    if (w.events[i].status != EventState::Status::Active) continue;
    const bool running = w.actors[i]->update(w, w.time_s - w.events[i].start_s + dt);
    w.events[i].force_n = running ? w.actors[i]->force() : Eigen::Vector3d::Zero();
    if (!running) {
      w.actors[i]->end(w);
      w.actors[i].reset();
      w.events[i].status = EventState::Status::Done;
      w.events[i].end_s = w.time_s;
    }
  }

  // Robots: gravity compensation plus force-limited position motors; the gripper target ramps.
  for (SimRobot& robot : w.robots) {
    const Eigen::VectorXd tau_g = robot.gravity_torques(w.scene.physics.gravity_mps2);
    for (std::size_t i = 0; i < robot.arm_links.size(); ++i) {
      robot.body->addJointTorque(robot.arm_links[i], tau_g[static_cast<Eigen::Index>(i)]);
      robot.arm_motors[i]->setPositionTarget(robot.q_target[static_cast<Eigen::Index>(i)], kArmMotorGain);
      robot.arm_motors[i]->setVelocityTarget(0.0, 1.0);
    }
    if (robot.finger_motor) {
      const double step_m = kFingerSpeed_mps * dt;
      robot.finger_ramped_m += std::clamp(robot.finger_target_m - robot.finger_ramped_m, -step_m, step_m);
      const double finger_m = robot.finger_position_m();
      robot.finger_ramped_m = std::clamp(robot.finger_ramped_m, finger_m - kFingerLead_m, finger_m + kFingerLead_m);
      robot.finger_motor->setPositionTarget(robot.finger_ramped_m, 1.0);
      robot.finger_motor->setVelocityTarget(0.0, 1.0);
    }
  }

  w.world->stepSimulation(dt, 0, dt);
  w.time_s = static_cast<double>(++w.step_count) * dt;
}

double World::time_s() const { return impl_->time_s; }
double World::dt_s() const { return impl_->scene.physics.dt_s; }
const WorldSpec& World::scene() const { return impl_->scene; }
std::size_t World::robot_count() const { return impl_->robots.size(); }
const RobotDescription& World::robot_description(std::size_t robot) const { return impl_->robots.at(robot).description; }

Eigen::VectorXd World::gravity_torques(std::size_t robot) const {
  return impl_->robots.at(robot).gravity_torques(impl_->scene.physics.gravity_mps2);
}

RobotState World::robot_state(std::size_t r) const {
  const SimRobot& robot = impl_->robots.at(r);
  RobotState state;
  state.q_rad = robot.q();
  state.dq_radps.resize(state.q_rad.size());
  for (std::size_t i = 0; i < robot.arm_links.size(); ++i) {
    state.dq_radps[static_cast<Eigen::Index>(i)] = robot.body->getJointVel(robot.arm_links[i]);
  }
  state.gripper_width_m = 2.0 * robot.finger_position_m();
  state.T_world_tcp = impl_->link_poses(r)[robot.description.tcp_link] * impl_->scene.robots[r].T_link_tcp;
  return state;
}

void World::command(std::size_t r, const RobotCommand& command) {
  SimRobot& robot = impl_->robots.at(r);
  if (command.q_target_rad.size() != robot.q_target.size()) {
    throw std::invalid_argument("World::command: expected " + std::to_string(robot.q_target.size()) + " joint targets");
  }
  robot.q_target = command.q_target_rad.cwiseMax(robot.q_lower).cwiseMin(robot.q_upper);
  robot.finger_target_m = std::clamp(0.5 * command.gripper_width_m, 0.0, 0.04);
}

std::vector<Eigen::Isometry3d> World::link_poses(std::size_t robot) const { return impl_->link_poses(robot); }
void World::raise(std::size_t event) { impl_->raised.at(event) = true; }
Eigen::Isometry3d World::object_pose(std::size_t object) const { return impl_->object_pose(object); }
Eigen::Vector3d World::object_velocity(std::size_t object) const {
  return to_eigen(impl_->objects.at(object).body->getLinearVelocity());
}

std::vector<Contact> World::contacts() const {
  std::vector<Contact> out;
  btDispatcher* dispatcher = impl_->world->getDispatcher();
  for (int m = 0; m < dispatcher->getNumManifolds(); ++m) {
    const btPersistentManifold* manifold = dispatcher->getManifoldByIndexInternal(m);
    const auto a = impl_->names.find(manifold->getBody0());
    const auto b = impl_->names.find(manifold->getBody1());
    if (a == impl_->names.end() || b == impl_->names.end()) continue;
    for (int c = 0; c < manifold->getNumContacts(); ++c) {
      const btManifoldPoint& point = manifold->getContactPoint(c);
      if (point.getDistance() > 0.001) continue;
      out.push_back(Contact{a->second, b->second, to_eigen(point.getPositionWorldOnB()),
                            point.getAppliedImpulse() / impl_->scene.physics.dt_s});
    }
  }
  return out;
}

void World::set_joint_positions(std::size_t r, const Eigen::VectorXd& q_rad, double finger_m) {
  SimRobot& robot = impl_->robots.at(r);
  if (q_rad.size() != static_cast<Eigen::Index>(robot.arm_links.size()) || !q_rad.allFinite() || !std::isfinite(finger_m)) {
    throw std::invalid_argument("set_joint_positions: robot '" + robot.name + "' needs " +
                                std::to_string(robot.arm_links.size()) + " finite joint angles and a finite finger position");
  }
  robot.q_target = q_rad.cwiseMax(robot.q_lower).cwiseMin(robot.q_upper);
  for (std::size_t i = 0; i < robot.arm_links.size(); ++i) {
    robot.body->setJointPos(robot.arm_links[i], robot.q_target[static_cast<Eigen::Index>(i)]);
    robot.body->setJointVel(robot.arm_links[i], 0.0);
  }
  robot.finger_target_m = robot.finger_ramped_m = finger_m;
  for (int link : robot.finger_links) {
    robot.body->setJointPos(link, finger_m);
    robot.body->setJointVel(link, 0.0);
  }
  btAlignedObjectArray<btQuaternion> world_to_local;
  btAlignedObjectArray<btVector3> local_origin;
  robot.body->forwardKinematics(world_to_local, local_origin);
  robot.body->updateCollisionObjectWorldTransforms(world_to_local, local_origin);
}

std::optional<std::size_t> World::held_object(std::size_t r) const {
  const SimRobot& robot = impl_->robots.at(r);
  if (robot.finger_links.empty()) return std::nullopt;
  const std::vector<Contact> touching = contacts();
  for (std::size_t o = 0; o < impl_->objects.size(); ++o) {
    const std::string& object = impl_->objects[o].name;
    const bool all_fingers = std::all_of(robot.description.finger_links.begin(), robot.description.finger_links.end(), [&](int l) {
      const std::string finger = robot.name + "/" + robot.description.links[static_cast<std::size_t>(l)].name;
      return std::any_of(touching.begin(), touching.end(), [&](const Contact& c) {
        return (c.a == object && c.b == finger) || (c.b == object && c.a == finger);
      });
    });
    if (all_fingers) return o;
  }
  return std::nullopt;
}

const std::vector<EventState>& World::events() const { return impl_->events; }

std::vector<std::string> World::active_events() const {
  std::vector<std::string> out;
  for (const EventState& e : impl_->events) {
    if (e.status == EventState::Status::Active) out.push_back(e.name);
  }
  return out;
}

namespace {
// What a perturbation acts on must exist in the world (the scene loader checks the same for files).
void check_bodies(const World::Impl& w, const PerturbationSpec& p) {
  const auto object = [&](const std::string& name) {
    if (!w.scene.find_object(name)) throw std::invalid_argument(p.name + ": no object named \"" + name + "\"");
  };
  const auto link = [&](const std::string& robot_name, const std::string& link_name) {
    const auto robot = w.scene.find_robot(robot_name);
    if (!robot || w.robots[*robot].description.link_index(link_name) < 0) {
      throw std::invalid_argument(p.name + ": no link \"" + link_name + "\" of a robot \"" + robot_name + "\"");
    }
  };
  std::visit(
      [&](const auto& action) {
        using T = std::decay_t<decltype(action)>;
        if constexpr (std::is_same_v<T, PushObject> || std::is_same_v<T, MoveObject>) object(action.object);
        if constexpr (std::is_same_v<T, DisplaceArm>) link(action.robot, action.link);
        if constexpr (std::is_same_v<T, Occluder>) {
          if (action.waypoints_m.size() < 2) throw std::invalid_argument(p.name + ": an occluder needs 2 waypoints");
        }
        if constexpr (std::is_same_v<T, DragBody>) {
          if (action.path.empty()) throw std::invalid_argument(p.name + ": a drag needs a target");
          if (!action.object.empty()) {
            object(action.object);
          } else {
            link(action.robot, action.link);
          }
        }
      },
      p.action);
}
}  // namespace

std::size_t World::add_perturbation(PerturbationSpec perturbation) {
  Impl& w = *impl_;
  for (const EventState& e : w.events) {
    if (e.name == perturbation.name) throw std::invalid_argument("a perturbation named \"" + e.name + "\" exists already");
  }
  check_bodies(w, perturbation);
  w.events.push_back(EventState{perturbation.name, perturbation.type_name(), EventState::Status::Waiting, -1.0, -1.0,
                                Eigen::Vector3d::Zero()});
  w.scene.perturbations.push_back(std::move(perturbation));
  w.actors.emplace_back();
  w.trigger_time_s.push_back(-1.0);
  w.raised.push_back(false);
  return w.events.size() - 1;
}

void World::update_perturbation(std::size_t event, PerturbationSpec perturbation) {
  Impl& w = *impl_;
  PerturbationSpec& current = w.scene.perturbations.at(event);
  if (perturbation.action.index() != current.action.index()) {
    throw std::invalid_argument(current.name + ": expected a " + current.type_name() + ", got a " + perturbation.type_name());
  }
  check_bodies(w, perturbation);
  perturbation.name = current.name;
  current = std::move(perturbation);
}

std::vector<ProxyVisual> World::proxies() const {
  std::vector<ProxyVisual> out;
  for (const auto& actor : impl_->actors) {
    if (!actor) continue;
    if (auto v = actor->visual(*impl_)) out.push_back(std::move(*v));
  }
  return out;
}

}  // namespace thorgrasp::physics
