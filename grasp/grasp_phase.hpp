#pragma once
// The phases of a grasp controller and the reasons a grasp fails: what logs, summaries and scene
// triggers name (docs/grasping.md, "Phases").

#include <optional>
#include <string_view>

namespace thorgrasp::grasp {

enum class GraspPhase {
  Wait,       ///< hand-over taker: waiting for the partner to present the object
  Approach,
  PreGrasp,
  Close,
  TakeOver,   ///< hand-over taker: closed on the object, waiting for the partner to let go
  Verify,
  Lift,
  Carry,      ///< moving the held object through the task's poses
  Present,    ///< hand-over giver: holding still at the hand-over pose until the partner holds it
  Hold,
  Release,    ///< hand-over giver: opening the gripper
  Retreat,    ///< hand-over giver: backing off and going home
  Done,       ///< hand-over giver: home, task finished
  Failed
};
/// Every phase, in the order above.
inline constexpr GraspPhase kGraspPhases[] = {GraspPhase::Wait,    GraspPhase::Approach, GraspPhase::PreGrasp, GraspPhase::Close,
                                              GraspPhase::TakeOver, GraspPhase::Verify,  GraspPhase::Lift,     GraspPhase::Carry,
                                              GraspPhase::Present, GraspPhase::Hold,     GraspPhase::Release,  GraspPhase::Retreat,
                                              GraspPhase::Done,    GraspPhase::Failed};
/// The phase's name in logs, summaries and scene triggers ("approach", "pregrasp", ...).
const char* phase_name(GraspPhase phase);
/// The phase of a name, nullopt for none.
std::optional<GraspPhase> parse_phase(std::string_view name);

/// Why a grasp did not succeed (the summary's fixed set of reasons).
/// OffGoal is judged by the app (held at the end, but not where the task wanted it).
enum class GraspFailure { None, TrackingLost, NoFeasibleGrasp, Collision, Missed, Dropped, OffGoal, Timeout };
const char* failure_name(GraspFailure failure);

}  // namespace thorgrasp::grasp
