// Scene JSON: malformed scenes fail at the exact JSON pointer with the exact message; valid scenes
// parse to the expected values (poses, cameras, defaults, paths, random ranges); the shipped
// scenes load and do what their descriptions say; the object meshes are closed and sized.

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

#include "app/scene.hpp"
#include "perception/thor_memory.hpp"

namespace thorgrasp::app {
namespace {

using namespace thorgrasp::physics;  // the world's types the scene fills

namespace fs = std::filesystem;
using nlohmann::json;

// ---- Fixtures ----

/// A fresh folder under the system temp folder, removed with its contents at the end of the test.
class TempDir {
 public:
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "thorgrasp_scene_XXXXXX").string();
    const char* made = mkdtemp(pattern.data());
    if (made == nullptr) throw std::runtime_error("mkdtemp failed for " + pattern);
    path_ = made;
  }
  ~TempDir() {
    std::error_code error;
    fs::remove_all(path_, error);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const fs::path& path() const { return path_; }
  /// Writes `text` to `relative` (folders created); returns the absolute path.
  fs::path write(const fs::path& relative, const std::string& text) const {
    const fs::path file = path_ / relative;
    fs::create_directories(file.parent_path());
    std::ofstream(file) << text;
    return file;
  }

 private:
  fs::path path_;
};

/// A URDF with the Panda's link names, its seven arm joints and its two fingers (no geometry, no
/// inertia: the loader reads the names, counts the arm joints and sums the fingers' opening).
constexpr const char* kTinyUrdf = R"(<?xml version="1.0"?>
<robot name="panda">
  <!-- <link name="commented_out"/> -->
  <link name="panda_link0"/> <link name="panda_link1"/> <link name="panda_link2"/> <link name="panda_link3"/>
  <link name="panda_link4"/> <link name="panda_link5"/> <link name="panda_link6"/> <link name="panda_link7"/>
  <link name="panda_link8"/> <link name="panda_hand"/> <link name='panda_hand_tcp'/>
  <joint name="j1" type="revolute"><parent link="panda_link0"/><child link="panda_link1"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.2"/></joint>
  <joint name="j2" type="revolute"><parent link="panda_link1"/><child link="panda_link2"/><limit lower="-1.7" upper="1.7" effort="87" velocity="2.2"/></joint>
  <joint name="j3" type="revolute"><parent link="panda_link2"/><child link="panda_link3"/><limit lower="-2.9" upper="2.9" effort="87" velocity="2.2"/></joint>
  <joint name="j4" type="revolute"><parent link="panda_link3"/><child link="panda_link4"/><limit lower="-3.0" upper="-0.1" effort="87" velocity="2.2"/></joint>
  <joint name="j5" type="revolute"><parent link="panda_link4"/><child link="panda_link5"/><limit lower="-2.9" upper="2.9" effort="12" velocity="2.6"/></joint>
  <joint name="j6" type="revolute"><parent link="panda_link5"/><child link="panda_link6"/><limit lower="0.0" upper="3.7" effort="12" velocity="2.6"/></joint>
  <joint name="j7" type="revolute"><parent link="panda_link6"/><child link="panda_link7"/><limit lower="-2.9" upper="2.9" effort="12" velocity="2.6"/></joint>
  <joint name="f8" type="fixed"><parent link="panda_link7"/><child link="panda_link8"/></joint>
  <joint name="fh" type="fixed"><parent link="panda_link8"/><child link="panda_hand"/></joint>
  <joint name="ft" type="fixed"><parent link="panda_hand"/><child link="panda_hand_tcp"/></joint>
  <link name="panda_leftfinger"/> <link name="panda_rightfinger"/>
  <joint name="f1" type="prismatic"><parent link="panda_hand"/><child link="panda_leftfinger"/><axis xyz="0 1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/></joint>
  <joint name="f2" type="prismatic"><parent link="panda_hand"/><child link="panda_rightfinger"/><axis xyz="0 -1 0"/><limit lower="0" upper="0.04" effort="20" velocity="0.2"/><mimic joint="f1"/></joint>
</robot>
)";

/// A valid scene using every section; the error cases below patch it (RFC 6902).
constexpr const char* kBaseScene = R"({
  "name": "base",
  "duration_s": 5.0,
  "objects": [
    {"name": "can", "shape": {"cylinder": {"radius_m": 0.037, "height_m": 0.23}}, "mass_kg": 0.2,
     "friction": 0.5, "pose": {"position": [0.5, 0.0, 0.115]}},
    {"name": "box", "shape": {"mesh": {"file": "can.obj"}}, "mass_kg": 0.1,
     "pose": {"position": [0.4, 0.2, 0.05], "rpy_deg": [0, 0, 45]}}
  ],
  "robots": [
    {"name": "panda", "urdf": "robot.urdf", "q_home_rad": [0, -0.785, 0, -2.356, 0, 1.571, 0.785],
     "script": [{"t_s": 0.0, "q_rad": [0, 0, 0, -1.5, 0, 1.5, 0]},
                {"t_s": 1.0, "q_rad": [0.1, 0, 0, -1.5, 0, 1.5, 0], "gripper_width_m": 0.02}]}
  ],
  "cameras": [
    {"name": "tracking", "role": "tracking",
     "intrinsics": {"width": 640, "height": 480, "fx": 615, "fy": 615, "cx": 319.5, "cy": 239.5},
     "look_at": {"eye": [0.5, -0.75, 0.35], "target": [0.5, 0.0, 0.1]}}
  ],
  "perturbations": [
    {"type": "push_object", "name": "push1", "at_s": 2.0, "object": "can"},
    {"type": "occluder", "when": {"after": "push1"}, "waypoints_m": [[0.5, -0.3, 0.6], [0.5, -0.3, 0.2]]}
  ]
})";

/// A temp folder holding robot.urdf and can.obj, and the base scene.
class SceneFiles : public ::testing::Test {
 protected:
  SceneFiles() {
    dir_.write("robot.urdf", kTinyUrdf);
    dir_.write("can.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    dir_.write("empty.obj", "");
    dir_.write("nan.obj", "v 0 0 0\nv nan 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
    dir_.write("flat.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    dir_.write("noise.obj", std::string("\x01\x02\x7f binary \xff\xfe"));  // 13 bytes
    dir_.write("limitless.urdf", "<robot name=\"x\"><link name=\"a\"/><link name=\"b\"/>"
                                 "<joint name=\"j\" type=\"revolute\"><parent link=\"a\"/><child link=\"b\"/></joint></robot>");
  }
  fs::path scene_file() const { return dir_.path() / "scene.json"; }
  Scene parse(const json& document, std::optional<std::uint64_t> seed = std::nullopt) const {
    return parse_scene(document.dump(2), scene_file(), seed, Randomize::Yes);
  }
  static json base() { return json::parse(kBaseScene); }

  TempDir dir_;
};

// ---- Malformed scenes: one table row per mistake ----

/// A broken scene: the base scene with a JSON patch applied (or raw text), and the expected error.
struct BadScene {
  BadScene(std::string name_, std::string patch_, std::string pointer_, std::string message_, bool prefix_ = false,
           std::string text_ = {})
      : name(std::move(name_)), patch(std::move(patch_)), pointer(std::move(pointer_)),
        message(std::move(message_)), prefix(prefix_), text(std::move(text_)) {}

  std::string name;
  std::string patch;    ///< RFC 6902 patch applied to kBaseScene; ignored when `text` is set
  std::string pointer;  ///< expected SceneError::pointer()
  std::string message;  ///< expected message; "{dir}" is replaced by the scene folder
  bool prefix = false;  ///< compare only the beginning of the message
  std::string text;     ///< raw scene text instead of a patch
};

// gtest prints a case by its name (not its bytes) in test lists and failures.
void PrintTo(const BadScene& bad, std::ostream* os) { *os << bad.name; }

std::vector<BadScene> bad_scenes() {
  return {
      // Keys: unknown at the top, nested, of another perturbation type; required ones missing.
      {"UnknownTopLevelKey", R"([{"op": "add", "path": "/colour", "value": 1}])", "/colour",
       "unknown key \"colour\"; allowed keys: name, description, duration_s, seed, physics, table, light, objects, "
       "robots, cameras, perturbations, random, grasp, success, tracker"},
      {"UnknownNestedKey", R"([{"op": "add", "path": "/objects/0/colour", "value": [1, 0, 0]}])", "/objects/0/colour",
       "unknown key \"colour\"; allowed keys: name, shape, mass_kg, friction, spinning_friction, rolling_friction, "
       "restitution, color_rgb, texture, surface, symmetry, pose"},
      {"KeyOfAnotherPerturbationType", R"([{"op": "add", "path": "/perturbations/0/waypoints_m", "value": []}])",
       "/perturbations/0/waypoints_m",
       "unknown key \"waypoints_m\"; allowed keys: type, name, at_s, when, delay_s, object, direction, distance_m, "
       "speed_mps, height_m, clearance_m, hand"},
      {"MissingRequiredKey", R"([{"op": "remove", "path": "/objects/0/shape"}])", "/objects/0",
       "missing required key \"shape\""},
      {"MissingCameras", R"([{"op": "remove", "path": "/cameras"}])", "", "missing required key \"cameras\""},

      // Types.
      {"WrongTypeStringForNumber", R"([{"op": "replace", "path": "/objects/0/mass_kg", "value": "heavy"}])",
       "/objects/0/mass_kg", "expected a number, got a string"},
      {"NaNAsString", R"([{"op": "replace", "path": "/duration_s", "value": "NaN"}])", "/duration_s",
       "expected a number, got a string"},
      {"BooleanExpected", R"([{"op": "add", "path": "/perturbations/1/collides", "value": 1}])",
       "/perturbations/1/collides", "expected a boolean, got a number"},
      {"ObjectsNotAnArray", R"([{"op": "replace", "path": "/objects", "value": {"can": 1}}])", "/objects",
       "expected an array, got an object"},
      {"VectorTooShort", R"([{"op": "replace", "path": "/objects/0/pose/position", "value": [0.5, 0.0]}])",
       "/objects/0/pose/position", "expected an array of 3 numbers, got an array of 2"},
      {"VectorElementNull", R"([{"op": "replace", "path": "/objects/0/pose/position/2", "value": null}])",
       "/objects/0/pose/position/2", "expected a number, got null"},
      {"HugeNumber", R"([{"op": "replace", "path": "/objects/0/pose/position/0", "value": 1e300}])",
       "/objects/0/pose/position/0", "expected a number of magnitude at most 1e+06, got 1e+300"},
      {"EmptyName", R"([{"op": "replace", "path": "/objects/0/name", "value": ""}])", "/objects/0/name",
       "expected a non-empty name, got an empty string"},
      {"NegativeSeed", R"([{"op": "add", "path": "/seed", "value": -1}])", "/seed",
       "expected a non-negative integer, got -1"},

      // Ranges.
      {"NegativeMass", R"([{"op": "replace", "path": "/objects/1/mass_kg", "value": -0.5}])", "/objects/1/mass_kg",
       "expected a number > 0, got -0.5"},
      {"NegativeFriction", R"([{"op": "replace", "path": "/objects/0/friction", "value": -0.1}])",
       "/objects/0/friction", "expected a number >= 0, got -0.1"},
      {"RestitutionAboveOne", R"([{"op": "add", "path": "/objects/0/restitution", "value": 1.5}])",
       "/objects/0/restitution", "expected a number in [0, 1], got 1.5"},
      {"ColorOutOfRange", R"([{"op": "add", "path": "/objects/0/color_rgb", "value": [255, 0, 0]}])",
       "/objects/0/color_rgb/0", "expected a number in [0, 1], got 255"},
      {"ZeroBoxSize", R"([{"op": "replace", "path": "/objects/0/shape", "value": {"box": {"size_m": [0.1, 0, 0.1]}}}])",
       "/objects/0/shape/box/size_m/1", "expected a number > 0, got 0"},
      {"TimeStepTooLarge", R"([{"op": "add", "path": "/physics", "value": {"dt_s": 0.02}}])", "/physics/dt_s",
       "expected a number in [1e-05, 0.01], got 0.02"},
      {"TimeStepTooSmall", R"([{"op": "add", "path": "/physics", "value": {"dt_s": 1e-300}}])", "/physics/dt_s",
       "expected a number in [1e-05, 0.01], got 1e-300"},
      {"ZeroCameraRate", R"([{"op": "add", "path": "/cameras/0/rate_hz", "value": 0}])", "/cameras/0/rate_hz",
       "expected a number > 0, got 0"},
      {"ZeroDuration", R"([{"op": "replace", "path": "/duration_s", "value": 0}])", "/duration_s",
       "expected a number > 0, got 0"},
      {"MaxRangeBelowMinRange", R"([{"op": "add", "path": "/cameras/0/max_range_m", "value": 0.05}])",
       "/cameras/0/max_range_m", "expected a number > 0.1 (min_range_m), got 0.05"},
      {"FloorAboveTable", R"([{"op": "add", "path": "/table", "value": {"floor_z_m": 0.0}}])", "/table/floor_z_m",
       "expected a number <= -0.05 (the table's bottom face), got 0"},
      {"SolverIterationsNotInteger", R"([{"op": "add", "path": "/physics", "value": {"solver_iterations": 2.5}}])",
       "/physics/solver_iterations", "expected an integer in [1, 1000], got 2.5"},

      // Enums and one-of choices.
      {"UnknownShapeKind", R"([{"op": "replace", "path": "/objects/0/shape", "value": {"cone": {}}}])",
       "/objects/0/shape/cone", "unknown key \"cone\"; allowed keys: box, cylinder, sphere, capsule, mesh"},
      {"TwoShapeKinds",
       R"([{"op": "add", "path": "/objects/0/shape/sphere", "value": {"radius_m": 0.1}}])", "/objects/0/shape",
       "expected exactly one of \"box\", \"cylinder\", \"sphere\", \"capsule\", \"mesh\", got \"cylinder\", "
       "\"sphere\""},
      {"UnknownSurface", R"([{"op": "add", "path": "/objects/0/surface", "value": "shiny"}])", "/objects/0/surface",
       "expected one of \"matte\", \"reflective\", got \"shiny\""},
      {"UnknownCameraRole", R"([{"op": "replace", "path": "/cameras/0/role", "value": "side"}])", "/cameras/0/role",
       "expected one of \"tracking\", \"detection\", \"overview\", got \"side\""},
      {"NoTrackingCamera", R"([{"op": "replace", "path": "/cameras/0/role", "value": "overview"}])", "/cameras",
       "expected at least one camera with role \"tracking\""},
      {"CameraPoseAndLookAt",
       R"([{"op": "add", "path": "/cameras/0/pose", "value": {"position": [0, 0, 1]}}])", "/cameras/0",
       "expected exactly one of \"pose\", \"look_at\", got \"pose\", \"look_at\""},
      {"UnknownPerturbationType", R"([{"op": "replace", "path": "/perturbations/0/type", "value": "shove"}])",
       "/perturbations/0/type",
       "expected one of \"push_object\", \"move_object\", \"displace_arm\", \"occluder\", \"drag\", got \"shove\""},
      {"DragOfAnObjectAndARobot",
       R"([{"op": "replace", "path": "/perturbations/0", "value": {"type": "drag", "at_s": 1, "object": "can", "robot": "panda", "link": "panda_link4", "path": [{"t_s": 0, "position_m": [0, 0, 0]}]}}])",
       "/perturbations/0", "expected exactly one of \"object\", \"robot\", got \"object\", \"robot\""},
      {"DragPathBackInTime",
       R"([{"op": "replace", "path": "/perturbations/0", "value": {"type": "drag", "at_s": 1, "object": "can", "path": [{"t_s": 0.5, "position_m": [0, 0, 0]}, {"t_s": 0.2, "position_m": [0, 0, 0]}]}}])",
       "/perturbations/0/path/1/t_s", "expected a time at or after the previous entry's (0.5), got 0.2"},
      {"DragWithoutTargets",
       R"([{"op": "replace", "path": "/perturbations/0", "value": {"type": "drag", "at_s": 1, "object": "can", "path": []}}])",
       "/perturbations/0/path", "expected at least one target, got none"},
      {"DragOfAnUnknownLink",
       R"([{"op": "replace", "path": "/perturbations/0", "value": {"type": "drag", "at_s": 1, "robot": "panda", "link": "hand", "path": [{"t_s": 0, "position_m": [0, 0, 0]}]}}])",
       "/perturbations/0/link",
       "expected a link of robot \"panda\" (one of \"panda_link0\", \"panda_link1\", \"panda_link2\", "
       "\"panda_link3\", \"panda_link4\", \"panda_link5\", \"panda_link6\", \"panda_link7\", \"panda_link8\", "
       "\"panda_hand\", \"panda_leftfinger\", \"panda_rightfinger\", \"panda_hand_tcp\"), got \"hand\""},

      // Files: relative paths resolve against the scene's folder.
      {"MissingMeshFile", R"([{"op": "replace", "path": "/objects/1/shape/mesh/file", "value": "meshes/missing.obj"}])",
       "/objects/1/shape/mesh/file", "expected an existing file, but {dir}/meshes/missing.obj does not exist"},
      {"MissingUrdf", R"([{"op": "replace", "path": "/robots/0/urdf", "value": "../nowhere/panda.urdf"}])",
       "/robots/0/urdf", "expected an existing file, but {parent}/nowhere/panda.urdf does not exist"},
      {"MissingTexture", R"([{"op": "add", "path": "/objects/0/texture", "value": "label.png"}])",
       "/objects/0/texture", "expected an existing file, but {dir}/label.png does not exist"},
      {"EmptyMesh", R"([{"op": "replace", "path": "/objects/1/shape/mesh/file", "value": "empty.obj"}])",
       "/objects/1/shape/mesh/file", "expected a mesh that can be read: cannot read mesh {dir}/empty.obj", true},
      {"BinaryNoiseAsMesh", R"([{"op": "replace", "path": "/objects/1/shape/mesh/file", "value": "noise.obj"}])",
       "/objects/1/shape/mesh/file", "expected a mesh that can be read: ", true},
      {"MeshWithANaNVertex", R"([{"op": "replace", "path": "/objects/1/shape/mesh/file", "value": "nan.obj"}])",
       "/objects/1/shape/mesh/file", "expected a mesh that can be read: mesh {dir}/nan.obj has a vertex that is not finite (NaN or infinite)"},
      {"FlatMesh", R"([{"op": "replace", "path": "/objects/1/shape/mesh/file", "value": "flat.obj"}])",
       "/objects/1/shape/mesh/file",
       "expected a solid of at least 1 mm in every direction, got a mesh of 1 x 1 x 0 m (after the scale)"},
      {"HomeOutsideTheJointLimits", R"([{"op": "replace", "path": "/robots/0/q_home_rad/3", "value": 0.2}])",
       "/robots/0/q_home_rad/3", "expected an angle within the limits of j4, [-3, -0.1] rad, got 0.2"},
      {"UrdfThatUrdfdomRejects", R"([{"op": "replace", "path": "/robots/0/urdf", "value": "limitless.urdf"}])", "/robots/0/urdf",
       "expected a usable robot description: {dir}/limitless.urdf: not a valid URDF (Joint [j] is of type REVOLUTE but it does "
       "not specify limits; joint xml is not initialized correctly)"},
      {"MeshIsAFolder", R"([{"op": "replace", "path": "/objects/1/shape/mesh/file", "value": "."}])",
       "/objects/1/shape/mesh/file", "expected a regular file, but {dir} is not one"},

      // Cameras.
      {"PrincipalPointOutsideImage", R"([{"op": "replace", "path": "/cameras/0/intrinsics/cx", "value": 700}])",
       "/cameras/0/intrinsics", "principal point (700, 239.5) must lie inside the 640x480 image"},
      {"FocalLengthTooShort", R"([{"op": "replace", "path": "/cameras/0/intrinsics/fx", "value": 10}])",
       "/cameras/0/intrinsics",
       "field of view must be below 172 degrees (fx, fy too small for the image size)"},
      {"ImageTooSmall", R"([{"op": "replace", "path": "/cameras/0/intrinsics/width", "value": 8}])",
       "/cameras/0/intrinsics/width", "expected an integer in [16, 8192], got 8"},
      {"FovAndFocalLengths", R"([{"op": "add", "path": "/cameras/0/intrinsics/fov_y_deg", "value": 45}])",
       "/cameras/0/intrinsics", "expected either \"fov_y_deg\" or \"fx\", \"fy\", \"cx\", \"cy\", not both"},
      {"MissingFocalLength", R"([{"op": "remove", "path": "/cameras/0/intrinsics/fy"}])", "/cameras/0/intrinsics",
       "missing required key \"fy\""},
      {"LookAtUpParallel",
       R"([{"op": "replace", "path": "/cameras/0/look_at", "value": {"eye": [0.5, 0, 1], "target": [0.5, 0, 0]}}])",
       "/cameras/0/look_at",
       "expected an up vector [0, 0, 1] that is not parallel to the viewing direction (target - eye)"},
      {"LookAtTargetIsEye", R"([{"op": "replace", "path": "/cameras/0/look_at/target", "value": [0.5, -0.75, 0.35]}])",
       "/cameras/0/look_at/target", "expected a target different from the eye"},

      // References by name and duplicate names.
      {"UnknownObjectInPerturbation", R"([{"op": "replace", "path": "/perturbations/0/object", "value": "cann"}])",
       "/perturbations/0/object", "expected the name of an object (one of \"can\", \"box\"), got \"cann\""},
      {"UnknownRobotInPerturbation",
       R"([{"op": "replace", "path": "/perturbations/0", "value": {"type": "displace_arm", "at_s": 1, "robot": "ur5", "link": "panda_link4"}}])",
       "/perturbations/0/robot", "expected the name of a robot (one of \"panda\"), got \"ur5\""},
      {"UnknownLink",
       R"([{"op": "replace", "path": "/perturbations/0", "value": {"type": "displace_arm", "at_s": 1, "robot": "panda", "link": "panda_link44"}}])",
       "/perturbations/0/link",
       "expected a link of robot \"panda\" (one of \"panda_link0\", \"panda_link1\", \"panda_link2\", "
       "\"panda_link3\", \"panda_link4\", \"panda_link5\", \"panda_link6\", \"panda_link7\", \"panda_link8\", "
       "\"panda_hand\", \"panda_leftfinger\", \"panda_rightfinger\", \"panda_hand_tcp\"), got \"panda_link44\""},
      {"UnknownAfter", R"([{"op": "replace", "path": "/perturbations/1/when/after", "value": "push2"}])",
       "/perturbations/1/when/after", "expected the name of another perturbation (one of \"push1\"), got \"push2\""},
      {"AfterItself", R"([{"op": "replace", "path": "/perturbations/1/when/after", "value": "occluder1"}])",
       "/perturbations/1/when/after", "expected the name of another perturbation (one of \"push1\"), got \"occluder1\""},
      {"AfterCycle",
       R"([{"op": "remove", "path": "/perturbations/0/at_s"},
           {"op": "add", "path": "/perturbations/0/when", "value": {"after": "occluder1"}}])",
       "/perturbations/0/when/after",
       "expected a chain of \"after\" triggers that starts somewhere, got the cycle push1 -> occluder1 -> push1"},
      {"DuplicateObjectName", R"([{"op": "replace", "path": "/objects/1/name", "value": "can"}])", "/objects/1/name",
       "expected a unique name, but \"can\" is already used by /objects/0/name"},
      {"DuplicateDefaultPerturbationName",
       R"([{"op": "replace", "path": "/perturbations/0/name", "value": "occluder1"}])", "/perturbations/1",
       "expected a unique name, but \"occluder1\" is already used by /perturbations/0/name"},

      // Triggers.
      {"TriggerBothAtAndWhen", R"([{"op": "add", "path": "/perturbations/0/when", "value": {"phase": "close"}}])",
       "/perturbations/0", "expected exactly one of \"at_s\", \"when\", got \"at_s\", \"when\""},
      {"TriggerNeither", R"([{"op": "remove", "path": "/perturbations/0/at_s"}])", "/perturbations/0",
       "expected exactly one of \"at_s\", \"when\", got none"},
      {"TriggerAfterEnd", R"([{"op": "replace", "path": "/perturbations/0/at_s", "value": 7}])",
       "/perturbations/0/at_s", "expected a number in [0, 5) (within duration_s), got 7"},
      {"UnknownPhase", R"([{"op": "replace", "path": "/perturbations/1/when", "value": {"phase": "grab"}}])",
       "/perturbations/1/when/phase",
       "expected one of \"wait\", \"approach\", \"pregrasp\", \"close\", \"takeover\", \"verify\", \"lift\", \"carry\", "
       "\"present\", \"hold\", \"release\", \"retreat\", \"done\", \"failed\", got \"grab\""},
      {"PhaseTriggerUnknownRobot",
       R"([{"op": "replace", "path": "/perturbations/1/when", "value": {"phase": "close", "robot": "ur5"}}])",
       "/perturbations/1/when/robot", "expected the name of a robot (one of \"panda\"), got \"ur5\""},
      {"PhaseTriggerWithObject",
       R"([{"op": "replace", "path": "/perturbations/1/when", "value": {"phase": "close", "object": "can"}}])",
       "/perturbations/1/when/object", "unknown key \"object\"; allowed keys: phase, robot"},
      {"TcpTriggerWithPhase",
       R"([{"op": "replace", "path": "/perturbations/1/when", "value": {"tcp_within_m": 0.1, "robot": "panda", "object": "can", "phase": "close"}}])",
       "/perturbations/1/when",
       "expected exactly one of \"tcp_within_m\", \"phase\", \"after\", got \"tcp_within_m\", \"phase\""},
      {"TcpTriggerMissingObject",
       R"([{"op": "replace", "path": "/perturbations/1/when", "value": {"tcp_within_m": 0.1, "robot": "panda"}}])",
       "/perturbations/1/when", "missing required key \"object\""},
      {"NegativeDelay", R"([{"op": "add", "path": "/perturbations/0/delay_s", "value": -1}])",
       "/perturbations/0/delay_s", "expected a number >= 0, got -1"},

      // Actions.
      {"ZeroPushDirection", R"([{"op": "add", "path": "/perturbations/0/direction", "value": [0, 0, 0]}])",
       "/perturbations/0/direction", "expected a non-zero direction vector"},
      {"OneWaypoint", R"([{"op": "remove", "path": "/perturbations/1/waypoints_m/1"}])",
       "/perturbations/1/waypoints_m", "expected at least 2 waypoints, got 1"},

      // Robots: joint vectors as long as q_home_rad, keyframes increasing in time.
      {"NonIncreasingScriptTimes", R"([{"op": "replace", "path": "/robots/0/script/1/t_s", "value": 0.0}])",
       "/robots/0/script/1/t_s", "expected a number > 0 (the previous keyframe's t_s), got 0"},
      {"WrongQHomeLength", R"([{"op": "remove", "path": "/robots/0/q_home_rad/6"}])", "/robots/0/q_home_rad",
       "expected 7 joint angles (the arm joints of robot.urdf), got 6"},
      {"WrongScriptQLength", R"([{"op": "add", "path": "/robots/0/script/1/q_rad/-", "value": 0}])",
       "/robots/0/script/1/q_rad", "expected 7 values (one per joint in q_home_rad), got 8"},
      {"WrongTorqueLength", R"([{"op": "add", "path": "/robots/0/motor_max_torque_nm", "value": [40, 40]}])",
       "/robots/0/motor_max_torque_nm", "expected 7 values (one per joint in q_home_rad), got 2"},
      {"EmptyQHome", R"([{"op": "replace", "path": "/robots/0/q_home_rad", "value": []}])", "/robots/0/q_home_rad",
       "expected a non-empty array of numbers, got an empty array"},
      {"NoObjects", R"([{"op": "replace", "path": "/objects", "value": []}])", "/objects",
       "expected at least one object, got an empty array"},

      // Grasping: the robot's grasp task, the controllers' settings, the success criterion. The settings'
      // key lists grow with the controllers: only their beginning is compared.
      {"UnknownGraspKey", R"([{"op": "add", "path": "/grasp", "value": {"colour": 1}}])", "/grasp/colour",
       "unknown key \"colour\"; allowed keys: observer, motion, ik, verify_by_grip_when_lost, control_rate_hz, pregrasp_distance_m, ", true},
      {"UnknownObserverKey", R"([{"op": "add", "path": "/grasp", "value": {"observer": {"n": 10}}}])",
       "/grasp/observer/n",
       "unknown key \"n\"; allowed keys: alpha_ticks, step_regularization, lambda_position, ", true},
      {"GraspNotAnObject", R"([{"op": "add", "path": "/grasp", "value": [1]}])", "/grasp",
       "expected an object, got an array"},
      {"ZeroCandidates", R"([{"op": "add", "path": "/grasp", "value": {"observer": {"candidates": 0}}}])",
       "/grasp/observer/candidates", "expected an integer in [1, 1000], got 0"},
      {"CandidatesNotInteger", R"([{"op": "add", "path": "/grasp", "value": {"observer": {"candidates": 2.5}}}])",
       "/grasp/observer/candidates", "expected an integer in [1, 1000], got 2.5"},
      {"ZeroAlpha", R"([{"op": "add", "path": "/grasp", "value": {"observer": {"alpha_ticks": 0}}}])",
       "/grasp/observer/alpha_ticks", "expected a number > 0, got 0"},
      {"NegativeLambda", R"([{"op": "add", "path": "/grasp", "value": {"observer": {"lambda_random": -1}}}])",
       "/grasp/observer/lambda_random", "expected a number >= 0, got -1"},
      {"ApproachStraightDownExcluded",
       R"([{"op": "add", "path": "/grasp", "value": {"observer": {"min_approach_down": 1}}}])",
       "/grasp/observer/min_approach_down", "expected a number in [-1, 0.9], got 1"},
      {"NegativeTau", R"([{"op": "add", "path": "/grasp", "value": {"motion": {"tau_rad": -1}}}])",
       "/grasp/motion/tau_rad", "expected a number > 0, got -1"},
      {"VelocityFractionAboveOne",
       R"([{"op": "add", "path": "/grasp", "value": {"motion": {"velocity_fraction": 1.5}}}])",
       "/grasp/motion/velocity_fraction", "expected a number in (0, 1], got 1.5"},
      {"UnknownMotionKey", R"([{"op": "add", "path": "/grasp", "value": {"motion": {"tau": 0.1}}}])",
       "/grasp/motion/tau",
       "unknown key \"tau\"; allowed keys: tau_rad, speed_radps, velocity_fraction, ", true},
      {"ZeroIkIterations", R"([{"op": "add", "path": "/grasp", "value": {"ik": {"iterations": 0}}}])",
       "/grasp/ik/iterations", "expected an integer in [1, 1000], got 0"},
      {"ControlRateTooHigh", R"([{"op": "add", "path": "/grasp", "value": {"control_rate_hz": 2000}}])",
       "/grasp/control_rate_hz", "expected a number in (0, 1000], got 2000"},
      {"ZeroCarryTurnRate", R"([{"op": "add", "path": "/grasp", "value": {"carry_turn_rate_rad_s": 0}}])",
       "/grasp/carry_turn_rate_rad_s", "expected a number > 0, got 0"},
      {"NegativeMaxRetries", R"([{"op": "add", "path": "/grasp", "value": {"max_retries": -1}}])",
       "/grasp/max_retries", "expected an integer in [0, 1000], got -1"},
      {"FollowFractionAboveOne", R"([{"op": "add", "path": "/grasp", "value": {"verify_follow_fraction": 1.5}}])",
       "/grasp/verify_follow_fraction", "expected a number in [0, 1], got 1.5"},
      {"NegativeCarriedMotion", R"([{"op": "add", "path": "/grasp", "value": {"carried_motion_m": -0.01}}])",
       "/grasp/carried_motion_m", "expected a number >= 0, got -0.01"},
      {"VerifyByGripNotABoolean", R"([{"op": "add", "path": "/grasp", "value": {"verify_by_grip_when_lost": 1}}])",
       "/grasp/verify_by_grip_when_lost", "expected a boolean, got a number"},
      {"GripperClosedWiderThanOpen",
       R"([{"op": "add", "path": "/grasp", "value": {"gripper_open_m": 0.05, "gripper_closed_m": 0.06}}])", "/grasp",
       "expected gripper_closed_m <= gripper_open_m, got 0.06 > 0.05"},
      {"GripperClosedWiderThanDefaultOpen",
       R"([{"op": "remove", "path": "/robots/0/script"}, {"op": "add", "path": "/robots/0/grasp", "value": {"object": "can"}},
           {"op": "add", "path": "/grasp", "value": {"gripper_closed_m": 0.1}}])",
       "/grasp", "expected gripper_closed_m <= gripper_open_m, got 0.1 > 0.08 (robot \"panda\"'s, from its finger joint limits)"},
      {"GripperOpenWiderThanTheFingers",
       R"([{"op": "remove", "path": "/robots/0/script"}, {"op": "add", "path": "/robots/0/grasp", "value": {"object": "can"}},
           {"op": "add", "path": "/grasp", "value": {"gripper_open_m": 0.09}}])",
       "/grasp/gripper_open_m", "expected at most the gripper's opening 0.08 (robot \"panda\"'s, from its finger joint limits), got 0.09"},
      {"GraspTaskNamesNoObject",
       R"([{"op": "remove", "path": "/robots/0/script"},
           {"op": "add", "path": "/robots/0/grasp", "value": {"object": "cup"}}])",
       "/robots/0/grasp/object", "expected the name of an object (one of \"can\", \"box\"), got \"cup\""},
      {"GraspTaskWithoutObject",
       R"([{"op": "remove", "path": "/robots/0/script"}, {"op": "add", "path": "/robots/0/grasp", "value": {}}])",
       "/robots/0/grasp", "missing required key \"object\""},
      {"GraspTaskUnknownKey",
       R"([{"op": "remove", "path": "/robots/0/script"},
           {"op": "add", "path": "/robots/0/grasp", "value": {"object": "can", "lift_m": 0.1}}])",
       "/robots/0/grasp/lift_m", "unknown key \"lift_m\"; allowed keys: object, carry_to, give_to, take_from, height_fraction, "
       "min_approach_alignment"},
      {"GraspHeightBeyondTheObject",
       R"([{"op": "remove", "path": "/robots/0/script"},
           {"op": "add", "path": "/robots/0/grasp", "value": {"object": "can", "height_fraction": 0.7}}])",
       "/robots/0/grasp/height_fraction",
       "expected a number in [-0.5, 0.5] (from the bottom (-0.5) to the top (0.5) of the object), got 0.7"},
      {"GraspTaskApproachAlignmentBeyondOne",
       R"([{"op": "remove", "path": "/robots/0/script"},
           {"op": "add", "path": "/robots/0/grasp", "value": {"object": "can", "min_approach_alignment": 1.5}}])",
       "/robots/0/grasp/min_approach_alignment", "expected a number in [-1, 0.9], got 1.5"},
      {"RobotWithScriptAndGrasp", R"([{"op": "add", "path": "/robots/0/grasp", "value": {"object": "can"}}])",
       "/robots/0/grasp", "expected either \"script\" or \"grasp\" for a robot, got both"},
      {"NegativeSuccessLift", R"([{"op": "add", "path": "/success", "value": {"lift_m": -0.1}}])",
       "/success/lift_m", "expected a number >= 0, got -0.1"},
      {"UnknownSuccessKey", R"([{"op": "add", "path": "/success", "value": {"height_m": 0.1}}])",
       "/success/height_m", "unknown key \"height_m\"; allowed keys: lift_m, goal_tolerance_m"},

      // Tracker settings: every key names a member of perception/tracker_config.hpp. Long key
      // lists: only their beginning is compared.
      {"UnknownTrackerKey", R"([{"op": "add", "path": "/tracker", "value": {"thor": {}}}])", "/tracker/thor",
       "unknown key \"thor\"; allowed keys: thor_gicp, particle, detection, obstacles, self_filter"},
      {"NegativeSelfFilterPadding",
       R"([{"op": "add", "path": "/tracker", "value": {"self_filter": {"padding_m": -0.01}}}])",
       "/tracker/self_filter/padding_m", "expected a number >= 0, got -0.01"},
      {"SelfFilterEnabledNotABoolean",
       R"([{"op": "add", "path": "/tracker", "value": {"self_filter": {"enabled": 1}}}])",
       "/tracker/self_filter/enabled", "expected a boolean, got a number"},
      {"TrackerNotAnObject", R"([{"op": "add", "path": "/tracker", "value": [1]}])", "/tracker",
       "expected an object, got an array"},
      {"UnknownThorKey", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"thor": {"ltm_size": 5}}}}])",
       "/tracker/thor_gicp/thor/ltm_size", "unknown key \"ltm_size\"; allowed keys: lower_bound_l, min_lower_bound, ",
       true},
      {"UnknownThorGicpKey", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"leaf_m": 0.005}}}])",
       "/tracker/thor_gicp/leaf_m", "unknown key \"leaf_m\"; allowed keys: voxel_leaf_m, template_margin_m, ", true},
      {"ZeroLtmSlots", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"thor": {"lt_capacity": 0}}}}])",
       "/tracker/thor_gicp/thor/lt_capacity", "expected an integer in [1, 64], got 0"},
      {"FractionalStmSlots",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"thor": {"st_capacity": 2.5}}}}])",
       "/tracker/thor_gicp/thor/st_capacity", "expected an integer in [1, 64], got 2.5"},
      {"ZeroUpdateInterval",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"thor": {"st_update_interval_frames": 0}}}}])",
       "/tracker/thor_gicp/thor/st_update_interval_frames", "expected an integer in [1, 1000000], got 0"},
      {"LowerBoundAboveOne",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"thor": {"lower_bound_l": 1.5}}}}])",
       "/tracker/thor_gicp/thor/lower_bound_l", "expected a number in [0, 1], got 1.5"},
      {"DynamicBoundNotABoolean",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"thor": {"dynamic_lower_bound": "yes"}}}}])",
       "/tracker/thor_gicp/thor/dynamic_lower_bound", "expected a boolean, got a string"},
      {"NegativeVoxelLeaf", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"voxel_leaf_m": -0.005}}}])",
       "/tracker/thor_gicp/voxel_leaf_m", "expected a number > 0, got -0.005"},
      {"VoxelLeafNotANumber", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"voxel_leaf_m": "5mm"}}}])",
       "/tracker/thor_gicp/voxel_leaf_m", "expected a number, got a string"},
      {"ZeroLostFrames", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"bad_frames_to_lost": 0}}}])",
       "/tracker/thor_gicp/bad_frames_to_lost", "expected an integer in [1, 1000000], got 0"},
      {"InflationBelowOne",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"recovery_region_inflation": 0.5}}}])",
       "/tracker/thor_gicp/recovery_region_inflation", "expected a number >= 1, got 0.5"},
      {"UnknownBackend",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"registration_backend": "icp"}}}])",
       "/tracker/thor_gicp/registration_backend", "expected one of \"fast\", \"pcl\", got \"icp\""},
      {"SearchSmallerThanTemplate",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"siamese": {"search_size_px": 32}}}}])",
       "/tracker/thor_gicp/siamese", "expected template_size_px <= search_size_px, got 64 > 32"},
      {"ScalesNotIncreasing",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"siamese": {"scales": [1.0, 0.9]}}}}])",
       "/tracker/thor_gicp/siamese/scales/1", "expected a number > 1 (the previous scale), got 0.9"},
      {"EmptyScales", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"siamese": {"scales": []}}}}])",
       "/tracker/thor_gicp/siamese/scales", "expected a non-empty array of numbers, got an empty array"},
      {"ScalesNotAnArray", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"siamese": {"scales": 1}}}}])",
       "/tracker/thor_gicp/siamese/scales", "expected an array, got a number"},
      {"NegativeDepthBand",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"mask": {"depth_band_m": -0.01}}}}])",
       "/tracker/thor_gicp/mask/depth_band_m", "expected a number > 0, got -0.01"},
      {"UnknownMaskKey", R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"mask": {"band_m": 0.01}}}}])",
       "/tracker/thor_gicp/mask/band_m", "unknown key \"band_m\"; allowed keys: depth_band_m, occluder_margin_m, ",
       true},
      {"ZeroCorrespondenceDistance",
       R"([{"op": "add", "path": "/tracker",
            "value": {"thor_gicp": {"registration": {"max_correspondence_distance_m": 0}}}}])",
       "/tracker/thor_gicp/registration/max_correspondence_distance_m", "expected a number > 0, got 0"},
      {"PairBothWaysNotABoolean",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"registration": {"pair_both_ways": 1}}}}])",
       "/tracker/thor_gicp/registration/pair_both_ways", "expected a boolean, got a number"},
      {"TooFewCovarianceNeighbours",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"registration": {"covariance_neighbors": 2}}}}])",
       "/tracker/thor_gicp/registration/covariance_neighbors", "expected an integer in [3, 100], got 2"},
      {"ZeroFeatureCell",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"features": {"cell_size_px": 0}}}}])",
       "/tracker/thor_gicp/features/cell_size_px", "expected an integer in [1, 64], got 0"},
      {"InitialParticlesAboveMax",
       R"([{"op": "add", "path": "/tracker", "value": {"particle": {"initial_particles": 600}}}])", "/tracker/particle",
       "expected initial_particles <= max_particles, got 600 > 500"},
      {"KldDeltaOne", R"([{"op": "add", "path": "/tracker", "value": {"particle": {"kld_delta": 1}}}])",
       "/tracker/particle/kld_delta", "expected a number in (0, 1), got 1"},
      {"ZeroParticleThreads", R"([{"op": "add", "path": "/tracker", "value": {"particle": {"threads": 0}}}])",
       "/tracker/particle/threads", "expected an integer in [1, 256], got 0"},
      {"UnknownPlaneSource",
       R"([{"op": "add", "path": "/tracker", "value": {"detection": {"plane_source": "lidar"}}}])",
       "/tracker/detection/plane_source", "expected one of \"ransac\", \"known_height\", got \"lidar\""},
      {"KnownHeightWithoutTableZ",
       R"([{"op": "add", "path": "/tracker", "value": {"detection": {"plane_source": "known_height"}}}])",
       "/tracker/detection", "expected \"table_z_m\" with plane_source \"known_height\""},
      {"NegativeRansacSeed", R"([{"op": "add", "path": "/tracker", "value": {"detection": {"ransac_seed": -1}}}])",
       "/tracker/detection/ransac_seed", "expected a non-negative integer, got -1"},
      {"RandomTrackerValueInvalid",
       R"([{"op": "add", "path": "/tracker", "value": {"thor_gicp": {"voxel_leaf_m": 0.005}}},
           {"op": "add", "path": "/random",
            "value": {"/tracker/thor_gicp/voxel_leaf_m": {"uniform": [-0.01, -0.005]}}}])",
       "/tracker/thor_gicp/voxel_leaf_m", "expected a number > 0, got -", true},

      // Random ranges.
      {"RandomPointerToNothing",
       R"([{"op": "add", "path": "/random", "value": {"/objects/5/mass_kg": {"uniform": [0.1, 0.2]}}}])",
       "/random/~1objects~15~1mass_kg",
       "expected a pointer to a value of the scene, but nothing is at /objects/5/mass_kg"},
      {"RandomPointerToString",
       R"([{"op": "add", "path": "/random", "value": {"/objects/0/name": {"uniform": [0.1, 0.2]}}}])",
       "/random/~1objects~10~1name",
       "expected a pointer to a number or an array of numbers in the scene, but /objects/0/name holds a string"},
      {"RandomKeyNotAPointer",
       R"([{"op": "add", "path": "/random", "value": {"objects/0/mass_kg": {"uniform": [0.1, 0.2]}}}])",
       "/random/objects~10~1mass_kg",
       "expected a JSON pointer such as \"/objects/0/mass_kg\" as the key, got \"objects/0/mass_kg\""},
      {"RandomLoAboveHi",
       R"([{"op": "add", "path": "/random", "value": {"/objects/0/mass_kg": {"uniform": [0.3, 0.2]}}}])",
       "/random/~1objects~10~1mass_kg/uniform", "expected lo <= hi, got lo 0.3 > hi 0.2"},
      {"RandomArrayBoundsWrongLength",
       R"([{"op": "add", "path": "/random", "value": {"/objects/0/pose/position": {"add_uniform": [[0, 0], [1, 1]]}}}])",
       "/random/~1objects~10~1pose~1position/add_uniform/0",
       "expected 3 numbers (like /objects/0/pose/position), got 2"},
      {"OnTableBelowTheTable",
       R"([{"op": "replace", "path": "/objects/0/pose", "value": {"position": [0.5, 0, -0.01], "on_table": true}}])",
       "/objects/0/pose/position",
       "expected the lowest point's height above the table top (>= 0, \"on_table\": true), got -0.01"},
      {"RandomUnknownMode",
       R"([{"op": "add", "path": "/random", "value": {"/objects/0/mass_kg": {"normal": [0.3, 0.1]}}}])",
       "/random/~1objects~10~1mass_kg/normal", "unknown key \"normal\"; allowed keys: uniform, add_uniform, choice, count"},
      {"RandomCountOfANumber",
       R"([{"op": "add", "path": "/random", "value": {"/objects/0/mass_kg": {"count": [0, 1]}}}])",
       "/random/~1objects~10~1mass_kg",
       "expected a pointer to an array for \"count\", but /objects/0/mass_kg holds a number"},
      {"RandomCountAboveTheArraysLength",
       R"([{"op": "add", "path": "/random", "value": {"/objects": {"count": [1, 3]}}}])",
       "/random/~1objects/count/1", "expected an integer in [0, 2], got 3"},
      {"RandomCountLoAboveHi",
       R"([{"op": "add", "path": "/random", "value": {"/objects": {"count": [2, 1]}}}])",
       "/random/~1objects/count", "expected lo <= hi, got lo 2 > hi 1"},
      {"RandomChoiceOfNothing",
       R"([{"op": "add", "path": "/random", "value": {"/objects/1/shape": {"choice": []}}}])",
       "/random/~1objects~11~1shape/choice", "expected a non-empty array of values to choose from"},
      {"RandomCountOfNoObjects",
       R"([{"op": "add", "path": "/random", "value": {"/objects": {"count": [0, 0]}}}])",
       "/objects", "expected at least one object, got an empty array (value drawn by /random/~1objects with seed 1)"},
      {"RandomSampledValueInvalid",
       R"([{"op": "add", "path": "/random", "value": {"/objects/0/mass_kg": {"uniform": [-1.0, -0.5]}}}])",
       "/objects/0/mass_kg", "expected a number > 0, got -", true},

      // Text that is not JSON, or JSON that hides a mistake.
      {"MalformedJsonTrailingComma", "", "", "expected valid JSON: parse error at line 3, column 1: syntax error while "
       "parsing object key - unexpected '}'; expected string literal", false, "{\n  \"name\": \"x\",\n}\n"},
      {"MalformedJsonTruncated", "", "", "expected valid JSON: parse error at line 1, column 10:", true,
       "{\"name\": "},
      {"NumberOverflow", "", "", "expected valid JSON: number overflow parsing '1e999' at line 2, column 17", false,
       "{\n  \"duration_s\": 1e999\n}"},
      {"DuplicateKey", "", "/objects/0/mass_kg", "duplicate key \"mass_kg\" in this object", false,
       R"({"objects": [{"name": "a", "mass_kg": 1, "mass_kg": 2}]})"},
      {"RootNotAnObject", "", "", "expected an object, got an array", false, "[1, 2]"},
  };
}

class BadSceneTest : public SceneFiles, public ::testing::WithParamInterface<BadScene> {};

TEST_P(BadSceneTest, FailsAtPointerWithMessage) {
  const BadScene& bad = GetParam();
  const std::string text = bad.text.empty() ? base().patch(json::parse(bad.patch)).dump(2) : bad.text;

  // The expected message with the scene's folders filled in.
  std::string expected = bad.message;
  for (const auto& [placeholder, value] : {std::pair{std::string("{dir}"), dir_.path().string()},
                                           std::pair{std::string("{parent}"), dir_.path().parent_path().string()}}) {
    for (std::size_t at = expected.find(placeholder); at != std::string::npos; at = expected.find(placeholder)) {
      expected.replace(at, placeholder.size(), value);
    }
  }

  try {
    parse_scene(text, scene_file(), std::nullopt, Randomize::Yes);  // sampled values are validated too
    FAIL() << "parsed without error:\n" << text;
  } catch (const SceneError& error) {
    EXPECT_EQ(error.pointer(), bad.pointer) << error.what();
    if (bad.prefix) {
      EXPECT_EQ(error.message().substr(0, expected.size()), expected) << error.what();
    } else {
      EXPECT_EQ(error.message(), expected) << error.what();
    }
    EXPECT_EQ(error.file(), scene_file());
    EXPECT_EQ(std::string(error.what()),
              scene_file().string() + ": " + (bad.pointer.empty() ? "/" : bad.pointer) + ": " + error.message());
  }
}

INSTANTIATE_TEST_SUITE_P(Table, BadSceneTest, ::testing::ValuesIn(bad_scenes()),
                         [](const ::testing::TestParamInfo<BadScene>& info) { return info.param.name; });

// ---- Valid scenes ----

/// R = Rz(yaw) Ry(pitch) Rx(roll) written out by hand (independent of the loader's AngleAxis).
Eigen::Matrix3d rpy_matrix(double roll_rad, double pitch_rad, double yaw_rad) {
  const double cr = std::cos(roll_rad), sr = std::sin(roll_rad);
  const double cp = std::cos(pitch_rad), sp = std::sin(pitch_rad);
  const double cy = std::cos(yaw_rad), sy = std::sin(yaw_rad);
  Eigen::Matrix3d Rx, Ry, Rz;
  Rx << 1, 0, 0, 0, cr, -sr, 0, sr, cr;
  Ry << cp, 0, sp, 0, 1, 0, -sp, 0, cp;
  Rz << cy, -sy, 0, sy, cy, 0, 0, 0, 1;
  return Rz * Ry * Rx;
}

constexpr double kDeg = std::numbers::pi / 180.0;

TEST_F(SceneFiles, BaseSceneParsesWithDefaults) {
  const Scene scene = parse(base());
  EXPECT_EQ(scene.name, "base");
  EXPECT_EQ(scene.file, scene_file());
  EXPECT_DOUBLE_EQ(scene.duration_s, 5.0);
  EXPECT_EQ(scene.seed, 1u);

  // Defaults of absent sections come from the structs.
  EXPECT_DOUBLE_EQ(scene.physics.dt_s, 1.0 / 240.0);
  EXPECT_EQ(scene.physics.solver_iterations, 50);
  EXPECT_DOUBLE_EQ(scene.physics.gravity_mps2.z(), -9.81);
  EXPECT_DOUBLE_EQ(scene.table.top_z_m, 0.0);
  EXPECT_DOUBLE_EQ(scene.table.floor_z_m, -0.75);

  // Objects: given values and defaults.
  ASSERT_EQ(scene.objects.size(), 2u);
  const ObjectSpec& can = scene.objects[0];
  EXPECT_EQ(can.shape.kind, ShapeSpec::Kind::Cylinder);
  EXPECT_DOUBLE_EQ(can.shape.radius_m, 0.037);
  EXPECT_DOUBLE_EQ(can.shape.height_m, 0.23);
  EXPECT_DOUBLE_EQ(can.mass_kg, 0.2);
  EXPECT_DOUBLE_EQ(can.friction, 0.5);
  EXPECT_DOUBLE_EQ(can.restitution, 0.0);
  EXPECT_EQ(can.surface, Surface::Matte);
  EXPECT_TRUE(can.T_world_object.linear().isIdentity(1e-12));
  EXPECT_TRUE(can.T_world_object.translation().isApprox(Eigen::Vector3d(0.5, 0.0, 0.115)));
  EXPECT_EQ(scene.objects[1].shape.kind, ShapeSpec::Kind::Mesh);
  EXPECT_EQ(scene.objects[1].shape.mesh_file, dir_.path() / "can.obj");
  EXPECT_DOUBLE_EQ(scene.objects[1].shape.mesh_scale, 1.0);

  // Robot: default torques sized to the arm, gripper width carried through the script.
  ASSERT_EQ(scene.robots.size(), 1u);
  const RobotSpec& panda = scene.robots[0];
  EXPECT_EQ(panda.urdf_file, dir_.path() / "robot.urdf");
  EXPECT_TRUE(panda.T_world_base.isApprox(Eigen::Isometry3d::Identity()));
  EXPECT_EQ(panda.q_home_rad, (std::vector<double>{0, -0.785, 0, -2.356, 0, 1.571, 0.785}));
  EXPECT_EQ(panda.motor_max_torque_nm, (std::vector<double>{12, 12, 12, 12, 4, 4, 4}));
  EXPECT_DOUBLE_EQ(panda.gripper_width_home_m, 0.08);
  EXPECT_DOUBLE_EQ(panda.grip_force_n, 30.0);
  ASSERT_EQ(scene.tasks.size(), 1u);
  const std::vector<JointKeyframe>& script = scene.tasks[0].script;
  ASSERT_EQ(script.size(), 2u);
  EXPECT_DOUBLE_EQ(script[0].gripper_width_m, 0.08);
  EXPECT_DOUBLE_EQ(script[1].gripper_width_m, 0.02);
  EXPECT_DOUBLE_EQ(script[1].q_rad[0], 0.1);

  // Camera defaults.
  ASSERT_EQ(scene.cameras.size(), 1u);
  EXPECT_DOUBLE_EQ(scene.cameras[0].rate_hz, 30.0);
  EXPECT_FALSE(scene.cameras[0].noise.enabled);
  EXPECT_DOUBLE_EQ(scene.cameras[0].model.min_range_m, 0.1);

  // Perturbations: names (given and default), triggers, type names, lookups.
  ASSERT_EQ(scene.perturbations.size(), 2u);
  EXPECT_EQ(scene.perturbations[0].name, "push1");
  EXPECT_EQ(scene.perturbations[0].type_name(), "push_object");
  EXPECT_EQ(scene.perturbations[0].trigger.kind, Trigger::Kind::AtTime);
  EXPECT_DOUBLE_EQ(scene.perturbations[0].trigger.at_s, 2.0);
  const auto& push = std::get<PushObject>(scene.perturbations[0].action);
  EXPECT_EQ(push.object, "can");
  EXPECT_DOUBLE_EQ(push.distance_m, 0.1);
  EXPECT_EQ(scene.perturbations[1].name, "occluder1");
  EXPECT_EQ(scene.perturbations[1].type_name(), "occluder");
  EXPECT_EQ(scene.perturbations[1].trigger.kind, Trigger::Kind::After);
  EXPECT_EQ(scene.perturbations[1].trigger.after, "push1");
  const auto& occluder = std::get<Occluder>(scene.perturbations[1].action);
  EXPECT_EQ(occluder.shape.kind, ShapeSpec::Kind::Box);
  EXPECT_TRUE(occluder.shape.size_m.isApprox(Eigen::Vector3d(0.08, 0.02, 0.08)));
  ASSERT_EQ(occluder.waypoints_m.size(), 2u);
  EXPECT_TRUE(occluder.waypoints_m[1].isApprox(Eigen::Vector3d(0.5, -0.3, 0.2)));
  EXPECT_EQ(scene.find_object("box"), std::optional<std::size_t>(1));
  EXPECT_EQ(scene.find_object("nothing"), std::nullopt);
  EXPECT_EQ(scene.find_robot("panda"), std::optional<std::size_t>(0));
  EXPECT_EQ(scene.camera_with_role(CameraSpec::Role::Tracking), &scene.cameras[0]);
  EXPECT_EQ(scene.camera_with_role(CameraSpec::Role::Overview), nullptr);
}

TEST_F(SceneFiles, ARobotDescriptionWithoutArmJointsFailsAtItsUrdf) {
  // The loader reads the URDF as the simulator will: one that loads but has no revolute joint is
  // an error at /robots/0/urdf naming the file, before anything is built (exit code 2, not 1).
  dir_.write("frame.urdf", R"(<?xml version="1.0"?><robot name="frame"><link name="base"/></robot>)");
  json document = base();
  document["robots"][0]["urdf"] = "frame.urdf";
  try {
    parse(document);
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    EXPECT_EQ(e.pointer(), "/robots/0/urdf");
    EXPECT_NE(e.message().find("expected a usable robot description"), std::string::npos) << e.message();
    EXPECT_NE(e.message().find("frame.urdf: the robot has no revolute joints"), std::string::npos) << e.message();
  }
}

// Robot descriptions as users bring them: what the controllers cannot use is refused at the robot's
// urdf key, naming the file and what is wrong.
SceneError robot_error(const std::function<Scene()>& parse_it) {
  try {
    parse_it();
  } catch (const SceneError& e) {
    return e;
  }
  ADD_FAILURE() << "expected a SceneError";
  return SceneError("", "", "");
}

TEST_F(SceneFiles, AnUnknownTcpLinkFailsAtTheUrdf) {
  json document = base();
  document["robots"][0]["tcp_link"] = "no_such_link";
  const SceneError e = robot_error([&] { return parse(document); });
  EXPECT_EQ(e.pointer(), "/robots/0/urdf");
  EXPECT_NE(e.message().find("robot.urdf: no link named 'no_such_link' for the TCP (tcp_link)"), std::string::npos) << e.message();
}

TEST_F(SceneFiles, AGraspingRobotWithoutFingersFailsAtItsUrdf) {
  dir_.write("arm.urdf", R"(<?xml version="1.0"?><robot name="arm"><link name="base"/><link name="l1"/><link name="panda_hand_tcp"/>
    <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>
    <joint name="t" type="fixed"><parent link="l1"/><child link="panda_hand_tcp"/></joint></robot>)");
  json document = base();
  document["robots"][0]["urdf"] = "arm.urdf";
  document["robots"][0]["q_home_rad"] = {0.0};
  document["robots"][0].erase("script");
  EXPECT_NO_THROW(parse(document)) << "a scripted arm needs no gripper";
  document["robots"][0]["grasp"] = {{"object", "can"}};
  const SceneError e = robot_error([&] { return parse(document); });
  EXPECT_EQ(e.pointer(), "/robots/0/urdf");
  EXPECT_NE(e.message().find("arm.urdf: no finger joints"), std::string::npos) << e.message();
}

TEST_F(SceneFiles, AnUnreadableCollisionMeshFailsAtTheUrdf) {
  dir_.write("broken.obj", "this is not a mesh\n");
  std::string urdf = kTinyUrdf;
  urdf.replace(urdf.find(R"(<link name="panda_link0"/>)"), std::string(R"(<link name="panda_link0"/>)").size(),
               R"(<link name="panda_link0"><collision><geometry><mesh filename="broken.obj"/></geometry></collision></link>)");
  dir_.write("robot.urdf", urdf);
  const SceneError e = robot_error([&] { return parse(base()); });
  EXPECT_EQ(e.pointer(), "/robots/0/urdf");
  EXPECT_NE(e.message().find("broken.obj"), std::string::npos) << e.message();
}

TEST_F(SceneFiles, AVisualMeshWhoseTextureIsMissingFailsAtTheUrdf) {
  dir_.write("painted.mtl", "newmtl paint\nKd 1 1 1\nmap_Kd missing.png\n");
  dir_.write("painted.obj", "mtllib painted.mtl\nusemtl paint\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  std::string urdf = kTinyUrdf;
  urdf.replace(urdf.find(R"(<link name="panda_link0"/>)"), std::string(R"(<link name="panda_link0"/>)").size(),
               R"(<link name="panda_link0"><visual><geometry><mesh filename="painted.obj" scale="0.01 0.01 0.01"/></geometry></visual></link>)");
  dir_.write("robot.urdf", urdf);
  const SceneError e = robot_error([&] { return parse(base()); });
  EXPECT_EQ(e.pointer(), "/robots/0/urdf");
  EXPECT_NE(e.message().find("missing.png not found"), std::string::npos) << e.message();
}

TEST_F(SceneFiles, PackagePathsMustBeFolders) {
  json document = base();
  document["robots"][0]["package_paths"] = {"."};
  EXPECT_EQ(parse(document).robots[0].package_paths.size(), 1u);
  document["robots"][0]["package_paths"] = {"nowhere"};
  const SceneError e = robot_error([&] { return parse(document); });
  EXPECT_EQ(e.pointer(), "/robots/0/package_paths/0");
  EXPECT_NE(e.message().find("expected an existing folder"), std::string::npos) << e.message();
}

TEST_F(SceneFiles, ZeroFrictionIsAllowed) {
  json document = base();
  document["objects"][0]["friction"] = 0.0;
  EXPECT_DOUBLE_EQ(parse(document).objects[0].friction, 0.0);
}

TEST_F(SceneFiles, GraspSettingsDefaultToTheControllersStructs) {
  const Scene scene = parse(base());
  const grasp::GraspConfig defaults;
  EXPECT_FALSE(scene.tasks[0].grasp.has_value());
  EXPECT_EQ(scene.grasp.observer.candidates, defaults.observer.candidates);
  EXPECT_EQ(scene.grasp.observer.candidates, 10);
  EXPECT_DOUBLE_EQ(scene.grasp.observer.alpha_ticks, 40.0);
  EXPECT_DOUBLE_EQ(scene.grasp.motion.tau_rad, defaults.motion.tau_rad);
  EXPECT_DOUBLE_EQ(scene.grasp.control_rate_hz, 120.0);
  EXPECT_EQ(scene.grasp.ik.iterations, defaults.ik.iterations);
  EXPECT_DOUBLE_EQ(scene.success.lift_m, 0.10);
}

TEST_F(SceneFiles, GraspSettingsFromJsonReachTheScene) {
  json document = base();
  document["robots"][0].erase("script");
  document["robots"][0]["grasp"] = {{"object", "box"}, {"min_approach_alignment", 0.6}};
  document["grasp"] = json::parse(R"({
    "control_rate_hz": 60, "lift_m": 0.15, "gripper_open_m": 0.07, "gripper_closed_m": 0.01, "max_retries": 3,
    "carry_turn_rate_rad_s": 0.5, "symmetry_tolerance_m": 0.0, "carry_turn_tolerance_rad": 0.1,
    "release_gap_m": 0.02, "switch_posture_rad": 0.5, "posture_window_m": 0.0,
    "pregrasp_speed_mps": 0.05, "carry_plan_s": 0.1, "carry_replans": 0,
    "blind_final_approach_s": 0.0, "still_window_s": 0.25, "verify_by_grip_when_lost": false, "carried_motion_m": 0.05,
    "observer": {"candidates": 4, "alpha_ticks": 20, "lambda_random": 5, "margin_hand_m": -0.001,
                 "reseed_age_ticks": 100, "reseed_infeasible_ticks": 1, "min_approach_down": 0.5},
    "motion": {"tau_rad": 0.03, "speed_radps": 0.4, "margin_table_m": 0.0},
    "ik": {"iterations": 5, "orientation_weight_m": 0.1}
  })");
  document["success"] = {{"lift_m", 0.05}};
  const Scene scene = parse(document);

  // The task names the object; given settings are taken, the others keep their defaults.
  ASSERT_TRUE(scene.tasks[0].grasp.has_value());
  EXPECT_EQ(scene.tasks[0].grasp->object, "box");
  EXPECT_EQ(scene.tasks[0].grasp->min_approach_alignment, 0.6);
  EXPECT_TRUE(scene.tasks[0].script.empty());
  const grasp::GraspConfig defaults;
  EXPECT_DOUBLE_EQ(scene.grasp.control_rate_hz, 60.0);
  EXPECT_DOUBLE_EQ(scene.grasp.lift_m, 0.15);
  EXPECT_DOUBLE_EQ(scene.grasp.gripper_open_m, 0.07);
  EXPECT_DOUBLE_EQ(scene.grasp.gripper_closed_m, 0.01);
  EXPECT_EQ(scene.grasp.max_retries, 3);
  EXPECT_DOUBLE_EQ(scene.grasp.carry_turn_rate_rad_s, 0.5);
  EXPECT_DOUBLE_EQ(scene.grasp.symmetry_tolerance_m, 0.0);
  EXPECT_DOUBLE_EQ(scene.grasp.carry_turn_tolerance_rad, 0.1);
  EXPECT_DOUBLE_EQ(scene.grasp.release_gap_m, 0.02);
  EXPECT_DOUBLE_EQ(scene.grasp.switch_posture_rad, 0.5);
  EXPECT_DOUBLE_EQ(scene.grasp.posture_window_m, 0.0);
  EXPECT_DOUBLE_EQ(scene.grasp.pregrasp_speed_mps, 0.05);
  EXPECT_DOUBLE_EQ(scene.grasp.carry_plan_s, 0.1);
  EXPECT_EQ(scene.grasp.carry_replans, 0);
  EXPECT_FALSE(scene.grasp.verify_by_grip_when_lost);
  EXPECT_DOUBLE_EQ(scene.grasp.carried_motion_m, 0.05);
  EXPECT_TRUE(defaults.verify_by_grip_when_lost);
  EXPECT_DOUBLE_EQ(scene.grasp.carry_tolerance_m, defaults.carry_tolerance_m);
  EXPECT_DOUBLE_EQ(scene.grasp.pregrasp_distance_m, defaults.pregrasp_distance_m);
  EXPECT_EQ(scene.grasp.observer.candidates, 4);
  EXPECT_DOUBLE_EQ(scene.grasp.observer.alpha_ticks, 20.0);
  EXPECT_DOUBLE_EQ(scene.grasp.observer.lambda_random, 5.0);
  EXPECT_DOUBLE_EQ(scene.grasp.observer.margin_hand_m, -0.001);
  EXPECT_EQ(scene.grasp.observer.reseed_age_ticks, 100);
  EXPECT_EQ(scene.grasp.observer.reseed_infeasible_ticks, 1);
  EXPECT_DOUBLE_EQ(scene.grasp.blind_final_approach_s, 0.0);
  EXPECT_DOUBLE_EQ(scene.grasp.still_window_s, 0.25);
  EXPECT_DOUBLE_EQ(scene.grasp.observer.min_approach_down, 0.5);
  EXPECT_DOUBLE_EQ(scene.grasp.observer.lambda_position, defaults.observer.lambda_position);
  EXPECT_DOUBLE_EQ(scene.grasp.motion.tau_rad, 0.03);
  EXPECT_DOUBLE_EQ(scene.grasp.motion.speed_radps, 0.4);
  EXPECT_DOUBLE_EQ(scene.grasp.motion.margin_table_m, 0.0);
  EXPECT_DOUBLE_EQ(scene.grasp.motion.arrived_rad, defaults.motion.arrived_rad);
  EXPECT_EQ(scene.grasp.ik.iterations, 5);
  EXPECT_DOUBLE_EQ(scene.grasp.ik.orientation_weight_m, 0.1);
  EXPECT_DOUBLE_EQ(scene.grasp.ik.damping, defaults.ik.damping);
  EXPECT_DOUBLE_EQ(scene.success.lift_m, 0.05);
}

TEST_F(SceneFiles, TrackerSettingsDefaultToTheStructs) {
  const Scene scene = parse(base());
  const perception::TrackerConfig defaults;
  EXPECT_EQ(scene.tracker.thor_gicp.thor.lt_capacity, 5);
  EXPECT_EQ(scene.tracker.thor_gicp.thor.st_capacity, 5);
  EXPECT_EQ(scene.tracker.thor_gicp.thor.st_update_interval_frames, 10);
  EXPECT_DOUBLE_EQ(scene.tracker.thor_gicp.voxel_leaf_m, 0.005);
  EXPECT_EQ(scene.tracker.thor_gicp.registration_backend, perception::RegistrationBackend::Fast);
  EXPECT_EQ(scene.tracker.thor_gicp.siamese.scales, defaults.thor_gicp.siamese.scales);
  EXPECT_EQ(scene.tracker.particle.max_particles, defaults.particle.max_particles);
  EXPECT_EQ(scene.tracker.detection.plane_source, perception::TablePlaneSource::Ransac);
  EXPECT_FALSE(scene.tracker.detection.table_z_m.has_value());
}

TEST_F(SceneFiles, TrackerSettingsFromJsonReachTheScene) {
  json document = base();
  document["tracker"] = json::parse(R"({
    "thor_gicp": {
      "voxel_leaf_m": 0.004, "registration_backend": "pcl", "bad_frames_to_lost": 8,
      "complete_back_half_turn": false, "unchecked_turn_eigenvalue": 0.0,
      "thor": {"lt_capacity": 3, "st_capacity": 4, "st_update_interval_frames": 7, "lower_bound_l": 0.8,
               "dynamic_lower_bound": false},
      "siamese": {"scales": [0.95, 1.0, 1.05], "search_size_px": 160, "window_influence": 0.3},
      "features": {"cell_size_px": 8},
      "mask": {"depth_band_m": 0.02, "use_colour": false, "colour_bins": 8},
      "registration": {"max_iterations": 20, "max_correspondence_distance_m": 0.015, "pair_both_ways": true}
    },
    "particle": {"max_particles": 800, "threads": 1},
    "detection": {"plane_source": "known_height", "table_z_m": 0.0, "ransac_seed": 7}
  })");
  const Scene scene = parse(document);

  // Given values are taken, the others keep their defaults.
  const perception::TrackerConfig defaults;
  const perception::ThorGicpConfig& thor_gicp = scene.tracker.thor_gicp;
  EXPECT_DOUBLE_EQ(thor_gicp.voxel_leaf_m, 0.004);
  EXPECT_EQ(thor_gicp.registration_backend, perception::RegistrationBackend::Pcl);
  EXPECT_EQ(thor_gicp.bad_frames_to_lost, 8);
  EXPECT_FALSE(thor_gicp.complete_back_half_turn);
  EXPECT_DOUBLE_EQ(thor_gicp.unchecked_turn_eigenvalue, 0.0);
  EXPECT_DOUBLE_EQ(thor_gicp.max_rmse_m, defaults.thor_gicp.max_rmse_m);
  EXPECT_EQ(thor_gicp.thor.st_capacity, 4);
  EXPECT_DOUBLE_EQ(thor_gicp.thor.lower_bound_l, 0.8);
  EXPECT_FALSE(thor_gicp.thor.dynamic_lower_bound);
  EXPECT_DOUBLE_EQ(thor_gicp.thor.min_lower_bound, defaults.thor_gicp.thor.min_lower_bound);
  EXPECT_EQ(thor_gicp.siamese.scales, (std::vector<double>{0.95, 1.0, 1.05}));
  EXPECT_EQ(thor_gicp.siamese.search_size_px, 160);
  EXPECT_EQ(thor_gicp.siamese.template_size_px, defaults.thor_gicp.siamese.template_size_px);
  EXPECT_DOUBLE_EQ(thor_gicp.siamese.window_influence, 0.3);
  EXPECT_EQ(thor_gicp.features.cell_size_px, 8);
  EXPECT_DOUBLE_EQ(thor_gicp.mask.depth_band_m, 0.02);
  EXPECT_FALSE(thor_gicp.mask.use_colour);
  EXPECT_EQ(thor_gicp.mask.colour_bins, 8);
  EXPECT_EQ(thor_gicp.registration.max_iterations, 20);
  EXPECT_DOUBLE_EQ(thor_gicp.registration.max_correspondence_distance_m, 0.015);
  EXPECT_TRUE(thor_gicp.registration.pair_both_ways);
  EXPECT_FALSE(defaults.thor_gicp.registration.pair_both_ways);
  EXPECT_EQ(scene.tracker.particle.max_particles, 800);
  EXPECT_EQ(scene.tracker.particle.threads, 1);
  EXPECT_EQ(scene.tracker.particle.initial_particles, defaults.particle.initial_particles);
  EXPECT_EQ(scene.tracker.detection.plane_source, perception::TablePlaneSource::KnownHeight);
  ASSERT_TRUE(scene.tracker.detection.table_z_m.has_value());
  EXPECT_DOUBLE_EQ(*scene.tracker.detection.table_z_m, 0.0);
  EXPECT_EQ(scene.tracker.detection.ransac_seed, 7u);

  // The memory built from these settings has 3 LTM and 4 STM slots and offers every 7th frame.
  perception::ThorMemory memory(thor_gicp.thor);
  memory.initialize(cv::Mat(4, 4, CV_32FC3, cv::Scalar(0.1f, 0.2f, 0.3f)));
  EXPECT_EQ(memory.long_term().size(), 3u);
  EXPECT_EQ(memory.short_term().size(), 4u);
  for (int frame = 1; frame < 7; ++frame) EXPECT_FALSE(memory.tick()) << "frame " << frame;
  EXPECT_TRUE(memory.tick());
}

TEST_F(SceneFiles, OnTablePutsTheLowestPointThatHighAboveTheTableTop) {
  json document = base();
  document["table"] = {{"top_z_m", 0.02}};
  document["objects"][0]["pose"] = {{"position", {0.5, 0.0, 0.01}}, {"rpy_deg", {90, 0, 30}}, {"on_table", true}};
  document["perturbations"] = json::array();
  document["perturbations"].push_back({{"type", "move_object"}, {"at_s", 1.0}, {"object", "can"},
                                       {"goal", {{"position", {0.4, 0.1, 0.0}}, {"on_table", true}}}});
  const Scene scene = parse(document);
  // The can lying (its axis horizontal) reaches down by its radius; standing, by half its height.
  EXPECT_NEAR(scene.objects[0].T_world_object.translation().z(), 0.02 + 0.01 + 0.037, 1e-12);
  EXPECT_NEAR(scene.objects[0].T_world_object.translation().x(), 0.5, 1e-12);
  const auto& move = std::get<physics::MoveObject>(scene.perturbations[0].action);
  EXPECT_NEAR(move.T_world_goal.translation().z(), 0.02 + 0.115, 1e-12);
  // Without on_table the z is the body frame's, as written.
  document["objects"][0]["pose"].erase("on_table");
  EXPECT_NEAR(parse(document).objects[0].T_world_object.translation().z(), 0.01, 1e-12);
}

TEST_F(SceneFiles, RollPitchYawIsRzRyRxInDegrees) {
  json document = base();
  document["objects"][0]["pose"]["rpy_deg"] = {30.0, 20.0, 10.0};
  document["robots"][0]["base"] = {{"position", {0.1, 0.2, 0.3}}, {"rpy_deg", {0.0, 0.0, 90.0}}};
  const Scene scene = parse(document);

  // Against the hand-written product, and against what each angle should do to an axis.
  const Eigen::Matrix3d R = scene.objects[0].T_world_object.linear();
  EXPECT_TRUE(R.isApprox(rpy_matrix(30 * kDeg, 20 * kDeg, 10 * kDeg), 1e-12)) << R;
  const Eigen::Isometry3d& T_world_base = scene.robots[0].T_world_base;
  EXPECT_TRUE((T_world_base.linear() * Eigen::Vector3d::UnitX()).isApprox(Eigen::Vector3d::UnitY(), 1e-12));
  EXPECT_TRUE(T_world_base.translation().isApprox(Eigen::Vector3d(0.1, 0.2, 0.3)));
  EXPECT_TRUE((T_world_base * Eigen::Vector3d(1, 0, 0)).isApprox(Eigen::Vector3d(0.1, 1.2, 0.3), 1e-12));

  // Roll alone turns y into z; pitch alone turns z into x.
  document["objects"][0]["pose"]["rpy_deg"] = {90.0, 0.0, 0.0};
  document["objects"][1]["pose"]["rpy_deg"] = {0.0, 90.0, 0.0};
  const Scene turned = parse(document);
  EXPECT_TRUE((turned.objects[0].T_world_object.linear() * Eigen::Vector3d::UnitY())
                  .isApprox(Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_TRUE((turned.objects[1].T_world_object.linear() * Eigen::Vector3d::UnitZ())
                  .isApprox(Eigen::Vector3d::UnitX(), 1e-12));
}

TEST_F(SceneFiles, LookAtCameraSeesTargetAtPrincipalPoint) {
  const Scene scene = parse(base());
  const perception::CameraModel& camera = scene.cameras[0].model;
  const Eigen::Vector3d eye(0.5, -0.75, 0.35);
  const Eigen::Vector3d target(0.5, 0.0, 0.1);

  // The camera sits at the eye, looks along +z at the target, and world up is image up (-v).
  EXPECT_TRUE(camera.T_world_cam.translation().isApprox(eye));
  EXPECT_TRUE(camera.T_world_cam.linear().col(2).isApprox((target - eye).normalized(), 1e-12));
  const Eigen::Vector2d uv = camera.project_world(target);
  EXPECT_NEAR(uv.x(), 319.5, 1e-9);
  EXPECT_NEAR(uv.y(), 239.5, 1e-9);
  EXPECT_LT(camera.project_world(target + Eigen::Vector3d(0, 0, 0.05)).y(), 239.5);
  EXPECT_GT(camera.project_world(target + Eigen::Vector3d(0.05, 0, 0)).x(), 319.5);  // world +x is image right
  EXPECT_NEAR(camera.T_world_cam.linear().determinant(), 1.0, 1e-12);
}

TEST_F(SceneFiles, PoseCameraUsesOpticalFrame) {
  json document = base();
  document["cameras"][0].erase("look_at");
  document["cameras"][0]["pose"] = {{"position", {0.0, 0.0, 1.0}}, {"rpy_deg", {180.0, 0.0, 0.0}}};
  const Scene scene = parse(document);

  // Rolled by 180 degrees the optical axis (z) points down at the origin.
  const perception::CameraModel& camera = scene.cameras[0].model;
  EXPECT_TRUE(camera.T_world_cam.linear().col(2).isApprox(-Eigen::Vector3d::UnitZ(), 1e-12));
  EXPECT_NEAR(camera.project_world(Eigen::Vector3d::Zero()).x(), 319.5, 1e-9);
}

TEST_F(SceneFiles, FieldOfViewIntrinsics) {
  json document = base();
  document["cameras"][0]["intrinsics"] = {{"width", 640}, {"height", 480}, {"fov_y_deg", 45.0}};
  const perception::CameraIntrinsics K = parse(document).cameras[0].model.K;
  EXPECT_EQ(K.width, 640);
  EXPECT_EQ(K.height, 480);
  EXPECT_NEAR(K.fy, 240.0 / std::tan(22.5 * kDeg), 1e-9);
  EXPECT_DOUBLE_EQ(K.fx, K.fy);
  EXPECT_DOUBLE_EQ(K.cx, 319.5);
  EXPECT_DOUBLE_EQ(K.cy, 239.5);
  // The image edges are 22.5 degrees above and below the optical axis.
  EXPECT_NEAR(2.0 * std::atan(0.5 * K.height / K.fy) / kDeg, 45.0, 1e-9);
}

TEST_F(SceneFiles, EveryPerturbationTypeAndTrigger) {
  json document = base();
  document["perturbations"] = json::parse(R"([
    {"type": "push_object", "at_s": 1.0, "object": "can", "direction": [0, 2, 0], "delay_s": 0.5,
     "hand": {"shape": {"capsule": {"radius_m": 0.02, "length_m": 0.1}}, "color_rgb": [1, 0.5, 0.5]}},
    {"type": "move_object", "when": {"tcp_within_m": 0.15, "robot": "panda", "object": "box"}, "object": "box",
     "goal": {"position": [0.3, -0.2, 0.05], "rpy_deg": [0, 0, 90]}, "duration_s": 1.5},
    {"type": "displace_arm", "when": {"phase": "lift", "robot": "panda"}, "robot": "panda", "link": "panda_hand_tcp",
     "displacement_m": [0, -0.1, 0.05], "hold_s": 0},
    {"type": "drag", "at_s": 2.0, "object": "can", "grab_m": [0, 0, 0.1],
     "path": [{"t_s": 0, "position_m": [0.5, 0, 0.2]}, {"t_s": 0.5, "position_m": [0.6, 0, 0.2]}], "duration_s": 1.5},
    {"type": "drag", "at_s": 2.0, "robot": "panda", "link": "panda_link4",
     "path": [{"t_s": 0, "position_m": [0.3, 0, 0.5]}], "max_force_n": 90}
  ])");
  const Scene scene = parse(document);
  ASSERT_EQ(scene.perturbations.size(), 5u);

  // Drags: of an object with the object defaults, of a link with displace_arm's.
  const auto& drag = std::get<DragBody>(scene.perturbations[3].action);
  EXPECT_EQ(scene.perturbations[3].body(), "can");
  ASSERT_EQ(drag.path.size(), 2u);
  EXPECT_TRUE(drag.target_at(0.49).isApprox(Eigen::Vector3d(0.5, 0, 0.2)));
  EXPECT_TRUE(drag.target_at(0.5).isApprox(Eigen::Vector3d(0.6, 0, 0.2)));
  EXPECT_DOUBLE_EQ(drag.duration_s, 1.5);
  EXPECT_DOUBLE_EQ(drag.stiffness_n_per_m, 1000.0);
  EXPECT_DOUBLE_EQ(drag.max_force_n, 40.0);
  const auto& link_drag = std::get<DragBody>(scene.perturbations[4].action);
  EXPECT_EQ(scene.perturbations[4].body(), "panda/panda_link4");
  EXPECT_DOUBLE_EQ(link_drag.stiffness_n_per_m, 5000.0);
  EXPECT_DOUBLE_EQ(link_drag.max_force_n, 90.0);

  // Push: default name, direction normalized, delay, custom hand.
  const PerturbationSpec& push = scene.perturbations[0];
  EXPECT_EQ(push.name, "push_object0");
  EXPECT_DOUBLE_EQ(push.trigger.delay_s, 0.5);
  const auto& push_action = std::get<PushObject>(push.action);
  EXPECT_TRUE(push_action.direction.isApprox(Eigen::Vector3d::UnitY()));
  EXPECT_EQ(push_action.hand.shape.kind, ShapeSpec::Kind::Capsule);
  EXPECT_DOUBLE_EQ(push_action.hand.shape.height_m, 0.1);
  EXPECT_FLOAT_EQ(push_action.hand.color_rgb.y(), 0.5f);

  // Move when the TCP is near the box.
  const PerturbationSpec& move = scene.perturbations[1];
  EXPECT_EQ(move.type_name(), "move_object");
  EXPECT_EQ(move.trigger.kind, Trigger::Kind::TcpWithin);
  EXPECT_DOUBLE_EQ(move.trigger.distance_m, 0.15);
  EXPECT_EQ(move.trigger.robot, "panda");
  EXPECT_EQ(move.trigger.object, "box");
  const auto& move_action = std::get<MoveObject>(move.action);
  EXPECT_TRUE(move_action.T_world_goal.translation().isApprox(Eigen::Vector3d(0.3, -0.2, 0.05)));
  EXPECT_DOUBLE_EQ(move_action.duration_s, 1.5);

  // Displace on a controller phase.
  const PerturbationSpec& displace = scene.perturbations[2];
  EXPECT_EQ(displace.type_name(), "displace_arm");
  EXPECT_EQ(displace.trigger.kind, Trigger::Kind::Signal);   // raised by the episode
  ASSERT_EQ(scene.phase_triggers.size(), 1u);
  EXPECT_EQ(scene.phase_triggers[0].event, 2u);
  EXPECT_EQ(scene.phase_triggers[0].robot, std::optional<std::size_t>(0));
  EXPECT_EQ(scene.phase_triggers[0].phase, grasp::GraspPhase::Lift);
  const auto& displace_action = std::get<DisplaceArm>(displace.action);
  EXPECT_EQ(displace_action.link, "panda_hand_tcp");
  EXPECT_DOUBLE_EQ(displace_action.hold_s, 0.0);
  EXPECT_DOUBLE_EQ(displace_action.move_s, 1.0);
}

TEST(SceneLoad, RelativePathsResolveAgainstTheSceneFolder) {
  TempDir dir;
  dir.write("assets/robot.urdf", kTinyUrdf);
  dir.write("assets/meshes/can.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n");
  json document = json::parse(kBaseScene);
  document["robots"][0]["urdf"] = "../../assets/robot.urdf";
  document["objects"][1]["shape"]["mesh"]["file"] = "../../assets/./meshes/can.obj";
  const fs::path file = dir.write("scenes/sub/scene.json", document.dump());

  const Scene scene = load_scene(file);
  EXPECT_EQ(scene.robots[0].urdf_file, dir.path() / "assets/robot.urdf");
  EXPECT_EQ(scene.objects[1].shape.mesh_file, dir.path() / "assets/meshes/can.obj");
  EXPECT_EQ(scene.file, file);

  // Absolute paths are kept as they are.
  document["robots"][0]["urdf"] = (dir.path() / "assets/robot.urdf").string();
  EXPECT_EQ(load_scene(dir.write("elsewhere/deeper/scene.json", document.dump())).robots[0].urdf_file,
            dir.path() / "assets/robot.urdf");
}

TEST(SceneLoad, MissingSceneFileIsASceneError) {
  TempDir dir;
  const fs::path file = dir.path() / "absent.json";
  try {
    load_scene(file);
    FAIL() << "loaded a missing file";
  } catch (const SceneError& error) {
    EXPECT_EQ(error.pointer(), "");
    EXPECT_EQ(error.message(), "expected a readable scene file, but " + file.string() + " is not a regular file");
  }
}

// ---- Random ranges ----

/// The base scene with ranges on a number, on an array (added) and on a trigger time.
json random_scene() {
  json document = json::parse(kBaseScene);
  document["random"] = json::parse(R"({
    "/objects/0/mass_kg": {"uniform": [0.1, 0.3]},
    "/objects/0/pose/position": {"add_uniform": [[-0.02, -0.03, 0.0], [0.02, 0.03, 0.0]]},
    "/perturbations/0/at_s": {"add_uniform": [-0.5, 0.5]}
  })");
  return document;
}

TEST_F(SceneFiles, RandomSamplingIsDeterministicPerSeed) {
  const Scene a = parse(random_scene(), 7);
  const Scene b = parse(random_scene(), 7);
  EXPECT_EQ(a.seed, 7u);
  EXPECT_EQ(a.objects[0].mass_kg, b.objects[0].mass_kg);
  EXPECT_EQ(a.objects[0].T_world_object.translation(), b.objects[0].T_world_object.translation());
  EXPECT_EQ(a.perturbations[0].trigger.at_s, b.perturbations[0].trigger.at_s);

  // Another seed gives other values.
  const Scene c = parse(random_scene(), 8);
  EXPECT_NE(a.objects[0].mass_kg, c.objects[0].mass_kg);
  EXPECT_NE(a.objects[0].T_world_object.translation().x(), c.objects[0].T_world_object.translation().x());
  EXPECT_NE(a.perturbations[0].trigger.at_s, c.perturbations[0].trigger.at_s);
}

TEST_F(SceneFiles, RandomSamplesStayInRange) {
  double min_mass = 1.0;
  double max_mass = 0.0;
  for (std::uint64_t seed = 0; seed < 300; ++seed) {
    const Scene scene = parse(random_scene(), seed);
    const double mass_kg = scene.objects[0].mass_kg;
    const Eigen::Vector3d p = scene.objects[0].T_world_object.translation();
    const double at_s = scene.perturbations[0].trigger.at_s;
    ASSERT_GE(mass_kg, 0.1);
    ASSERT_LT(mass_kg, 0.3);
    ASSERT_GE(p.x(), 0.48);
    ASSERT_LT(p.x(), 0.52);
    ASSERT_GE(p.y(), -0.03);
    ASSERT_LT(p.y(), 0.03);
    ASSERT_DOUBLE_EQ(p.z(), 0.115);  // a zero-width range adds nothing
    ASSERT_GE(at_s, 1.5);
    ASSERT_LT(at_s, 2.5);
    min_mass = std::min(min_mass, mass_kg);
    max_mass = std::max(max_mass, mass_kg);
  }
  // The samples spread over the range (300 uniform draws leave gaps far below 0.02 kg).
  EXPECT_LT(min_mass, 0.12);
  EXPECT_GT(max_mass, 0.28);
}

TEST_F(SceneFiles, WithoutRandomizeTheNominalValuesStayButTheSectionIsChecked) {
  const Scene nominal = parse_scene(random_scene().dump(), scene_file(), 7, Randomize::No);
  EXPECT_EQ(nominal.seed, 7u);
  EXPECT_EQ(nominal.objects[0].mass_kg, base()["objects"][0]["mass_kg"].get<double>());
  EXPECT_EQ(nominal.perturbations[0].trigger.at_s, base()["perturbations"][0]["at_s"].get<double>());
  json broken = random_scene();
  broken["random"]["/objects/7/mass_kg"] = {{"uniform", {0.1, 0.2}}};
  try {
    parse_scene(broken.dump(), scene_file(), 7, Randomize::No);
    FAIL() << "a range on a missing value was accepted";
  } catch (const SceneError& error) {
    EXPECT_EQ(error.pointer(), "/random/~1objects~17~1mass_kg");
  }
}

// {"count": [lo, hi]} keeps the first n elements of an array, every n in [lo, hi] as likely;
// ranges inside a dropped element draw nothing into the scene; {"choice": [...]} writes one of
// its values (any JSON), each as likely, and the summary's record holds the count and the index.
TEST_F(SceneFiles, RandomCountKeepsTheFirstElementsAndChoiceWritesOneOfItsValues) {
  json document = base();
  document["objects"].push_back(document["objects"][1]);
  document["objects"][2]["name"] = "box2";
  document["objects"][2]["pose"]["position"] = {0.3, -0.2, 0.05};
  document["random"] = json::parse(R"({
    "/objects": {"count": [1, 3]},
    "/objects/2/mass_kg": {"uniform": [0.3, 0.4]},
    "/objects/1/shape": {"choice": [{"box": {"size_m": [0.05, 0.06, 0.07]}}, {"sphere": {"radius_m": 0.03}}]}
  })");
  std::map<std::size_t, int> counts;
  std::map<int, int> shapes;
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    const Scene scene = parse(document, seed);
    ++counts[scene.objects.size()];
    if (scene.objects.size() == 3) {
      ASSERT_GE(scene.objects[2].mass_kg, 0.3);
      ASSERT_LT(scene.objects[2].mass_kg, 0.4);
    }
    std::map<std::string, std::vector<double>> drawn(scene.sampled.begin(), scene.sampled.end());
    ASSERT_EQ(drawn.at("/objects"), std::vector<double>{static_cast<double>(scene.objects.size())});
    EXPECT_EQ(drawn.count("/objects/2/mass_kg"), scene.objects.size() == 3 ? 1u : 0u);
    if (scene.objects.size() >= 2) {
      const int index = static_cast<int>(drawn.at("/objects/1/shape").at(0));
      ++shapes[index];
      EXPECT_EQ(scene.objects[1].shape.kind, index == 0 ? physics::ShapeSpec::Kind::Box : physics::ShapeSpec::Kind::Sphere);
    }
  }
  // Each count and each choice comes up (200 draws of 3 and of 2 equally likely outcomes).
  EXPECT_EQ(counts.size(), 3u);
  for (const auto& [n, times] : counts) EXPECT_GT(times, 40) << n;
  EXPECT_EQ(shapes.size(), 2u);
  for (const auto& [index, times] : shapes) EXPECT_GT(times, 40) << index;
}

TEST_F(SceneFiles, RandomUsesTheFileSeedUnlessOverridden) {
  json document = random_scene();
  document["seed"] = 42;
  const Scene from_file = parse(document);
  EXPECT_EQ(from_file.seed, 42u);
  EXPECT_EQ(from_file.objects[0].mass_kg, parse(random_scene(), 42).objects[0].mass_kg);
  EXPECT_EQ(parse(document, 5).objects[0].mass_kg, parse(random_scene(), 5).objects[0].mass_kg);
  EXPECT_EQ(parse(random_scene()).seed, 1u);  // no seed anywhere
}

TEST_F(SceneFiles, ErrorInSampledValueNamesTheRange) {
  json document = base();
  document["random"] = {{"/objects/0/mass_kg", {{"uniform", {-1.0, -0.5}}}}};
  try {
    parse(document, 3);
    FAIL() << "a negative sampled mass was accepted";
  } catch (const SceneError& error) {
    EXPECT_EQ(error.pointer(), "/objects/0/mass_kg");
    EXPECT_NE(error.message().find("(value drawn by /random/~1objects~10~1mass_kg with seed 3)"), std::string::npos)
        << error.message();
  }
}

// ---- The shipped scenes ----

fs::path source_dir() { return fs::path(THORGRASP_SOURCE_DIR); }

std::vector<fs::path> shipped_scenes() {
  std::vector<fs::path> files;
  for (const auto& entry : fs::directory_iterator(source_dir() / "scenes")) {
    if (entry.path().extension() == ".json") files.push_back(entry.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

TEST(ShippedScenes, EveryScenesFileLoads) {
  const std::vector<fs::path> files = shipped_scenes();
  EXPECT_GE(files.size(), 3u);
  for (const fs::path& file : files) {
    SCOPED_TRACE(file.string());
    EXPECT_NO_THROW({
      try {
        load_scene(file);
      } catch (const SceneError& error) {
        ADD_FAILURE() << error.what();
        throw;
      }
    });
  }
}

TEST(ShippedScenes, DocumentedMinimalExampleParses) {
  // The last JSON block of docs/scene-format.md, read as if it were a file in scenes/.
  std::ifstream in(source_dir() / "docs/scene-format.md");
  std::stringstream markdown;
  markdown << in.rdbuf();
  const std::string text = markdown.str();
  const std::size_t heading = text.find("## A complete minimal scene");
  ASSERT_NE(heading, std::string::npos);
  const std::size_t begin = text.find("```json\n", heading);
  ASSERT_NE(begin, std::string::npos);
  const std::size_t end = text.find("```", begin + 8);
  const Scene scene = parse_scene(text.substr(begin + 8, end - begin - 8), source_dir() / "scenes/minimal.json");
  EXPECT_EQ(scene.name, "minimal");
  EXPECT_EQ(scene.perturbations.at(0).name, "push_object0");
  EXPECT_EQ(scene.cameras.at(0).model.K.width, 640);
}

// The JSON example under `heading` in docs/scene-format.md, completed with the objects and
// cameras of the documented minimal scene; null when the heading or either block is missing.
json documented_example(const std::string& heading) {
  std::ifstream in(source_dir() / "docs/scene-format.md");
  std::stringstream markdown;
  markdown << in.rdbuf();
  const std::string text = markdown.str();
  const auto json_block_after = [&](const std::string& title) {
    const std::size_t at = text.find(title);
    if (at == std::string::npos) return json();
    const std::size_t begin = text.find("```json\n", at);
    const std::size_t end = text.find("```", begin + 8);
    return json::parse(text.substr(begin + 8, end - begin - 8));
  };
  json document = json_block_after(heading);
  const json minimal = json_block_after("## A complete minimal scene");
  if (!document.is_object() || !minimal.is_object()) return json();
  document["objects"] = minimal.at("objects");
  document["cameras"] = minimal.at("cameras");
  return document;
}

TEST(ShippedScenes, DocumentedGraspExampleParses) {
  // The grasping example of docs/scene-format.md with the objects and cameras of its minimal scene.
  const json document = documented_example("## Grasping (`grasp` and `success`)");
  ASSERT_TRUE(document.is_object());
  const Scene scene = parse_scene(document.dump(), source_dir() / "scenes/grasp_example.json");
  ASSERT_TRUE(scene.tasks.at(0).grasp.has_value());
  EXPECT_EQ(scene.tasks[0].grasp->object, "can");
  EXPECT_EQ(scene.grasp.observer.candidates, 10);
  EXPECT_DOUBLE_EQ(scene.success.lift_m, 0.1);
}

TEST(ShippedScenes, YellowCuboidGraspsAGraspableCuboid) {
  const Scene scene = load_scene(source_dir() / "scenes/yellow_cuboid.json");
  ASSERT_EQ(scene.robots.size(), 1u);
  ASSERT_TRUE(scene.tasks[0].grasp.has_value());
  const std::optional<std::size_t> target = scene.find_object(scene.tasks[0].grasp->object);
  ASSERT_TRUE(target.has_value());
  EXPECT_TRUE(scene.tasks[0].script.empty());
  // The 0.05 x 0.05 x 0.15 m cuboid fits the gripper across its 0.05 m faces, and the success
  // height is below the controller's lift.
  EXPECT_EQ(scene.objects[*target].shape.kind, ShapeSpec::Kind::Mesh);
  EXPECT_TRUE(std::isnan(scene.grasp.observer.max_opening_m)) << "not set: the gripper's own opening";
  EXPECT_LE(0.05, grasp::load_urdf(scene.robots[0].urdf_file, urdf_options(scene.robots[0])).max_opening_m);
  EXPECT_GE(scene.success.lift_m, 0.10);
  EXPECT_LT(scene.success.lift_m, scene.grasp.lift_m);
}

TEST(ShippedScenes, DocumentedTrackerExampleParses) {
  // The tracker example of docs/scene-format.md with the objects and cameras of its minimal scene.
  const json document = documented_example("## Tracker settings (`tracker`)");
  ASSERT_TRUE(document.is_object());
  const Scene scene = parse_scene(document.dump(), source_dir() / "scenes/tracker_example.json");
  EXPECT_EQ(scene.tracker.thor_gicp.thor.lt_capacity, 5);
  EXPECT_DOUBLE_EQ(scene.tracker.thor_gicp.voxel_leaf_m, 0.005);
  EXPECT_EQ(scene.tracker.particle.max_particles, 500);
}

TEST(ShippedScenes, PaperScenesShareRobotAndCameras) {
  for (const char* name : {"pringles_push.json", "occlusion.json", "displace_arm.json"}) {
    SCOPED_TRACE(name);
    const Scene scene = load_scene(source_dir() / "scenes" / name);
    // Seconds: a scripted scene runs about 6 s, a grasp scene up to the 15 s grasp target and a hold.
    EXPECT_GE(scene.duration_s, 5.0);
    EXPECT_LE(scene.duration_s, 20.0);

    // One Panda at the origin in its home configuration.
    ASSERT_EQ(scene.robots.size(), 1u);
    EXPECT_EQ(scene.robots[0].urdf_file, (source_dir() / "assets/panda/panda.urdf").lexically_normal());
    EXPECT_TRUE(scene.robots[0].T_world_base.isApprox(Eigen::Isometry3d::Identity()));
    EXPECT_EQ(scene.robots[0].q_home_rad, (std::vector<double>{0, -0.785, 0, -2.356, 0, 1.571, 0.785}));

    // A noisy 640x480 tracking camera at 30 Hz, a top-down detection camera, an overview camera.
    const CameraSpec* tracking = scene.camera_with_role(CameraSpec::Role::Tracking);
    ASSERT_NE(tracking, nullptr);
    EXPECT_EQ(tracking->model.K.width, 640);
    EXPECT_EQ(tracking->model.K.height, 480);
    EXPECT_DOUBLE_EQ(tracking->rate_hz, 30.0);
    EXPECT_TRUE(tracking->noise.enabled);
    EXPECT_DOUBLE_EQ(tracking->noise.depth_sigma_k_per_m, 0.0015);
    const CameraSpec* detection = scene.camera_with_role(CameraSpec::Role::Detection);
    ASSERT_NE(detection, nullptr);
    EXPECT_TRUE(detection->model.T_world_cam.linear().col(2).isApprox(-Eigen::Vector3d::UnitZ(), 1e-9));
    ASSERT_NE(scene.camera_with_role(CameraSpec::Role::Overview), nullptr);

    // The object stands on the table in front of the robot and is in the tracking camera's image.
    ASSERT_GE(scene.objects.size(), 1u);
    const Eigen::Vector3d p = scene.objects[0].T_world_object.translation();
    EXPECT_NEAR(p.x(), 0.5, 0.05);
    EXPECT_NEAR(p.y(), 0.0, 0.05);
    const Eigen::Vector2d uv = tracking->model.project_world(p);
    EXPECT_TRUE(uv.x() > 0 && uv.x() < 640 && uv.y() > 0 && uv.y() < 480) << uv.transpose();
  }
}

TEST(ShippedScenes, PringlesPushPushesSidewaysAtAboutTwoSeconds) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    const Scene scene = load_scene(source_dir() / "scenes/pringles_push.json", seed, Randomize::Yes);
    const ObjectSpec& can = scene.objects[0];
    ASSERT_EQ(can.shape.kind, ShapeSpec::Kind::Mesh);
    EXPECT_EQ(can.shape.mesh_file.filename(), "pringles_can.obj");
    EXPECT_NEAR(can.T_world_object.translation().z(), 0.115, 1e-12);  // standing on the table top
    ASSERT_EQ(scene.perturbations.size(), 1u);
    const auto& push = std::get<PushObject>(scene.perturbations[0].action);
    EXPECT_EQ(push.object, can.name);
    EXPECT_NEAR(std::abs(push.direction.y()), 1.0, 1e-12);
    EXPECT_NEAR(push.distance_m, 0.1, 0.05);
    EXPECT_NEAR(scene.perturbations[0].trigger.at_s, 2.0, 0.5);
  }
  // The nominal scene: exactly 2 s and 0.1 m.
  const Scene nominal = load_scene(source_dir() / "scenes/pringles_push.json");
  EXPECT_EQ(nominal.perturbations[0].trigger.at_s, 2.0);
  EXPECT_EQ(std::get<PushObject>(nominal.perturbations[0].action).distance_m, 0.1);
}

TEST(ShippedScenes, DisplaceArmDragsLinkFour) {
  const Scene scene = load_scene(source_dir() / "scenes/displace_arm.json");
  ASSERT_EQ(scene.perturbations.size(), 1u);
  const auto& drag = std::get<DisplaceArm>(scene.perturbations[0].action);
  EXPECT_EQ(drag.robot, "panda");
  EXPECT_EQ(drag.link, "panda_link4");
  EXPECT_NEAR(drag.displacement_m.norm(), 0.15, 1e-12);
  EXPECT_NEAR(std::abs(drag.displacement_m.y()), 0.15, 1e-12);
  EXPECT_DOUBLE_EQ(scene.perturbations[0].trigger.at_s, 2.0);
  EXPECT_DOUBLE_EQ(drag.hold_s, 1.0);
}

/// Corners of a box of full size `size_m` placed by `T_world_box`.
std::vector<Eigen::Vector3d> box_corners(const Eigen::Isometry3d& T_world_box, const Eigen::Vector3d& size_m) {
  std::vector<Eigen::Vector3d> corners;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d signs((i & 1) ? 1 : -1, (i & 2) ? 1 : -1, (i & 4) ? 1 : -1);
    corners.push_back(T_world_box * (0.5 * size_m.cwiseProduct(signs)));
  }
  return corners;
}

/// Convex hull (counter-clockwise, monotone chain) of image points.
std::vector<Eigen::Vector2d> convex_hull(std::vector<Eigen::Vector2d> points) {
  std::sort(points.begin(), points.end(),
            [](const auto& a, const auto& b) { return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y()); });
  const auto turn = [](const Eigen::Vector2d& o, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    return (a - o).x() * (b - o).y() - (a - o).y() * (b - o).x();
  };
  std::vector<Eigen::Vector2d> hull(2 * points.size());
  std::size_t k = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    while (k >= 2 && turn(hull[k - 2], hull[k - 1], points[i]) <= 0) --k;
    hull[k++] = points[i];
  }
  for (std::size_t i = points.size() - 1, lower = k + 1; i > 0; --i) {
    while (k >= lower && turn(hull[k - 2], hull[k - 1], points[i - 1]) <= 0) --k;
    hull[k++] = points[i - 1];
  }
  hull.resize(k - 1);
  return hull;
}

bool inside(const std::vector<Eigen::Vector2d>& hull, const Eigen::Vector2d& p) {
  for (std::size_t i = 0; i < hull.size(); ++i) {
    const Eigen::Vector2d a = hull[i];
    const Eigen::Vector2d b = hull[(i + 1) % hull.size()];
    if ((b - a).x() * (p - a).y() - (b - a).y() * (p - a).x() < 0) return false;
  }
  return true;
}

TEST(ShippedScenes, OccluderCoversAtLeastHalfOfTheBoxWhileHolding) {
  const Scene scene = load_scene(source_dir() / "scenes/occlusion.json");
  const perception::CameraModel& camera = scene.camera_with_role(CameraSpec::Role::Tracking)->model;
  const ObjectSpec& box = scene.objects[0];
  ASSERT_EQ(box.shape.kind, ShapeSpec::Kind::Box);
  ASSERT_EQ(scene.perturbations.size(), 1u);
  const auto& occluder = std::get<Occluder>(scene.perturbations[0].action);
  ASSERT_EQ(occluder.shape.kind, ShapeSpec::Kind::Box);
  ASSERT_EQ(occluder.waypoints_m.size(), 3u);
  EXPECT_GT(occluder.hold_s, 0.0);

  // Silhouettes in the tracking image: target box, and the occluder at the held waypoint.
  const auto silhouette = [&](const Eigen::Isometry3d& T_world_body, const Eigen::Vector3d& size_m) {
    std::vector<Eigen::Vector2d> pixels;
    for (const Eigen::Vector3d& corner : box_corners(T_world_body, size_m)) pixels.push_back(camera.project_world(corner));
    return convex_hull(pixels);
  };
  const Eigen::Isometry3d T_world_held(Eigen::Translation3d(occluder.waypoints_m[1]));
  const auto target = silhouette(box.T_world_object, box.shape.size_m);
  const auto cover = silhouette(T_world_held, occluder.shape.size_m);

  // Fraction of the target's pixels inside the occluder's silhouette.
  int target_pixels = 0;
  int covered_pixels = 0;
  Eigen::Vector2d lo = target.front();
  Eigen::Vector2d hi = target.front();
  for (const Eigen::Vector2d& pixel : target) {
    lo = lo.cwiseMin(pixel);
    hi = hi.cwiseMax(pixel);
  }
  for (int v = std::max(0, int(lo.y())); v <= std::min(camera.K.height - 1, int(hi.y()) + 1); ++v) {
    for (int u = std::max(0, int(lo.x())); u <= std::min(camera.K.width - 1, int(hi.x()) + 1); ++u) {
      if (!inside(target, {u, v})) continue;
      ++target_pixels;
      if (inside(cover, {u, v})) ++covered_pixels;
    }
  }
  ASSERT_GT(target_pixels, 1000);
  EXPECT_GE(covered_pixels, target_pixels / 2) << covered_pixels << " of " << target_pixels;

  // The occluder is between the camera and the box, and comes from above the image and leaves there.
  const Eigen::Vector3d eye = camera.T_world_cam.translation();
  EXPECT_LT((occluder.waypoints_m[1] - eye).norm() + 0.05, (box.T_world_object.translation() - eye).norm());
  for (const std::size_t end : {std::size_t{0}, std::size_t{2}}) {
    const Eigen::Isometry3d T_world_end(Eigen::Translation3d(occluder.waypoints_m[end]));
    for (const Eigen::Vector2d& pixel : silhouette(T_world_end, occluder.shape.size_m)) EXPECT_LT(pixel.y(), 0.0);
  }
}

// ---- The object meshes ----

/// Positions and triangles (position indices) of an OBJ file; also checks every corner has vt and vn.
struct ObjMesh {
  std::vector<Eigen::Vector3d> positions;
  std::vector<std::array<int, 3>> triangles;
  std::vector<Eigen::Vector2d> uvs;
  std::vector<Eigen::Vector3d> normals;
  bool every_corner_has_uv_and_normal = true;
};

ObjMesh read_obj(const fs::path& file) {
  ObjMesh mesh;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string tag;
    fields >> tag;
    if (tag == "v") {
      Eigen::Vector3d p;
      fields >> p.x() >> p.y() >> p.z();
      mesh.positions.push_back(p);
    } else if (tag == "vt") {
      Eigen::Vector2d uv;
      fields >> uv.x() >> uv.y();
      mesh.uvs.push_back(uv);
    } else if (tag == "vn") {
      Eigen::Vector3d n;
      fields >> n.x() >> n.y() >> n.z();
      mesh.normals.push_back(n);
    } else if (tag == "f") {
      std::array<int, 3> triangle{};
      for (int& index : triangle) {
        std::string corner;
        fields >> corner;
        index = std::stoi(corner) - 1;
        if (std::count(corner.begin(), corner.end(), '/') != 2 || corner.find("//") != std::string::npos) {
          mesh.every_corner_has_uv_and_normal = false;
        }
      }
      mesh.triangles.push_back(triangle);
    }
  }
  return mesh;
}

struct ExpectedMesh {
  const char* file;
  Eigen::Vector3d size_m;
};

TEST(ObjectMeshes, ClosedOutwardAndSized) {
  const std::vector<ExpectedMesh> meshes = {
      {"yellow_cuboid.obj", {0.05, 0.05, 0.15}},
      {"pringles_can.obj", {0.077, 0.077, 0.23}},
      {"measuring_tape.obj", {0.07, 0.07, 0.04}},
      {"lashing_strap_roll.obj", {0.07, 0.07, 0.05}},
  };
  for (const ExpectedMesh& expected : meshes) {
    SCOPED_TRACE(expected.file);
    const ObjMesh mesh = read_obj(source_dir() / "assets/objects" / expected.file);
    ASSERT_GT(mesh.triangles.size(), 10u);
    EXPECT_TRUE(mesh.every_corner_has_uv_and_normal);
    for (const Eigen::Vector2d& uv : mesh.uvs) EXPECT_TRUE(uv.minCoeff() >= 0.0 && uv.maxCoeff() <= 1.0);
    for (const Eigen::Vector3d& n : mesh.normals) EXPECT_NEAR(n.norm(), 1.0, 1e-5);

    // Closed: each directed edge once, and its reverse once.
    std::map<std::pair<int, int>, int> edges;
    for (const auto& t : mesh.triangles) {
      for (int i = 0; i < 3; ++i) ++edges[{t[i], t[(i + 1) % 3]}];
    }
    for (const auto& [edge, count] : edges) {
      EXPECT_EQ(count, 1);
      const auto reverse = edges.find({edge.second, edge.first});
      ASSERT_NE(reverse, edges.end()) << "open edge " << edge.first << "-" << edge.second;
    }

    // Counter-clockwise from outside: positive signed volume. Metres: the extents match.
    double volume_m3 = 0.0;
    for (const auto& t : mesh.triangles) {
      volume_m3 += mesh.positions[t[0]].dot(mesh.positions[t[1]].cross(mesh.positions[t[2]])) / 6.0;
    }
    EXPECT_GT(volume_m3, 0.0);
    Eigen::Vector3d lo = mesh.positions[0];
    Eigen::Vector3d hi = mesh.positions[0];
    for (const Eigen::Vector3d& p : mesh.positions) {
      lo = lo.cwiseMin(p);
      hi = hi.cwiseMax(p);
    }
    EXPECT_TRUE((hi - lo).isApprox(expected.size_m, 1e-4)) << (hi - lo).transpose();
  }

  // The cuboid's volume is the box's less its 2 mm chamfers.
  const ObjMesh cuboid = read_obj(source_dir() / "assets/objects/yellow_cuboid.obj");
  double volume_m3 = 0.0;
  for (const auto& t : cuboid.triangles) {
    volume_m3 += cuboid.positions[t[0]].dot(cuboid.positions[t[1]].cross(cuboid.positions[t[2]])) / 6.0;
  }
  EXPECT_NEAR(volume_m3, 0.05 * 0.05 * 0.15, 0.01 * 0.05 * 0.05 * 0.15);
}

}  // namespace
}  // namespace thorgrasp::app
