// Loads a scene from JSON and validates every value before anything runs: the top level of the
// document and the cross-checks between its sections (grasp tasks and hand-over partners); the
// parts are in app/scene_parts.hpp. The `random` section is sampled into the document before
// validation, so sampled values are checked like written ones. docs/scene-format.md documents the format.

#include <cmath>
#include <fstream>
#include <sstream>
#include <system_error>

#include "app/scene.hpp"
#include "app/scene_parts.hpp"

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

/// The scene from its validated document: the sections and the cross-checks between them.
Scene read_scene(const Node& root, const std::filesystem::path& file) {
  root.expect_keys({"name", "description", "duration_s", "seed", "physics", "table", "light", "objects", "robots",
                    "cameras", "perturbations", "random", "grasp", "success", "tracker"});
  const Context& context = root.context();
  Scene scene;
  scene.file = file;

  // Episode settings and the static world.
  scene.name = file.stem().string();
  if (const auto name = root.find("name")) scene.name = name->name();
  root.read("description", scene.description);
  root.read("duration_s", scene.duration_s, Range::positive());
  if (const auto physics = root.find("physics")) read_physics(*physics, scene.physics);
  if (const auto table = root.find("table")) read_table(*table, scene.table);
  if (const auto light = root.find("light")) read_light(*light, scene.light);

  // Objects: at least one, unique names.
  UniqueNames object_names;
  const Node objects = root.at("objects");
  for (const Node& entry : objects.elements()) {
    scene.objects.push_back(read_object(entry, scene.table));
    object_names.add(scene.objects.back().name, entry.at("name"));
  }
  if (scene.objects.empty()) objects.fail("expected at least one object, got an empty array");

  // Robots: any number, unique names.
  UniqueNames robot_names;
  std::vector<std::vector<std::string>> robot_links;
  std::vector<double> robot_openings_m;  // each gripper's, from its URDF
  if (const auto robots = root.find("robots")) {
    for (const Node& entry : robots->elements()) {
      RobotEntry robot = read_robot(entry);
      robot_openings_m.push_back(robot.model.max_opening_m);
      check_home_clear_of_table(entry, robot.spec, robot.model, scene.table);
      scene.robots.push_back(std::move(robot.spec));
      robot_links.push_back(std::move(robot.link_names));
      scene.tasks.push_back({read_script(entry, scene.robots.back()), std::nullopt});
      robot_names.add(scene.robots.back().name, entry.at("name"));
      // The grasp task names an object of the scene; a robot is scripted or grasps, not both.
      if (const auto task = entry.find("grasp")) {
        task->expect_keys({"object", "carry_to", "give_to", "take_from", "height_fraction", "min_approach_alignment"});
        if (entry.has("script")) task->fail("expected either \"script\" or \"grasp\" for a robot, got both");
        if (!(robot_openings_m.back() > 0.0)) {
          entry.at("urdf").fail("expected a usable robot description: " + scene.robots.back().urdf_file.string() +
                                ": no finger joints (prismatic joints of a gripper whose upper limits open it) to grasp with");
        }
        GraspTask grasp_task;
        grasp_task.object = reference(task->at("object"), object_names.names(), "an object");
        if (const auto poses = task->find("carry_to")) {
          for (const Node& pose : poses->elements()) grasp_task.carry_to.push_back(read_pose(pose));
        }
        task->read("give_to", grasp_task.give_to);
        task->read("take_from", grasp_task.take_from);
        task->read("height_fraction", grasp_task.height_fraction,
                   Range::interval(-0.5, false, 0.5, false, "from the bottom (-0.5) to the top (0.5) of the object"));
        if (task->has("min_approach_alignment")) {
          double alignment = 0.0;
          task->read("min_approach_alignment", alignment, Range::alignment());
          grasp_task.min_approach_alignment = alignment;
        }
        if (!grasp_task.give_to.empty() && grasp_task.carry_to.empty()) {
          task->at("give_to").fail("expected a \"carry_to\" list whose last pose is where the object is handed over");
        }
        scene.tasks.back().grasp = grasp_task;
      }
    }
  }
  // Hand-over partners name other robots of the scene, and each other.
  if (const auto robots = root.find("robots")) {
    const std::vector<Node> entries = robots->elements();
    for (std::size_t r = 0; r < scene.robots.size(); ++r) {
      if (!scene.tasks[r].grasp) continue;
      const GraspTask& task = *scene.tasks[r].grasp;
      std::vector<std::string> others;
      for (const RobotSpec& other : scene.robots) {
        if (other.name != scene.robots[r].name) others.push_back(other.name);
      }
      const Node task_node = entries[r].at("grasp");
      if (!task.give_to.empty()) {
        const std::string to = reference(task_node.at("give_to"), others, "another robot");
        const auto& partner = scene.tasks[*scene.find_robot(to)].grasp;
        if (!partner || partner->take_from != scene.robots[r].name || partner->object != task.object) {
          task_node.at("give_to").fail("expected robot " + quote_json(to) + " to have a grasp task with \"take_from\": " +
                                       quote_json(scene.robots[r].name) + " and the same object");
        }
      }
      if (!task.take_from.empty()) {
        const std::string from = reference(task_node.at("take_from"), others, "another robot");
        const auto& partner = scene.tasks[*scene.find_robot(from)].grasp;
        if (!partner || partner->give_to != scene.robots[r].name) {
          task_node.at("take_from").fail("expected robot " + quote_json(from) + " to have a grasp task with \"give_to\": " +
                                         quote_json(scene.robots[r].name));
        }
      }
    }
  }
  if (const auto settings = root.find("grasp")) {
    read_grasp_settings(*settings, scene.grasp);
    // The widths against every robot's gripper: NaN (not given) means fully open.
    for (std::size_t r = 0; r < robot_openings_m.size(); ++r) {
      if (!scene.tasks[r].grasp) continue;  // a scripted robot needs no gripper
      const double opening_m = robot_openings_m[r];
      const std::string whose = " (robot " + quote_json(scene.robots[r].name) + "'s, from its finger joint limits)";
      if (scene.grasp.gripper_open_m > opening_m + 1e-9) {
        settings->at("gripper_open_m").fail("expected at most the gripper's opening " + format_number(opening_m) + whose + ", got " +
                                            format_number(scene.grasp.gripper_open_m));
      }
      const double open_m = std::isnan(scene.grasp.gripper_open_m) ? opening_m : scene.grasp.gripper_open_m;
      if (scene.grasp.gripper_closed_m > open_m) {
        settings->fail("expected gripper_closed_m <= gripper_open_m, got " + format_number(scene.grasp.gripper_closed_m) + " > " +
                       format_number(open_m) + (std::isnan(scene.grasp.gripper_open_m) ? whose : ""));
      }
      if (scene.grasp.observer.max_opening_m > opening_m + 1e-9) {
        settings->at("observer").at("max_opening_m").fail("expected at most the gripper's opening " + format_number(opening_m) + whose +
                                                          ", got " + format_number(scene.grasp.observer.max_opening_m));
      }
    }
  }
  if (const auto success = root.find("success")) read_success(*success, scene.success);
  if (const auto tracker = root.find("tracker")) read_tracker_settings(*tracker, scene.tracker);

  // Cameras: unique names and at least one tracking camera.
  UniqueNames camera_names;
  const Node cameras = root.at("cameras");
  for (const Node& entry : cameras.elements()) {
    scene.cameras.push_back(read_camera(entry));
    camera_names.add(scene.cameras.back().name, entry.at("name"));
  }
  if (scene.camera_with_role(CameraSpec::Role::Tracking) == nullptr) {
    cameras.fail("expected at least one camera with role \"tracking\"");
  }

  // Perturbations: unique names (given or default), references resolved against the scene.
  if (const auto perturbations = root.find("perturbations")) {
    Timeline timeline{.scene = scene, .object_names = object_names.names(), .robot_names = robot_names.names(),
                      .robot_links = robot_links, .after_pointers = {}, .phase_triggers = {}};
    UniqueNames names;
    const std::vector<Node> entries = perturbations->elements();
    for (std::size_t i = 0; i < entries.size(); ++i) {
      scene.perturbations.push_back(read_perturbation(entries[i], i, timeline));
      names.add(scene.perturbations.back().name, entries[i].has("name") ? entries[i].at("name") : entries[i]);
    }
    resolve_after(context, scene.perturbations, timeline);
    scene.phase_triggers = std::move(timeline.phase_triggers);
  }
  return scene;
}

}  // namespace thorgrasp::app::scene_io

namespace thorgrasp::app {

using nlohmann::json;
using scene_io::Context;
using scene_io::Node;
using scene_io::SampledValue;
using scene_io::apply_random;
using scene_io::parse_document;
using scene_io::read_scene;

Scene parse_scene(const std::string& json_text, const std::filesystem::path& file, std::optional<std::uint64_t> seed,
                  Randomize randomize) {
  const Context context(file);
  json document = parse_document(json_text, context);

  // The effective seed: the argument, else the file's, else 1.
  const Node root(document, "", context);
  root.expect_object();
  std::uint64_t effective_seed = 1;
  if (const auto file_seed = root.find("seed")) effective_seed = file_seed->unsigned_integer();
  if (seed) effective_seed = *seed;

  // Sample the random ranges (into a copy unless asked to randomize, so that the section is checked
  // either way), then validate; errors in sampled values say where they came from.
  json sampled_document = document;
  const std::vector<SampledValue> sampled = apply_random(sampled_document, context, effective_seed);
  if (randomize == Randomize::Yes) document = std::move(sampled_document);
  try {
    Scene scene = read_scene(root, file);
    scene.seed = effective_seed;
    if (randomize == Randomize::Yes) {
      for (const SampledValue& value : sampled) scene.sampled.emplace_back(value.target, value.values);
    }
    return scene;
  } catch (const SceneError& error) {
    const std::string& at = error.pointer();
    for (const SampledValue& value : sampled) {
      const bool related = at == value.target || at.starts_with(value.target + "/") ||
                           (!at.empty() && value.target.starts_with(at + "/"));
      if (related) {
        throw SceneError(error.file(), at,
                         error.message() + " (value drawn by " + value.random_pointer + " with seed " +
                             std::to_string(effective_seed) + ")");
      }
    }
    throw;
  }
}

Scene load_scene(const std::filesystem::path& file, std::optional<std::uint64_t> seed, Randomize randomize) {
  // Read the whole file; a missing or unreadable file is an error at the root.
  std::error_code error;
  if (!std::filesystem::is_regular_file(file, error)) {
    throw SceneError(file, "", "expected a readable scene file, but " + file.string() + " is not a regular file");
  }
  std::ifstream in(file, std::ios::binary);
  if (!in) throw SceneError(file, "", "expected a readable scene file, but " + file.string() + " cannot be opened");
  std::stringstream text;
  text << in.rdbuf();
  return parse_scene(text.str(), file, seed, randomize);
}

}  // namespace thorgrasp::app
