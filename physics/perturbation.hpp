#pragma once
// Internal to physics/: the actors that play the human in the perturbation timeline.

#include <optional>

#include "physics/world_impl.hpp"

namespace thorgrasp::physics {

/// A perturbation in progress. begin() at the trigger, update() before every physics step until it
/// returns false, end() once.
class Actor {
 public:
  virtual ~Actor() = default;
  virtual void begin(World::Impl& world) = 0;
  /// Applies forces or moves bodies for the step that ends at t_s (seconds since begin). Returns
  /// false when the perturbation has finished.
  virtual bool update(World::Impl& world, double t_s) = 0;
  virtual void end(World::Impl& world) = 0;
  virtual std::optional<ProxyVisual> visual(const World::Impl& world) const = 0;
  /// The human's force on the last step (N, world); zero for kinematic bodies.
  virtual Eigen::Vector3d force() const { return Eigen::Vector3d::Zero(); }
};

/// The actor of timeline entry `event_index`. Drags and occluders read their spec from
/// world.scene.perturbations at every step (World::update_perturbation changes them live).
std::unique_ptr<Actor> make_actor(const PerturbationSpec& spec, std::size_t event_index);

/// Minimum-jerk time scaling s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 for tau clamped to [0, 1].
double min_jerk(double tau);

}  // namespace thorgrasp::physics
