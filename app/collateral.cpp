#include "app/collateral.hpp"

#include <algorithm>
#include <cmath>

namespace thorgrasp::app {

namespace {

/// Angle between the object's up axis now and at the start (rad).
double tilt_rad(const Eigen::Isometry3d& T_start, const Eigen::Isometry3d& T_now) {
  const Eigen::Vector3d start_up = T_start.linear().transpose() * Eigen::Vector3d::UnitZ();  // world up in the object's frame
  const Eigen::Vector3d now_up = T_now.linear().transpose() * Eigen::Vector3d::UnitZ();
  return std::acos(std::clamp(start_up.dot(now_up), -1.0, 1.0));
}

bool is_robot_link(const std::string& name) { return name.find('/') != std::string::npos; }
bool is_person(const std::string& name) { return name.rfind("hand:", 0) == 0; }

}  // namespace

void Collateral::reset(const physics::World& world, std::size_t target) {
  target_ = target;
  bodies_.assign(world.scene().objects.size(), Body{});
  for (std::size_t o = 0; o < bodies_.size(); ++o) bodies_[o].T_start = world.object_pose(o);
}

bool Collateral::robot_to_blame(const Body& body, double t_s) {
  return t_s - body.robot_touch_s <= kBlameWindowS && body.robot_touch_s >= body.person_touch_s;
}

void Collateral::update(const physics::World& world) {
  if (bodies_.empty()) return;
  const double t = world.time_s();
  const auto& objects = world.scene().objects;
  const auto index_of = [&](const std::string& name) -> int {
    for (std::size_t o = 0; o < objects.size(); ++o) {
      if (objects[o].name == name) return static_cast<int>(o);
    }
    return -1;
  };

  // Who touches whom: robot links and the person's hands first, then objects touching an object
  // the robot touches now (the robot pushing one object into another).
  const std::vector<physics::Contact> contacts = world.contacts();
  std::vector<char> robot_now(bodies_.size(), 0);
  for (const physics::Contact& c : contacts) {
    for (const auto& [self, other] : {std::pair{&c.a, &c.b}, std::pair{&c.b, &c.a}}) {
      const int o = index_of(*self);
      if (o < 0) continue;
      if (is_robot_link(*other)) robot_now[o] = 1;
      if (is_person(*other)) bodies_[o].person_touch_s = t;
    }
  }
  for (const physics::Contact& c : contacts) {
    const int a = index_of(c.a), b = index_of(c.b);
    if (a < 0 || b < 0) continue;
    if (robot_now[a] && !robot_now[b]) robot_now[b] = 2;
    if (robot_now[b] && !robot_now[a]) robot_now[a] = 2;
  }
  for (std::size_t o = 0; o < bodies_.size(); ++o) {
    if (robot_now[o]) bodies_[o].robot_touch_s = t;
  }
  // The person moving or dragging an object holds it.
  const std::vector<physics::EventState>& events = world.events();
  const auto& perturbations = world.scene().perturbations;
  for (std::size_t e = 0; e < events.size() && e < perturbations.size(); ++e) {
    if (events[e].status != physics::EventState::Status::Active) continue;
    const int o = index_of(perturbations[e].body());
    if (o >= 0) bodies_[o].person_touch_s = t;
  }

  // What moved or tipped for the first time, and whose doing it was.
  for (std::size_t o = 0; o < bodies_.size(); ++o) {
    Body& body = bodies_[o];
    const Eigen::Isometry3d T = world.object_pose(o);
    if (!body.moved && (T.translation() - body.T_start.translation()).head<2>().norm() > kMovedM) {
      body.moved = true;
      body.moved_at_s = t;
      body.moved_by_robot = robot_to_blame(body, t);
    }
    if (!body.tipped && tilt_rad(body.T_start, T) > kTippedRad) {
      body.tipped = true;
      body.tipped_by_robot = robot_to_blame(body, t);
    }
  }
}

bool Collateral::lies_tipped(const physics::World& world, std::size_t o) const {
  if (tilt_rad(bodies_[o].T_start, world.object_pose(o)) <= kTippedRad) return false;
  for (std::size_t r = 0; r < world.scene().robots.size(); ++r) {
    const auto held = world.held_object(r);
    if (held && *held == o) return false;
  }
  return true;
}

nlohmann::json Collateral::collateral_json(const physics::World& world) const {
  nlohmann::json out = nlohmann::json::array();
  for (std::size_t o = 0; o < bodies_.size(); ++o) {
    if (o == target_ || !bodies_[o].moved_by_robot) continue;
    const Eigen::Vector3d d = world.object_pose(o).translation() - bodies_[o].T_start.translation();
    out.push_back({{"name", world.scene().objects[o].name}, {"displacement_m", d.head<2>().norm()},
                   {"moved_at_s", bodies_[o].moved_at_s}});
  }
  return out;
}

std::vector<std::string> Collateral::knocked_over_names(const physics::World& world) const {
  std::vector<std::string> names;
  for (std::size_t o = 0; o < bodies_.size(); ++o) {
    if (bodies_[o].tipped_by_robot && lies_tipped(world, o)) names.push_back(world.scene().objects[o].name);
  }
  return names;
}

}  // namespace thorgrasp::app
