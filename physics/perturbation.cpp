#include "physics/perturbation.hpp"

#include <algorithm>
#include <cmath>

namespace thorgrasp::physics {

double min_jerk(double tau) {
  const double s = std::clamp(tau, 0.0, 1.0);
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
}

namespace {

// A kinematic body driven along a path (the hand's collision proxy, a colliding occluder).
class KinematicBody {
 public:
  void create(World::Impl& w, const ShapeSpec& shape, const Eigen::Isometry3d& T_world, const std::string& name) {
    shape_ = build_shape(shape).shape;
    motion_ = std::make_unique<btDefaultMotionState>(to_bt(T_world));
    btRigidBody::btRigidBodyConstructionInfo info(0.0, motion_.get(), shape_.get());
    body_ = std::make_unique<btRigidBody>(info);
    body_->setCollisionFlags(body_->getCollisionFlags() | btCollisionObject::CF_KINEMATIC_OBJECT);
    body_->setActivationState(DISABLE_DEACTIVATION);
    body_->setFriction(0.6);
    w.world->addRigidBody(body_.get());
    w.names[body_.get()] = name;
  }
  // Pose at the end of the coming step; Bullet derives the body's velocity from the change.
  void move_to(const Eigen::Isometry3d& T_world) {
    if (body_) motion_->setWorldTransform(to_bt(T_world));
  }
  void destroy(World::Impl& w) {
    if (!body_) return;
    w.world->removeRigidBody(body_.get());
    w.names.erase(body_.get());
    body_.reset();
    motion_.reset();
    shape_.reset();
  }

 private:
  std::unique_ptr<btCollisionShape> shape_;
  std::unique_ptr<btDefaultMotionState> motion_;
  std::unique_ptr<btRigidBody> body_;
};

Eigen::Isometry3d at(const Eigen::Vector3d& p) { return Eigen::Isometry3d(Eigen::Translation3d(p)); }

// Distance from a convex body's centre to its surface along a world direction.
double support_distance(const btRigidBody& body, const Eigen::Vector3d& direction_world) {
  const btVector3 d_local = body.getWorldTransform().getBasis().transpose() * to_bt(direction_world);
  const auto* convex = static_cast<const btConvexShape*>(body.getCollisionShape());
  return to_eigen(convex->localGetSupportingVertex(d_local)).dot(to_eigen(d_local));
}

// A person's pull: a spring-damper on the offset to the target, bounded like a human's strength.
Eigen::Vector3d spring_force(const Eigen::Vector3d& offset, const Eigen::Vector3d& velocity, double stiffness,
                             double damping, double max_force) {
  Eigen::Vector3d force = stiffness * offset - damping * velocity;
  if (force.norm() > max_force) force *= max_force / force.norm();
  return force;
}

// A world force at a world point of a robot link: the force at the link's COM and its moment.
void push_link(World::Impl& w, std::size_t robot, int link, const Eigen::Vector3d& point, const Eigen::Vector3d& force) {
  SimRobot& r = w.robots[robot];
  const Eigen::Vector3d com = w.link_poses(robot)[link] * r.description.links[static_cast<std::size_t>(link)].com_m;
  const int bullet_link = SimRobot::bullet_link(link);
  r.body->addLinkForce(bullet_link, to_bt(force));
  r.body->addLinkTorque(bullet_link, to_bt(Eigen::Vector3d((point - com).cross(force))));
}

// ---- push_object: approach, push through, pause, retract along the same line ----
class PushActor final : public Actor {
 public:
  PushActor(PushObject spec, std::string name) : spec_(std::move(spec)), name_(std::move(name)) {}

  void begin(World::Impl& w) override {
    const std::size_t o = *w.scene.find_object(spec_.object);
    const btRigidBody& body = *w.objects[o].body;
    const Eigen::Vector3d centre = to_eigen(body.getWorldTransform().getOrigin());
    const Eigen::Vector3d d = spec_.direction.normalized();
    const double hand_r = spec_.hand.shape.radius_m;
    const Eigen::Vector3d surface = centre - d * support_distance(body, -d) + Eigen::Vector3d(0, 0, spec_.height_m);
    start_ = surface - d * (hand_r + spec_.clearance_m);
    end_ = surface - d * hand_r + d * spec_.distance_m;
    push_s_ = (spec_.clearance_m + spec_.distance_m) / spec_.speed_mps;
    hand_.create(w, spec_.hand.shape, at(start_), "hand:" + name_);
    position_ = start_;
  }

  bool update(World::Impl&, double t) override {
    constexpr double kPause_s = 0.3;
    if (t <= push_s_) {
      position_ = start_ + min_jerk(t / push_s_) * (end_ - start_);
    } else if (t <= push_s_ + kPause_s) {
      position_ = end_;
    } else if (t <= 2.0 * push_s_ + kPause_s) {
      position_ = end_ + min_jerk((t - push_s_ - kPause_s) / push_s_) * (start_ - end_);
    } else {
      return false;
    }
    hand_.move_to(at(position_));
    return true;
  }

  void end(World::Impl& w) override { hand_.destroy(w); }

  std::optional<ProxyVisual> visual(const World::Impl&) const override {
    return ProxyVisual{name_, spec_.hand.shape, at(position_), spec_.hand.color_rgb, false};
  }

 private:
  PushObject spec_;
  std::string name_;
  KinematicBody hand_;
  Eigen::Vector3d start_, end_, position_;
  double push_s_ = 1.0;
};

// ---- move_object: a force-limited 6-DoF spring carries the object: lift, carry, lower, let go ----
class MoveActor final : public Actor {
 public:
  MoveActor(MoveObject spec, std::string name) : spec_(std::move(spec)), name_(std::move(name)) {}

  void begin(World::Impl& w) override {
    object_ = *w.scene.find_object(spec_.object);
    start_ = w.object_pose(object_);
    goal_ = spec_.T_world_goal;
    target_ = start_;
  }

  bool update(World::Impl& w, double t) override {
    constexpr double kLift_m = 0.06, kRelease_s = 0.3, kOmega_radps = 30.0;
    const double T = spec_.duration_s;
    if (t > T + kRelease_s) return false;

    // The hand's path: lift (20 %), carry and turn (60 %), lower (20 %), then hold still briefly.
    const Eigen::Vector3d up(0, 0, kLift_m);
    const Eigen::Vector3d p0 = start_.translation(), p1 = goal_.translation();
    const Eigen::Quaterniond r0(start_.linear()), r1(goal_.linear());
    Eigen::Vector3d p;
    Eigen::Quaterniond r;
    if (t < 0.2 * T) {
      p = p0 + min_jerk(t / (0.2 * T)) * up;
      r = r0;
    } else if (t < 0.8 * T) {
      const double s = min_jerk((t - 0.2 * T) / (0.6 * T));
      p = p0 + up + s * (p1 - p0);
      r = r0.slerp(s, r1);
    } else {
      p = p1 + up - min_jerk((t - 0.8 * T) / (0.2 * T)) * up;
      r = r1;
    }
    target_ = Eigen::Isometry3d(Eigen::Translation3d(p) * r);

    // Spring-damper on the body's COM frame (critically damped at kOmega), holding the weight.
    btRigidBody& body = *w.objects[object_].body;
    const SimObject& obj = w.objects[object_];
    const Eigen::Isometry3d T_target_body = target_ * obj.T_body_object.inverse();
    const Eigen::Isometry3d T_body = to_eigen(body.getWorldTransform());
    const double m = 1.0 / body.getInvMass();
    Eigen::Vector3d force = m * (kOmega_radps * kOmega_radps * (T_target_body.translation() - T_body.translation()) -
                                 2.0 * kOmega_radps * to_eigen(body.getLinearVelocity()) - w.scene.physics.gravity_mps2);
    if (force.norm() > spec_.max_force_n) force *= spec_.max_force_n / force.norm();
    const Eigen::AngleAxisd error(T_target_body.linear() * T_body.linear().transpose());
    const Eigen::Vector3d rotvec = error.angle() * error.axis();
    btMatrix3x3 inv_inertia = body.getInvInertiaTensorWorld();
    const btMatrix3x3 inertia = inv_inertia.inverse();
    const Eigen::Vector3d torque =
        to_eigen(inertia * to_bt(Eigen::Vector3d(kOmega_radps * kOmega_radps * rotvec -
                                                 2.0 * kOmega_radps * to_eigen(body.getAngularVelocity()))));
    body.applyCentralForce(to_bt(force));
    body.applyTorque(to_bt(torque));
    body.activate(true);
    force_ = force;
    return true;
  }

  void end(World::Impl&) override {}
  Eigen::Vector3d force() const override { return force_; }

  std::optional<ProxyVisual> visual(const World::Impl& w) const override {
    // The hand sits on top of the object.
    const Eigen::Vector3d top = w.object_pose(object_).translation() +
                                Eigen::Vector3d(0, 0, support_distance(*w.objects[object_].body, Eigen::Vector3d::UnitZ()) +
                                                          spec_.hand.shape.radius_m);
    return ProxyVisual{name_, spec_.hand.shape, at(top), spec_.hand.color_rgb, false};
  }

 private:
  MoveObject spec_;
  std::string name_;
  std::size_t object_ = 0;
  Eigen::Isometry3d start_, goal_, target_;
  Eigen::Vector3d force_ = Eigen::Vector3d::Zero();
};

// ---- displace_arm: a bounded-force spring pulls a grab point on a link along a min-jerk path ----
class DisplaceActor final : public Actor {
 public:
  DisplaceActor(DisplaceArm spec, std::string name) : spec_(std::move(spec)), name_(std::move(name)) {}

  void begin(World::Impl& w) override {
    robot_ = *w.scene.find_robot(spec_.robot);
    link_ = w.robots[robot_].description.link_index(spec_.link);
    grab_start_ = grab_point(w);
    previous_ = grab_start_;
    target_ = grab_start_;
  }

  bool update(World::Impl& w, double t) override {
    if (t > spec_.move_s + spec_.hold_s) return false;
    const double dt = w.scene.physics.dt_s;
    target_ = grab_start_ + min_jerk(t / spec_.move_s) * spec_.displacement_m;

    // Spring force at the grab point, bounded like a human's pull.
    const Eigen::Vector3d p = grab_point(w);
    const Eigen::Vector3d v = (p - previous_) / dt;
    previous_ = p;
    force_ = spring_force(target_ - p, v, spec_.stiffness_n_per_m, spec_.damping_n_s_per_m, spec_.max_force_n);
    push_link(w, robot_, link_, p, force_);
    return true;
  }

  void end(World::Impl&) override {}
  Eigen::Vector3d force() const override { return force_; }

  std::optional<ProxyVisual> visual(const World::Impl& w) const override {
    return ProxyVisual{name_, spec_.hand.shape, at(grab_point(w)), spec_.hand.color_rgb, false};
  }

 private:
  Eigen::Vector3d grab_point(const World::Impl& w) const { return w.link_poses(robot_)[link_] * spec_.offset_m; }

  DisplaceArm spec_;
  std::string name_;
  std::size_t robot_ = 0;
  int link_ = 0;
  Eigen::Vector3d grab_start_, previous_, target_;
  Eigen::Vector3d force_ = Eigen::Vector3d::Zero();
};

// ---- drag: a bounded-force spring pulls a grab point on an object or a link towards a moving target ----
class DragActor final : public Actor {
 public:
  DragActor(std::string name, std::size_t event) : name_(std::move(name)), event_(event) {}

  void begin(World::Impl& w) override {
    const DragBody& drag = spec(w);
    if (drag.object.empty()) {
      robot_ = *w.scene.find_robot(drag.robot);
      link_ = w.robots[robot_].description.link_index(drag.link);
    } else {
      object_ = *w.scene.find_object(drag.object);
    }
    previous_ = grab_point(w);
  }

  bool update(World::Impl& w, double t) override {
    const DragBody& drag = spec(w);
    if (t > drag.duration_s + 1e-9) return false;
    const double dt = w.scene.physics.dt_s;
    const Eigen::Vector3d p = grab_point(w);
    const Eigen::Vector3d v = (p - previous_) / dt;
    previous_ = p;
    // The target as it stands at the start of the step (a point added at time T acts from the step at T on).
    force_ = spring_force(drag.target_at(t - dt) - p, v, drag.stiffness_n_per_m, drag.damping_n_s_per_m, drag.max_force_n);
    if (object_) {
      btRigidBody& body = *w.objects[*object_].body;
      body.applyForce(to_bt(force_), to_bt(Eigen::Vector3d(p - to_eigen(body.getWorldTransform().getOrigin()))));
      body.activate(true);
    } else {
      push_link(w, robot_, link_, p, force_);
    }
    return true;
  }

  void end(World::Impl&) override {}
  Eigen::Vector3d force() const override { return force_; }

  std::optional<ProxyVisual> visual(const World::Impl& w) const override {
    const DragBody& drag = spec(w);
    return ProxyVisual{name_, drag.hand.shape, at(grab_point(w)), drag.hand.color_rgb, false};
  }

 private:
  const DragBody& spec(const World::Impl& w) const { return std::get<DragBody>(w.scene.perturbations[event_].action); }
  Eigen::Vector3d grab_point(const World::Impl& w) const {
    const Eigen::Vector3d& grab = spec(w).grab_m;
    return object_ ? Eigen::Vector3d(w.object_pose(*object_) * grab) : Eigen::Vector3d(w.link_poses(robot_)[link_] * grab);
  }

  std::string name_;
  std::size_t event_;
  std::optional<std::size_t> object_;
  std::size_t robot_ = 0;
  int link_ = 0;
  Eigen::Vector3d previous_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d force_ = Eigen::Vector3d::Zero();
};

// ---- occluder: min-jerk between consecutive waypoints, pausing at interior ones ----
class OccluderActor final : public Actor {
 public:
  OccluderActor(std::string name, std::size_t event) : name_(std::move(name)), event_(event) {}

  void begin(World::Impl& w) override {
    const Occluder& occluder = spec(w);
    position_ = occluder.waypoints_m.front();
    if (occluder.collides) body_.create(w, occluder.shape, at(position_), "occluder:" + name_);
  }

  bool update(World::Impl& w, double t) override {
    const Occluder& occluder = spec(w);
    const std::size_t segments = occluder.waypoints_m.size() - 1;
    const double period = occluder.segment_s + occluder.hold_s;
    const double total = static_cast<double>(segments) * occluder.segment_s + static_cast<double>(segments - 1) * occluder.hold_s;
    if (t > total) return false;
    const std::size_t k = std::min(segments - 1, static_cast<std::size_t>(t / period));
    const double local = t - static_cast<double>(k) * period;
    const Eigen::Vector3d& a = occluder.waypoints_m[k];
    const Eigen::Vector3d& b = occluder.waypoints_m[k + 1];
    position_ = a + min_jerk(local / occluder.segment_s) * (b - a);
    body_.move_to(at(position_));
    return true;
  }

  void end(World::Impl& w) override { body_.destroy(w); }

  std::optional<ProxyVisual> visual(const World::Impl& w) const override {
    const Occluder& occluder = spec(w);
    return ProxyVisual{name_, occluder.shape, at(position_), occluder.color_rgb, true};
  }

 private:
  const Occluder& spec(const World::Impl& w) const { return std::get<Occluder>(w.scene.perturbations[event_].action); }

  std::string name_;
  std::size_t event_;
  KinematicBody body_;
  Eigen::Vector3d position_ = Eigen::Vector3d::Zero();
};

}  // namespace

std::unique_ptr<Actor> make_actor(const PerturbationSpec& spec, std::size_t event_index) {
  return std::visit(
      [&](const auto& action) -> std::unique_ptr<Actor> {
        using T = std::decay_t<decltype(action)>;
        if constexpr (std::is_same_v<T, PushObject>) return std::make_unique<PushActor>(action, spec.name);
        if constexpr (std::is_same_v<T, MoveObject>) return std::make_unique<MoveActor>(action, spec.name);
        if constexpr (std::is_same_v<T, DisplaceArm>) return std::make_unique<DisplaceActor>(action, spec.name);
        if constexpr (std::is_same_v<T, Occluder>) return std::make_unique<OccluderActor>(spec.name, event_index);
        if constexpr (std::is_same_v<T, DragBody>) return std::make_unique<DragActor>(spec.name, event_index);
      },
      spec.action);
}

}  // namespace thorgrasp::physics
