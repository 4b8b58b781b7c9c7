// Loads a scene from JSON and validates every value before anything runs.
//
// A Node walks the parsed document and keeps the RFC 6901 pointer of the value it looks at. Every
// read checks the type, the range and the allowed keys, and throws SceneError(file, pointer,
// message) at the first problem. Absent optional keys leave the defaults of the structs in
// physics/scene.hpp untouched, so the defaults live in one place. The `random` section is sampled
// into the document before validation, so sampled values are checked like written ones.
// docs/scene-format.md documents the format.

#include "physics/scene.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <set>
#include <sstream>
#include <string_view>
#include <system_error>

namespace thorgrasp::physics {
namespace {

using nlohmann::json;

/// Largest magnitude accepted for any real number: catches typos such as 1e30 for a mass.
constexpr double kMaxMagnitude = 1e6;

/// Perturbation type names, in the order of PerturbationSpec::action's alternatives.
constexpr std::array<std::string_view, 4> kPerturbationTypes = {"push_object", "move_object",
                                                                "displace_arm", "occluder"};
static_assert(kPerturbationTypes.size() == std::variant_size_v<decltype(PerturbationSpec::action)>);

/// Grasp controller phases a trigger can wait for: all of them.
std::vector<std::string_view> phase_names() {
  std::vector<std::string_view> names;
  for (grasp::GraspPhase phase : grasp::kGraspPhases) names.emplace_back(grasp::phase_name(phase));
  return names;
}

// ---- Message formatting ----

/// Shortest text that reads back as the same double ("0.1", "-2", "1e+12", "inf").
std::string format_number(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0.0 ? "inf" : "-inf";
  std::array<char, 32> buffer{};
  const auto result = std::to_chars(buffer.data(), buffer.data() + buffer.size(), x);
  return std::string(buffer.data(), result.ptr);
}

/// A string as a JSON string literal, quotes and escapes included (invalid UTF-8 replaced).
std::string quote_json(std::string_view text) {
  return json(std::string(text)).dump(-1, ' ', false, json::error_handler_t::replace);
}

/// "a", "b", "c" (each quoted).
template <typename Strings>
std::string join_quoted(const Strings& items) {
  std::string out;
  for (const auto& item : items) out += (out.empty() ? "" : ", ") + quote_json(item);
  return out;
}

/// a, b, c (unquoted).
std::string join_plain(const std::vector<std::string_view>& items) {
  std::string out;
  for (const auto item : items) out += (out.empty() ? "" : ", ") + std::string(item);
  return out;
}

/// One reference token of a JSON pointer: "~" -> "~0", "/" -> "~1" (RFC 6901).
std::string escape_token(std::string_view token) {
  std::string out;
  for (const char c : token) {
    if (c == '~') {
      out += "~0";
    } else if (c == '/') {
      out += "~1";
    } else {
      out += c;
    }
  }
  return out;
}

/// What kind of JSON value this is, with its article: "a string", "an array", "null".
std::string type_phrase(const json& value) {
  switch (value.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return "a boolean";
    case json::value_t::number_integer:
    case json::value_t::number_unsigned:
    case json::value_t::number_float: return "a number";
    case json::value_t::string: return "a string";
    case json::value_t::array: return "an array";
    case json::value_t::object: return "an object";
    default: return "an unsupported value";
  }
}

// ---- Numeric ranges ----

/// An interval of accepted real numbers, with an optional note saying where a bound comes from.
struct Range {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;
  bool hi_open = false;
  std::string note;  ///< e.g. "the previous keyframe's t_s"

  static Range any() { return {}; }
  static Range positive() { return interval(0.0, true, std::numeric_limits<double>::infinity(), false); }
  static Range non_negative() { return interval(0.0, false, std::numeric_limits<double>::infinity(), false); }
  static Range unit() { return interval(0.0, false, 1.0, false); }
  /// A threshold on the dot product of unit vectors that some direction can still meet.
  static Range alignment() { return interval(-1.0, false, 0.9, false); }
  static Range above(double bound, std::string why) {
    return interval(bound, true, std::numeric_limits<double>::infinity(), false, std::move(why));
  }
  static Range at_most(double bound, std::string why) {
    return interval(-std::numeric_limits<double>::infinity(), false, bound, false, std::move(why));
  }
  /// From lo to hi; an open end excludes the bound itself.
  static Range interval(double lo_bound, bool lo_excluded, double hi_bound, bool hi_excluded, std::string why = {}) {
    Range range;
    range.lo = lo_bound;
    range.hi = hi_bound;
    range.lo_open = lo_excluded;
    range.hi_open = hi_excluded;
    range.note = std::move(why);
    return range;
  }

  bool contains(double x) const {
    const bool lo_ok = lo_open ? x > lo : x >= lo;
    const bool hi_ok = hi_open ? x < hi : x <= hi;
    return lo_ok && hi_ok;
  }

  /// "a number > 0", "a number in [0, 1]", "a number in (0, 0.01]".
  std::string describe() const {
    const bool has_lo = std::isfinite(lo);
    const bool has_hi = std::isfinite(hi);
    std::string text = "a number";
    if (has_lo && has_hi) {
      text += std::string(" in ") + (lo_open ? "(" : "[") + format_number(lo) + ", " + format_number(hi) +
              (hi_open ? ")" : "]");
    } else if (has_lo) {
      text += (lo_open ? " > " : " >= ") + format_number(lo);
    } else if (has_hi) {
      text += (hi_open ? " < " : " <= ") + format_number(hi);
    }
    if (!note.empty()) text += " (" + note + ")";
    return text;
  }
};

// ---- The document walker ----

/// What every read needs to know about the file: its name for messages and its folder for paths.
class Context {
 public:
  explicit Context(std::filesystem::path file) : file_(std::move(file)) {
    std::error_code error;
    const std::filesystem::path absolute = std::filesystem::absolute(file_, error);
    dir_ = (error ? file_ : absolute).parent_path();
  }

  [[noreturn]] void fail(const std::string& pointer, const std::string& message) const {
    throw SceneError(file_, pointer, message);
  }
  /// A path from the scene, resolved against the scene file's folder.
  std::filesystem::path resolve(const std::string& path) const {
    const std::filesystem::path resolved = (dir_ / path).lexically_normal();
    const bool trailing_separator = !resolved.has_filename() && resolved != resolved.root_path();
    return trailing_separator ? resolved.parent_path() : resolved;
  }

 private:
  std::filesystem::path file_;
  std::filesystem::path dir_;
};

/// One value of the document with its JSON pointer. Every accessor validates and fails with the
/// pointer of the offending value.
class Node {
 public:
  Node(const json& value, std::string pointer, const Context& context)
      : value_(&value), pointer_(std::move(pointer)), context_(&context) {}

  const json& value() const { return *value_; }
  const std::string& pointer() const { return pointer_; }
  const Context& context() const { return *context_; }
  [[noreturn]] void fail(const std::string& message) const { context_->fail(pointer_, message); }

  // Objects and arrays

  void expect_object() const {
    if (!value_->is_object()) fail("expected an object, got " + type_phrase(*value_));
  }

  /// Requires an object whose keys are all in `allowed`.
  void expect_keys(const std::vector<std::string_view>& allowed) const {
    expect_object();
    for (const auto& [key, unused] : value_->items()) {
      if (std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
        child(key).fail("unknown key " + quote_json(key) + "; allowed keys: " + join_plain(allowed));
      }
    }
  }

  bool has(std::string_view key) const {
    expect_object();
    return value_->contains(key);
  }

  std::optional<Node> find(std::string_view key) const {
    if (!has(key)) return std::nullopt;
    return child(key);
  }

  /// A required member.
  Node at(std::string_view key) const {
    if (!has(key)) fail("missing required key " + quote_json(key));
    return child(key);
  }

  /// Exactly one of `keys` must be present; returns it.
  std::string exactly_one_of(const std::vector<std::string_view>& keys) const {
    std::vector<std::string_view> present;
    for (const auto key : keys) {
      if (has(key)) present.push_back(key);
    }
    if (present.size() != 1) {
      fail("expected exactly one of " + join_quoted(keys) + ", got " +
           (present.empty() ? std::string("none") : join_quoted(present)));
    }
    return std::string(present.front());
  }

  std::vector<Node> elements() const {
    if (!value_->is_array()) fail("expected an array, got " + type_phrase(*value_));
    std::vector<Node> out;
    for (std::size_t i = 0; i < value_->size(); ++i) {
      out.emplace_back((*value_)[i], pointer_ + "/" + std::to_string(i), *context_);
    }
    return out;
  }

  // Scalars

  /// A finite real number of sane magnitude inside `range`.
  double number(const Range& range = Range::any()) const {
    if (!value_->is_number()) fail("expected a number, got " + type_phrase(*value_));
    const double x = value_->get<double>();
    if (!std::isfinite(x)) fail("expected a finite number, got " + format_number(x));
    if (std::abs(x) > kMaxMagnitude) {
      fail("expected a number of magnitude at most " + format_number(kMaxMagnitude) + ", got " + format_number(x));
    }
    if (!range.contains(x)) fail("expected " + range.describe() + ", got " + format_number(x));
    return x;
  }

  /// An integer in [lo, hi]; 3.0 counts as an integer, 3.5 does not.
  int integer(int lo, int hi) const {
    const std::string expected = "an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    if (!value_->is_number()) fail("expected " + expected + ", got " + type_phrase(*value_));
    const double x = value_->get<double>();
    if (!std::isfinite(x) || x != std::floor(x)) fail("expected " + expected + ", got " + format_number(x));
    if (x < lo || x > hi) fail("expected " + expected + ", got " + format_number(x));
    return static_cast<int>(x);
  }

  /// An integer in [0, 2^64).
  std::uint64_t unsigned_integer() const {
    const std::string expected = "expected a non-negative integer, got ";
    if (value_->is_number_unsigned()) return value_->get<std::uint64_t>();
    if (!value_->is_number()) fail(expected + type_phrase(*value_));
    const double x = value_->get<double>();
    if (!std::isfinite(x) || x != std::floor(x) || x < 0.0 || x >= 18446744073709551616.0) {
      fail(expected + format_number(x));
    }
    return static_cast<std::uint64_t>(x);
  }

  bool boolean() const {
    if (!value_->is_boolean()) fail("expected a boolean, got " + type_phrase(*value_));
    return value_->get<bool>();
  }

  std::string string() const {
    if (!value_->is_string()) fail("expected a string, got " + type_phrase(*value_));
    return value_->get<std::string>();
  }

  /// A non-empty string naming something.
  std::string name() const {
    std::string text = string();
    if (text.empty()) fail("expected a non-empty name, got an empty string");
    return text;
  }

  /// A string that must be one of `options`.
  template <typename Options>
  std::string one_of(const Options& options) const {
    const std::string text = string();
    if (std::find(std::begin(options), std::end(options), text) == std::end(options)) {
      fail("expected one of " + join_quoted(options) + ", got " + quote_json(text));
    }
    return text;
  }

  /// An array of exactly N numbers, each inside `each`.
  template <int N>
  Eigen::Matrix<double, N, 1> vector(const Range& each = Range::any()) const {
    const std::string expected = "expected an array of " + std::to_string(N) + " numbers, got ";
    if (!value_->is_array()) fail(expected + type_phrase(*value_));
    if (value_->size() != static_cast<std::size_t>(N)) fail(expected + "an array of " + std::to_string(value_->size()));
    Eigen::Matrix<double, N, 1> out;
    for (int i = 0; i < N; ++i) out[i] = element(static_cast<std::size_t>(i)).number(each);
    return out;
  }

  /// An array of at least one number, each inside `each`.
  std::vector<double> numbers(const Range& each = Range::any()) const {
    if (!value_->is_array()) fail("expected an array of numbers, got " + type_phrase(*value_));
    if (value_->empty()) fail("expected a non-empty array of numbers, got an empty array");
    std::vector<double> out;
    for (std::size_t i = 0; i < value_->size(); ++i) out.push_back(element(i).number(each));
    return out;
  }

  /// A path to an existing regular file, resolved against the scene file's folder.
  std::filesystem::path existing_file() const {
    const std::string text = string();
    if (text.empty()) fail("expected a file path, got an empty string");
    const std::filesystem::path resolved = context_->resolve(text);
    std::error_code error;
    const auto status = std::filesystem::status(resolved, error);
    if (!std::filesystem::exists(status)) fail("expected an existing file, but " + resolved.string() + " does not exist");
    if (!std::filesystem::is_regular_file(status)) {
      fail("expected a regular file, but " + resolved.string() + " is not one");
    }
    return resolved;
  }

  // Optional members: `out` keeps its default when the key is absent

  void read(std::string_view key, double& out, const Range& range = Range::any()) const {
    if (const auto node = find(key)) out = node->number(range);
  }
  void read(std::string_view key, float& out, const Range& range) const {
    if (const auto node = find(key)) out = static_cast<float>(node->number(range));
  }
  void read(std::string_view key, int& out, int lo, int hi) const {
    if (const auto node = find(key)) out = node->integer(lo, hi);
  }
  void read(std::string_view key, bool& out) const {
    if (const auto node = find(key)) out = node->boolean();
  }
  void read(std::string_view key, std::string& out) const {
    if (const auto node = find(key)) out = node->string();
  }
  template <int N>
  void read(std::string_view key, Eigen::Matrix<double, N, 1>& out, const Range& each = Range::any()) const {
    if (const auto node = find(key)) out = node->vector<N>(each);
  }
  /// Linear RGB, each channel in [0, 1].
  void read_color(std::string_view key, Eigen::Vector3f& out) const {
    if (const auto node = find(key)) out = node->vector<3>(Range::unit()).cast<float>();
  }

 private:
  Node child(std::string_view key) const {
    return Node((*value_)[std::string(key)], pointer_ + "/" + escape_token(key), *context_);
  }
  Node element(std::size_t index) const {
    return Node((*value_)[index], pointer_ + "/" + std::to_string(index), *context_);
  }

  const json* value_;
  std::string pointer_;
  const Context* context_;
};

/// The name must be one of `names`; `what` is "an object", "a robot", ...
std::string reference(const Node& node, const std::vector<std::string>& names, const std::string& what) {
  const std::string name = node.name();
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    node.fail("expected the name of " + what + " (" +
              (names.empty() ? std::string("the scene has none") : "one of " + join_quoted(names)) + "), got " +
              quote_json(name));
  }
  return name;
}

/// Remembers names of one kind and fails on a repeated one.
class UniqueNames {
 public:
  void add(const std::string& name, const Node& where) {
    const auto [it, inserted] = first_use_.emplace(name, where.pointer());
    if (!inserted) where.fail("expected a unique name, but " + quote_json(name) + " is already used by " + it->second);
    names_.push_back(name);
  }
  const std::vector<std::string>& names() const { return names_; }

 private:
  std::map<std::string, std::string> first_use_;  ///< name -> pointer of the entry that has it
  std::vector<std::string> names_;
};

// ---- Text to document ----

/// Where a byte offset lies in the text: "line L, column C" (1-based).
std::string line_column(const std::string& text, std::size_t offset) {
  const std::size_t end = std::min(offset, text.size());
  std::size_t line = 1;
  std::size_t line_start = 0;
  for (std::size_t i = 0; i < end; ++i) {
    if (text[i] == '\n') {
      ++line;
      line_start = i + 1;
    }
  }
  return "line " + std::to_string(line) + ", column " + std::to_string(end - line_start + 1);
}

/// The exception text without nlohmann's "[json.exception.parse_error.101] " prefix.
std::string parser_message(const json::exception& error) {
  const std::string text = error.what();
  const std::size_t bracket = text.find("] ");
  return bracket == std::string::npos ? text : text.substr(bracket + 2);
}

/// Parses strict JSON. Duplicate keys (which nlohmann would silently resolve to the last) are errors.
json parse_document(const std::string& text, const Context& context) {
  // A stack of open containers tracks the pointer of the value being parsed.
  struct Open {
    bool is_object = false;
    std::string token;  ///< current key or array index
    long index = -1;
    std::set<std::string> keys;
  };
  std::vector<Open> open;
  std::optional<std::string> duplicate_pointer;
  std::string duplicate_key;
  const auto next_element = [&open] {
    if (!open.empty() && !open.back().is_object) open.back().token = std::to_string(++open.back().index);
  };
  const auto callback = [&](int, json::parse_event_t event, json& parsed) {
    switch (event) {
      case json::parse_event_t::object_start:
      case json::parse_event_t::array_start:
        next_element();
        open.emplace_back();
        open.back().is_object = event == json::parse_event_t::object_start;
        break;
      case json::parse_event_t::object_end:
      case json::parse_event_t::array_end:
        if (!open.empty()) open.pop_back();
        break;
      case json::parse_event_t::key: {
        Open& object = open.back();
        object.token = parsed.get<std::string>();
        if (!object.keys.insert(object.token).second && !duplicate_pointer) {
          std::string pointer;
          for (const Open& level : open) pointer += "/" + escape_token(level.token);
          duplicate_pointer = pointer;
          duplicate_key = object.token;
        }
        break;
      }
      case json::parse_event_t::value:
        next_element();
        break;
    }
    return true;
  };

  // Parse, turning the parser's errors into SceneErrors at the root.
  json document;
  try {
    document = json::parse(text, callback);
  } catch (const json::parse_error& error) {
    context.fail("", "expected valid JSON: " + parser_message(error));
  } catch (const json::out_of_range& error) {
    // Number overflow carries no position: find the literal it quotes.
    std::string message = parser_message(error);
    const std::size_t quote = message.find('\'');
    const std::size_t end = message.rfind('\'');
    if (quote != std::string::npos && end > quote) {
      const std::size_t at = text.find(message.substr(quote + 1, end - quote - 1));
      if (at != std::string::npos) message += " at " + line_column(text, at);
    }
    context.fail("", "expected valid JSON: " + message);
  } catch (const json::exception& error) {
    context.fail("", "expected valid JSON: " + parser_message(error));
  }
  if (duplicate_pointer) context.fail(*duplicate_pointer, "duplicate key " + quote_json(duplicate_key) + " in this object");
  return document;
}

// ---- Random ranges ----

/// A value replaced by the random section, for the note on later errors.
struct SampledValue {
  std::string target;          ///< pointer into the scene
  std::string random_pointer;  ///< "/random/<escaped target>"
};

/// Uniform in [lo, hi) from 53 random bits: the same on every standard library.
double sample_uniform(std::mt19937_64& rng, double lo, double hi) {
  const double u = static_cast<double>(rng() >> 11) * 0x1.0p-53;
  return lo + (hi - lo) * u;
}

/// Whether `text` is a syntactically valid non-empty RFC 6901 pointer.
bool is_json_pointer(const std::string& text) {
  if (text.empty() || text.front() != '/') return false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    if (text[i] == '~' && (i + 1 == text.size() || (text[i + 1] != '0' && text[i + 1] != '1'))) return false;
  }
  return true;
}

/// Samples every entry of the document's `random` section into the document, in key order.
std::vector<SampledValue> apply_random(json& document, const Context& context, std::uint64_t seed) {
  if (!document.contains("random")) return {};
  const json ranges = document["random"];
  const Node section(ranges, "/random", context);
  section.expect_object();
  std::mt19937_64 rng(seed);
  std::vector<SampledValue> sampled;
  for (const auto& [target_pointer, spec] : ranges.items()) {
    const Node entry(spec, "/random/" + escape_token(target_pointer), context);

    // Find the target value, which must be a number or an array of numbers.
    if (!is_json_pointer(target_pointer)) {
      entry.fail("expected a JSON pointer such as \"/objects/0/mass_kg\" as the key, got " + quote_json(target_pointer));
    }
    if (target_pointer == "/seed" || target_pointer == "/random" || target_pointer.starts_with("/random/")) {
      entry.fail("expected a pointer outside /seed and /random, got " + quote_json(target_pointer));
    }
    json* target = nullptr;
    try {
      const json::json_pointer pointer(target_pointer);
      if (document.contains(pointer)) target = &document.at(pointer);
    } catch (const json::exception&) {
      target = nullptr;
    }
    const std::string expected_target = "expected a pointer to a number or an array of numbers in the scene, but ";
    if (target == nullptr) entry.fail(expected_target + "nothing is at " + target_pointer);
    const bool numeric_array = target->is_array() && !target->empty() &&
                               std::all_of(target->begin(), target->end(), [](const json& x) { return x.is_number(); });
    if (!target->is_number() && !numeric_array) {
      entry.fail(expected_target + target_pointer + " holds " + type_phrase(*target));
    }

    // Read [lo, hi] shaped like the target.
    entry.expect_keys({"uniform", "add_uniform"});
    const std::string mode = entry.exactly_one_of({"uniform", "add_uniform"});
    const Node bounds = entry.at(mode);
    const std::vector<Node> lo_hi = bounds.elements();
    if (lo_hi.size() != 2) bounds.fail("expected [lo, hi], got an array of " + std::to_string(lo_hi.size()));
    std::vector<double> lo;
    std::vector<double> hi;
    if (target->is_number()) {
      lo = {lo_hi[0].number()};
      hi = {lo_hi[1].number()};
    } else {
      lo = lo_hi[0].numbers();
      hi = lo_hi[1].numbers();
      for (const Node* side : {&lo_hi[0], &lo_hi[1]}) {
        if (side->value().size() != target->size()) {
          side->fail("expected " + std::to_string(target->size()) + " numbers (like " + target_pointer + "), got " +
                     std::to_string(side->value().size()));
        }
      }
    }
    for (std::size_t i = 0; i < lo.size(); ++i) {
      if (lo[i] > hi[i]) {
        bounds.fail("expected lo <= hi, got lo " + format_number(lo[i]) + " > hi " + format_number(hi[i]) +
                    (target->is_number() ? "" : " at index " + std::to_string(i)));
      }
    }

    // Draw and write back: replace or add.
    const auto draw = [&](json& value, std::size_t i) {
      const double x = sample_uniform(rng, lo[i], hi[i]);
      value = mode == "uniform" ? x : value.get<double>() + x;
    };
    if (target->is_number()) {
      draw(*target, 0);
    } else {
      for (std::size_t i = 0; i < target->size(); ++i) draw((*target)[i], i);
    }
    sampled.push_back({target_pointer, entry.pointer()});
  }
  return sampled;
}

// ---- Geometry ----

/// R = Rz(yaw) Ry(pitch) Rx(roll), angles in degrees.
Eigen::Matrix3d rotation_from_rpy_deg(const Eigen::Vector3d& rpy_deg) {
  const Eigen::Vector3d rpy_rad = rpy_deg * std::numbers::pi / 180.0;
  return (Eigen::AngleAxisd(rpy_rad.z(), Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(rpy_rad.y(), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rpy_rad.x(), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

/// {"position": [x, y, z], "rpy_deg": [r, p, y]}.
Eigen::Isometry3d read_pose(const Node& node) {
  node.expect_keys({"position", "rpy_deg"});
  Eigen::Vector3d rpy_deg = Eigen::Vector3d::Zero();
  node.read("rpy_deg", rpy_deg);
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.translation() = node.at("position").vector<3>();
  T.linear() = rotation_from_rpy_deg(rpy_deg);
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
  }
  return shape;
}

Surface read_surface(const Node& node) {
  return node.one_of(std::array{"matte", "reflective"}) == "matte" ? Surface::Matte : Surface::Reflective;
}

ObjectSpec read_object(const Node& node) {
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
  object.T_world_object = read_pose(node.at("pose"));
  return object;
}

void read_physics(const Node& node, PhysicsSpec& physics) {
  node.expect_keys({"dt_s", "solver_iterations", "gravity_mps2"});
  node.read("dt_s", physics.dt_s, Range::interval(0.0, true, 0.01, false));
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

RobotSpec read_robot(const Node& node) {
  node.expect_keys({"name", "urdf", "base", "q_home_rad", "gripper_width_m", "motor_max_torque_nm", "grip_force_n",
                    "script", "grasp"});
  RobotSpec robot;
  robot.name = node.at("name").name();
  robot.urdf_file = node.at("urdf").existing_file();
  if (const auto base = node.find("base")) robot.T_world_base = read_pose(*base);

  // Home configuration; its length is the number of arm joints.
  robot.q_home_rad = node.at("q_home_rad").numbers();
  const std::size_t dof = robot.q_home_rad.size();
  node.read("gripper_width_m", robot.gripper_width_home_m, Range::non_negative());
  robot.motor_max_torque_nm = default_motor_torques_nm(dof);
  if (const auto torques = node.find("motor_max_torque_nm")) {
    robot.motor_max_torque_nm = torques->numbers(Range::positive());
    expect_joint_count(*torques, robot.motor_max_torque_nm.size(), dof);
  }
  node.read("grip_force_n", robot.grip_force_n, Range::positive());

  // Keyframes strictly increasing in time; the gripper keeps its last width unless given.
  if (const auto script = node.find("script")) {
    double gripper_width_m = robot.gripper_width_home_m;
    for (const Node& entry : script->elements()) {
      entry.expect_keys({"t_s", "q_rad", "gripper_width_m"});
      JointKeyframe keyframe;
      keyframe.t_s = entry.at("t_s").number(robot.script.empty()
                                                ? Range::non_negative()
                                                : Range::above(robot.script.back().t_s, "the previous keyframe's t_s"));
      const Node q = entry.at("q_rad");
      keyframe.q_rad = q.numbers();
      expect_joint_count(q, keyframe.q_rad.size(), dof);
      entry.read("gripper_width_m", gripper_width_m, Range::non_negative());
      keyframe.gripper_width_m = gripper_width_m;
      robot.script.push_back(std::move(keyframe));
    }
  }
  return robot;
}

// ---- The grasp controller's settings ----

/// A numeric setting: its key, the member it fills and the accepted range.
template <typename Config>
struct NumberSetting {
  std::string_view key;
  double Config::*member;
  Range range;
};
template <typename Config>
struct IntSetting {
  std::string_view key;
  int Config::*member;
  int lo, hi;
};

/// Reads an object made only of the listed settings (plus `extra` keys the caller reads itself).
template <typename Config>
void read_settings(const Node& node, Config& config, const std::vector<NumberSetting<Config>>& numbers,
                   const std::vector<IntSetting<Config>>& integers, std::vector<std::string_view> extra = {}) {
  std::vector<std::string_view> keys = std::move(extra);
  for (const auto& s : numbers) keys.push_back(s.key);
  for (const auto& s : integers) keys.push_back(s.key);
  node.expect_keys(keys);
  for (const auto& s : numbers) node.read(s.key, config.*(s.member), s.range);
  for (const auto& s : integers) node.read(s.key, config.*(s.member), s.lo, s.hi);
}

void read_grasp_settings(const Node& node, grasp::GraspConfig& config) {
  using G = grasp::GraspConfig;
  using O = grasp::ObserverConfig;
  using M = grasp::BacksteppingConfig;
  using I = grasp::PoseIkConfig;
  const Range positive = Range::positive(), non_negative = Range::non_negative(), any = Range::any();
  read_settings<G>(node, config,
                   {{"control_rate_hz", &G::control_rate_hz, Range::interval(0.0, true, 1000.0, false)},
                    {"pregrasp_distance_m", &G::pregrasp_distance_m, non_negative},
                    {"pregrasp_speed_mps", &G::pregrasp_speed_mps, positive},
                    {"grasp_position_tolerance_m", &G::grasp_position_tolerance_m, positive},
                    {"switch_improvement_m", &G::switch_improvement_m, non_negative},
                    {"switch_posture_rad", &G::switch_posture_rad, non_negative},
                    {"posture_window_m", &G::posture_window_m, non_negative},
                    {"gripper_open_m", &G::gripper_open_m, non_negative},
                    {"gripper_closed_m", &G::gripper_closed_m, non_negative},
                    {"close_min_s", &G::close_min_s, non_negative},
                    {"close_settle_s", &G::close_settle_s, non_negative},
                    {"finger_stopped_mps", &G::finger_stopped_mps, positive},
                    {"min_grip_width_m", &G::min_grip_width_m, non_negative},
                    {"grip_width_slack_m", &G::grip_width_slack_m, non_negative},
                    {"verify_lift_m", &G::verify_lift_m, non_negative},
                    {"verify_follow_fraction", &G::verify_follow_fraction, Range::unit()},
                    {"lift_m", &G::lift_m, non_negative},
                    {"lift_speed_mps", &G::lift_speed_mps, positive},
                    {"lift_rise_fraction", &G::lift_rise_fraction, Range::interval(0.0, true, 1.0, false)},
                    {"slip_width_m", &G::slip_width_m, positive},
                    {"drop_distance_m", &G::drop_distance_m, positive},
                    {"disturbance_rad", &G::disturbance_rad, positive},
                    {"lost_timeout_s", &G::lost_timeout_s, positive},
                    {"lost_backoff_s", &G::lost_backoff_s, positive},
                    {"stall_s", &G::stall_s, positive},
                    {"stall_progress_rad", &G::stall_progress_rad, non_negative},
                    {"detour_clearance_m", &G::detour_clearance_m, non_negative},
                    {"no_grasp_timeout_s", &G::no_grasp_timeout_s, positive},
                    {"carry_speed_mps", &G::carry_speed_mps, positive},
                    {"carry_turn_rate_rad_s", &G::carry_turn_rate_rad_s, positive},
                    {"carry_tolerance_m", &G::carry_tolerance_m, positive},
                    {"carry_turn_tolerance_rad", &G::carry_turn_tolerance_rad, positive},
                    {"symmetry_tolerance_m", &G::symmetry_tolerance_m, non_negative},
                    {"carry_settle_s", &G::carry_settle_s, non_negative},
                    {"carry_plan_s", &G::carry_plan_s, non_negative},
                    {"present_settle_s", &G::present_settle_s, non_negative},
                    {"release_s", &G::release_s, non_negative},
                    {"release_gap_m", &G::release_gap_m, non_negative},
                    {"retarget_m", &G::retarget_m, positive},
                    {"retarget_rad", &G::retarget_rad, positive}},
                   {{"max_retries", &G::max_retries, 0, 1000},
                    {"chosen_patience_ticks", &G::chosen_patience_ticks, 0, 100000},
                    {"pregrasp_waypoints", &G::pregrasp_waypoints, 1, 100},
                    {"max_blocked_approaches", &G::max_blocked_approaches, 1, 1000},
                    {"max_blocked_candidates", &G::max_blocked_candidates, 0, 100000},
                    {"carry_replans", &G::carry_replans, 0, 100}},
                   {"observer", "motion", "ik"});
  if (config.gripper_closed_m > config.gripper_open_m) {
    node.fail("expected gripper_closed_m <= gripper_open_m, got " + format_number(config.gripper_closed_m) + " > " +
              format_number(config.gripper_open_m));
  }
  if (const auto observer = node.find("observer")) {
    read_settings<O>(*observer, config.observer,
                     {{"alpha_ticks", &O::alpha_ticks, positive},
                      {"step_regularization", &O::step_regularization, positive},
                      {"lambda_position", &O::lambda_position, non_negative},
                      {"lambda_alignment", &O::lambda_alignment, non_negative},
                      {"lambda_collision", &O::lambda_collision, non_negative},
                      {"lambda_limits", &O::lambda_limits, non_negative},
                      {"lambda_home", &O::lambda_home, non_negative},
                      {"lambda_random", &O::lambda_random, non_negative},
                      {"margin_arm_m", &O::margin_arm_m, any},
                      {"margin_hand_m", &O::margin_hand_m, any},
                      {"margin_table_m", &O::margin_table_m, any},
                      {"margin_robot_m", &O::margin_robot_m, any},
                      {"limit_margin_rad", &O::limit_margin_rad, non_negative},
                      {"max_step_rad", &O::max_step_rad, positive},
                      {"min_damping", &O::min_damping, positive},
                      {"max_damping", &O::max_damping, positive},
                      {"damping_decrease", &O::damping_decrease, Range::interval(0.0, true, 1.0, false)},
                      {"damping_increase", &O::damping_increase, Range::above(1.0, "a rejected step must raise the damping")},
                      {"closing_axis_window_deg", &O::closing_axis_window_deg, Range::interval(0.0, true, 90.0, true)},
                      {"ranking_tie_m", &O::ranking_tie_m, non_negative},
                      {"max_opening_m", &O::max_opening_m, positive},
                      {"opening_tolerance_m", &O::opening_tolerance_m, non_negative},
                      {"max_penetration_m", &O::max_penetration_m, non_negative},
                      {"min_approach_down", &O::min_approach_down, Range::alignment()},
                      {"min_approach_alignment", &O::min_approach_alignment, Range::alignment()}},
                     {{"candidates", &O::candidates, 1, 1000}, {"reseed_age_ticks", &O::reseed_age_ticks, 1, 1000000}});
  }
  if (const auto motion = node.find("motion")) {
    read_settings<M>(*motion, config.motion,
                     {{"tau_rad", &M::tau_rad, positive},
                      {"speed_radps", &M::speed_radps, positive},
                      {"velocity_fraction", &M::velocity_fraction, Range::interval(0.0, true, 1.0, false)},
                      {"margin_arm_m", &M::margin_arm_m, any},
                      {"margin_hand_m", &M::margin_hand_m, any},
                      {"margin_finger_m", &M::margin_finger_m, any},
                      {"margin_table_m", &M::margin_table_m, any},
                      {"margin_robot_m", &M::margin_robot_m, any},
                      {"arrived_rad", &M::arrived_rad, positive}},
                     {});
  }
  if (const auto ik = node.find("ik")) {
    read_settings<I>(*ik, config.ik,
                     {{"damping", &I::damping, positive},
                      {"orientation_weight_m", &I::orientation_weight_m, positive},
                      {"max_step_rad", &I::max_step_rad, positive},
                      {"tolerance_m", &I::tolerance_m, positive}},
                     {{"iterations", &I::iterations, 1, 1000}});
  }
}

void read_success(const Node& node, SuccessSpec& success) {
  node.expect_keys({"lift_m", "goal_tolerance_m"});
  node.read("lift_m", success.lift_m, Range::non_negative());
  node.read("goal_tolerance_m", success.goal_tolerance_m, Range::positive());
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

/// Link names of a URDF (comments skipped); empty when the file cannot be read. A plain scan of
/// the <link name="..."> tags: the robot loader parses the URDF fully, this only checks references.
std::vector<std::string> urdf_link_names(const std::filesystem::path& urdf_file) {
  std::ifstream in(urdf_file);
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  std::vector<std::string> names;
  std::size_t at = 0;
  while ((at = text.find('<', at)) != std::string::npos) {
    // Skip comments whole.
    if (text.compare(at, 4, "<!--") == 0) {
      const std::size_t end = text.find("-->", at + 4);
      if (end == std::string::npos) break;
      at = end + 3;
      continue;
    }
    // A <link ...> tag: read its name attribute.
    const std::size_t tag_end = text.find('>', at);
    if (tag_end == std::string::npos) break;
    const bool is_link = text.compare(at, 5, "<link") == 0 && at + 5 < text.size() &&
                         std::isspace(static_cast<unsigned char>(text[at + 5]));
    if (is_link) {
      const std::string tag = text.substr(at, tag_end - at);
      for (std::size_t key = tag.find("name"); key != std::string::npos; key = tag.find("name", key + 4)) {
        std::size_t i = key + 4;
        while (i < tag.size() && std::isspace(static_cast<unsigned char>(tag[i]))) ++i;
        if (i >= tag.size() || tag[i] != '=' || !std::isspace(static_cast<unsigned char>(tag[key - 1]))) continue;
        ++i;
        while (i < tag.size() && std::isspace(static_cast<unsigned char>(tag[i]))) ++i;
        if (i >= tag.size() || (tag[i] != '"' && tag[i] != '\'')) continue;
        const std::size_t close = tag.find(tag[i], i + 1);
        if (close == std::string::npos) break;
        names.push_back(tag.substr(i + 1, close - i - 1));
        break;
      }
    }
    at = tag_end + 1;
  }
  return names;
}

/// Names of the things a perturbation may refer to, and the "after" references to resolve later.
struct Timeline {
  const Scene& scene;
  std::vector<std::string> object_names;
  std::vector<std::string> robot_names;
  std::vector<std::pair<std::size_t, std::string>> after_pointers;  ///< perturbation index, pointer of "after"
};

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
      when.expect_keys({"phase", "robot"});
      trigger.kind = Trigger::Kind::Phase;
      trigger.phase = when.at("phase").one_of(phase_names());
      if (const auto robot = when.find("robot")) trigger.robot = reference(*robot, timeline.robot_names, "a robot");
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
  move.T_world_goal = read_pose(node.at("goal"));
  node.read("duration_s", move.duration_s, Range::positive());
  node.read("max_force_n", move.max_force_n, Range::positive());
  move.hand = read_hand(node);
  return move;
}

DisplaceArm read_displace(const Node& node, const Timeline& timeline) {
  DisplaceArm displace;
  displace.robot = reference(node.at("robot"), timeline.robot_names, "a robot");

  // The link must exist in that robot's URDF.
  const Node link = node.at("link");
  displace.link = link.name();
  const RobotSpec& robot = timeline.scene.robots[*timeline.scene.find_robot(displace.robot)];
  const std::vector<std::string> links = urdf_link_names(robot.urdf_file);
  if (links.empty()) {
    link.fail("expected a link of robot " + quote_json(robot.name) + ", but " + robot.urdf_file.string() +
              " has no <link> elements");
  }
  if (std::find(links.begin(), links.end(), displace.link) == links.end()) {
    link.fail("expected a link of robot " + quote_json(robot.name) + " (one of " + join_quoted(links) + "), got " +
              quote_json(displace.link));
  }

  node.read("offset_m", displace.offset_m);
  node.read("displacement_m", displace.displacement_m);
  node.read("move_s", displace.move_s, Range::positive());
  node.read("hold_s", displace.hold_s, Range::non_negative());
  node.read("stiffness_n_per_m", displace.stiffness_n_per_m, Range::positive());
  node.read("damping_n_s_per_m", displace.damping_n_s_per_m, Range::non_negative());
  node.read("max_force_n", displace.max_force_n, Range::positive());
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
      {"occluder", {"shape", "color_rgb", "waypoints_m", "segment_s", "hold_s", "collides"}}};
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

// ---- The trackers' settings (the "tracker" section) ----
//
// Every key is the name of the member it sets in perception/tracker_config.hpp; an absent key keeps
// the struct's default.

/// The settings of one struct that the tracker section reads: numbers, integers and flags.
template <typename Config>
struct TrackerSettings {
  struct Real {
    std::string_view key;
    double Config::*member;
    Range range;
  };
  struct Whole {
    std::string_view key;
    int Config::*member;
    int lo, hi;
  };
  struct Flag {
    std::string_view key;
    bool Config::*member;
  };
  std::vector<Real> reals;
  std::vector<Whole> wholes;
  std::vector<Flag> flags;
  std::vector<std::string_view> other_keys;  ///< read by the caller (strings, arrays, objects)

  /// Checks the keys of `node`, then reads every listed member that is present.
  void read(const Node& node, Config& config) const {
    std::vector<std::string_view> keys;
    for (const Real& s : reals) keys.push_back(s.key);
    for (const Whole& s : wholes) keys.push_back(s.key);
    for (const Flag& s : flags) keys.push_back(s.key);
    keys.insert(keys.end(), other_keys.begin(), other_keys.end());
    node.expect_keys(keys);
    for (const Real& s : reals) node.read(s.key, config.*(s.member), s.range);
    for (const Whole& s : wholes) node.read(s.key, config.*(s.member), s.lo, s.hi);
    for (const Flag& s : flags) node.read(s.key, config.*(s.member));
  }
};

/// Fails at `node` unless small <= large ("expected a <= b, got 3 > 2").
void expect_ordered(const Node& node, std::string_view small_key, double small, std::string_view large_key,
                    double large) {
  if (small > large) {
    node.fail("expected " + std::string(small_key) + " <= " + std::string(large_key) + ", got " +
              format_number(small) + " > " + format_number(large));
  }
}

void read_thor_settings(const Node& node, perception::ThorConfig& config) {
  using C = perception::ThorConfig;
  TrackerSettings<C>{.reals = {{"lower_bound_l", &C::lower_bound_l, Range::unit()},
                               {"min_lower_bound", &C::min_lower_bound, Range::interval(-1.0, false, 1.0, false)},
                               {"min_fill_residual", &C::min_fill_residual, Range::unit()},
                               {"min_relative_det_gain", &C::min_relative_det_gain, Range::non_negative()}},
                     .wholes = {{"lt_capacity", &C::lt_capacity, 1, 64},
                                {"st_capacity", &C::st_capacity, 1, 64},
                                {"st_update_interval_frames", &C::st_update_interval_frames, 1, 1000000}},
                     .flags = {{"dynamic_lower_bound", &C::dynamic_lower_bound}},
                     .other_keys = {}}
      .read(node, config);
}

void read_siamese_settings(const Node& node, perception::SiameseConfig& config) {
  using C = perception::SiameseConfig;
  const Range unit = Range::unit();
  TrackerSettings<C>{.reals = {{"context_amount", &C::context_amount, Range::non_negative()},
                               {"context_weight", &C::context_weight, unit},
                               {"mask_inset_cells", &C::mask_inset_cells, Range::non_negative()},
                               {"scale_penalty", &C::scale_penalty, Range::interval(0.0, true, 1.0, false)},
                               {"scale_learning_rate", &C::scale_learning_rate, unit},
                               {"window_influence", &C::window_influence, unit},
                               {"score_threshold", &C::score_threshold, unit},
                               {"update_score_threshold", &C::update_score_threshold, unit},
                               {"min_box_side_px", &C::min_box_side_px, Range::positive()},
                               {"redetect_image_padding", &C::redetect_image_padding, Range::non_negative()}},
                     .wholes = {{"template_size_px", &C::template_size_px, 8, 1024},
                                {"search_size_px", &C::search_size_px, 8, 4096}},
                     .flags = {},
                     .other_keys = {"scales"}}
      .read(node, config);
  // Search scales: positive and increasing.
  if (const auto scales = node.find("scales")) {
    std::vector<double> values;
    for (const Node& scale : scales->elements()) {
      values.push_back(scale.number(values.empty() ? Range::positive() : Range::above(values.back(), "the previous scale")));
    }
    if (values.empty()) scales->fail("expected a non-empty array of numbers, got an empty array");
    config.scales = std::move(values);
  }
  expect_ordered(node, "template_size_px", config.template_size_px, "search_size_px", config.search_size_px);
}

void read_feature_settings(const Node& node, perception::GradientColourConfig& config) {
  using C = perception::GradientColourConfig;
  TrackerSettings<C>{.reals = {{"gradient_noise_floor", &C::gradient_noise_floor, Range::non_negative()},
                               {"gradient_clip", &C::gradient_clip, Range::positive()},
                               {"colour_weight", &C::colour_weight, Range::non_negative()}},
                     .wholes = {{"cell_size_px", &C::cell_size_px, 1, 64}, {"orientation_bins", &C::orientation_bins, 1, 64}},
                     .flags = {{"smooth_cells", &C::smooth_cells}},
                     .other_keys = {}}
      .read(node, config);
}

void read_mask_settings(const Node& node, perception::MaskConfig& config) {
  using C = perception::MaskConfig;
  TrackerSettings<C>{.reals = {{"depth_band_m", &C::depth_band_m, Range::positive()},
                               {"occluder_margin_m", &C::occluder_margin_m, Range::positive()},
                               {"table_margin_m", &C::table_margin_m, Range::non_negative()},
                               {"colour_min_ratio", &C::colour_min_ratio, Range::non_negative()},
                               {"colour_neighbour_weight", &C::colour_neighbour_weight, Range::unit()}},
                     .wholes = {{"splat_radius_px", &C::splat_radius_px, 0, 50},
                                {"hole_fill_px", &C::hole_fill_px, 0, 101},
                                {"colour_bins", &C::colour_bins, 2, 64}},
                     .flags = {{"use_colour", &C::use_colour}},
                     .other_keys = {}}
      .read(node, config);
}

void read_registration_settings(const Node& node, perception::RegistrationSetting& config) {
  using C = perception::RegistrationSetting;
  TrackerSettings<C>{.reals = {{"max_correspondence_distance_m", &C::max_correspondence_distance_m, Range::positive()},
                               {"translation_eps_m", &C::translation_eps_m, Range::positive()},
                               {"rotation_eps_rad", &C::rotation_eps_rad, Range::positive()},
                               {"plane_epsilon", &C::plane_epsilon, Range::interval(0.0, true, 1.0, false)}},
                     .wholes = {{"max_iterations", &C::max_iterations, 1, 1000},
                                {"covariance_neighbors", &C::covariance_neighbors, 3, 100}},
                     .flags = {},
                     .other_keys = {}}
      .read(node, config);
}

void read_thor_gicp_settings(const Node& node, perception::ThorGicpConfig& config) {
  using C = perception::ThorGicpConfig;
  const Range positive = Range::positive(), non_negative = Range::non_negative(), unit = Range::unit();
  const Range half_turn = Range::interval(0.0, false, std::numbers::pi, false);
  TrackerSettings<C>{.reals = {{"voxel_leaf_m", &C::voxel_leaf_m, positive},
                               {"template_margin_m", &C::template_margin_m, non_negative},
                               {"relaxed_mask_fraction", &C::relaxed_mask_fraction, unit},
                               {"relaxed_depth_band_m", &C::relaxed_depth_band_m, positive},
                               {"max_jump_m", &C::max_jump_m, positive},
                               {"max_turn_rad", &C::max_turn_rad, half_turn},
                               {"fast_motion_m", &C::fast_motion_m, non_negative},
                               {"fast_turn_rad", &C::fast_turn_rad, half_turn},
                               {"min_score_2d", &C::min_score_2d, unit},
                               {"max_rmse_m", &C::max_rmse_m, positive},
                               {"min_inlier_ratio", &C::min_inlier_ratio, unit},
                               {"see_through_band_m", &C::see_through_band_m, positive},
                               {"max_see_through_fraction", &C::max_see_through_fraction, Range::interval(0.0, true, 1.0, false)},
                               {"max_table_penetration_m", &C::max_table_penetration_m, non_negative},
                               {"free_direction_eigenvalue", &C::free_direction_eigenvalue, unit},
                               {"free_rotation_eigenvalue", &C::free_rotation_eigenvalue, unit},
                               {"max_free_shift_m", &C::max_free_shift_m, non_negative},
                               {"max_hidden_for_free_hold", &C::max_hidden_for_free_hold, unit},
                               {"recovery_region_inflation", &C::recovery_region_inflation,
                                Range::interval(1.0, false, std::numeric_limits<double>::infinity(), false)},
                               {"recovery_tie_cost", &C::recovery_tie_cost, non_negative}},
                     .wholes = {{"pixel_stride", &C::pixel_stride, 1, 64},
                                {"min_points", &C::min_points, 1, 1000000},
                                {"see_through_window_px", &C::see_through_window_px, 0, 50},
                                {"bad_frames_to_lost", &C::bad_frames_to_lost, 1, 1000000}},
                     .flags = {{"complete_back_half_turn", &C::complete_back_half_turn},
                               {"recover_with_hypotheses", &C::recover_with_hypotheses}},
                     .other_keys = {"registration_backend", "siamese", "thor", "features", "mask", "registration"}}
      .read(node, config);
  if (const auto backend = node.find("registration_backend")) {
    config.registration_backend = backend->one_of(std::array{"fast", "pcl"}) == "pcl" ? perception::RegistrationBackend::Pcl
                                                                                     : perception::RegistrationBackend::Fast;
  }
  if (const auto siamese = node.find("siamese")) read_siamese_settings(*siamese, config.siamese);
  if (const auto thor = node.find("thor")) read_thor_settings(*thor, config.thor);
  if (const auto features = node.find("features")) read_feature_settings(*features, config.features);
  if (const auto mask = node.find("mask")) read_mask_settings(*mask, config.mask);
  if (const auto registration = node.find("registration")) read_registration_settings(*registration, config.registration);
}

void read_particle_settings(const Node& node, perception::ParticleFilterConfig& config) {
  using C = perception::ParticleFilterConfig;
  const Range positive = Range::positive(), non_negative = Range::non_negative(), unit = Range::unit();
  TrackerSettings<C>{.reals = {{"kld_delta", &C::kld_delta, Range::interval(0.0, true, 1.0, true)},
                               {"kld_epsilon", &C::kld_epsilon, positive},
                               {"bin_size_m", &C::bin_size_m, positive},
                               {"bin_size_rad", &C::bin_size_rad, positive},
                               {"step_sigma_m", &C::step_sigma_m, non_negative},
                               {"step_rotation_variance_factor", &C::step_rotation_variance_factor, non_negative},
                               {"initial_noise_variance", &C::initial_noise_variance, non_negative},
                               {"resample_likelihood_threshold", &C::resample_likelihood_threshold, unit},
                               {"motion_ratio", &C::motion_ratio, unit},
                               {"alpha", &C::alpha, non_negative},
                               {"coherence_max_distance_m", &C::coherence_max_distance_m, positive},
                               {"distance_coherence_weight_per_m2", &C::distance_coherence_weight_per_m2, positive},
                               {"reference_voxel_leaf_m", &C::reference_voxel_leaf_m, positive},
                               {"observation_voxel_leaf_m", &C::observation_voxel_leaf_m, positive},
                               {"table_margin_m", &C::table_margin_m, non_negative},
                               {"crop_half_size_m", &C::crop_half_size_m, positive},
                               {"reference_box_margin_m", &C::reference_box_margin_m, non_negative},
                               {"min_fit_ratio", &C::min_fit_ratio, unit}},
                     .wholes = {{"max_particles", &C::max_particles, 1, 100000},
                                {"initial_particles", &C::initial_particles, 1, 100000},
                                {"min_particles", &C::min_particles, 0, 100000},
                                {"iterations", &C::iterations, 1, 100},
                                {"threads", &C::threads, 1, 256},
                                {"pixel_stride", &C::pixel_stride, 1, 64},
                                {"min_observed_points", &C::min_observed_points, 0, 1000000}},
                     .flags = {{"reseed_at_guess_when_lost", &C::reseed_at_guess_when_lost}},
                     .other_keys = {}}
      .read(node, config);
  expect_ordered(node, "initial_particles", config.initial_particles, "max_particles", config.max_particles);
  expect_ordered(node, "min_particles", config.min_particles, "max_particles", config.max_particles);
}

void read_detection_settings(const Node& node, perception::DetectionConfig& config) {
  using C = perception::DetectionConfig;
  const Range positive = Range::positive();
  TrackerSettings<C>{.reals = {{"plane_inlier_distance_m", &C::plane_inlier_distance_m, positive},
                               {"min_plane_inlier_ratio", &C::min_plane_inlier_ratio, Range::unit()},
                               {"table_check_distance_m", &C::table_check_distance_m, positive},
                               {"table_check_angle_rad", &C::table_check_angle_rad,
                                Range::interval(0.0, true, std::numbers::pi, false)},
                               {"min_height_m", &C::min_height_m, Range::non_negative()},
                               {"cluster_distance_m", &C::cluster_distance_m, positive},
                               {"max_object_size_m", &C::max_object_size_m, positive},
                               {"top_percentile", &C::top_percentile, Range::unit()}},
                     .wholes = {{"pixel_stride", &C::pixel_stride, 1, 64},
                                {"ransac_iterations", &C::ransac_iterations, 1, 100000},
                                {"ransac_pixel_stride", &C::ransac_pixel_stride, 1, 64},
                                {"min_cluster_points", &C::min_cluster_points, 1, 1000000}},
                     .flags = {},
                     .other_keys = {"plane_source", "table_z_m", "ransac_seed"}}
      .read(node, config);
  if (const auto source = node.find("plane_source")) {
    config.plane_source = source->one_of(std::array{"ransac", "known_height"}) == "ransac"
                              ? perception::TablePlaneSource::Ransac
                              : perception::TablePlaneSource::KnownHeight;
  }
  if (const auto z = node.find("table_z_m")) config.table_z_m = z->number();
  if (const auto seed = node.find("ransac_seed")) config.ransac_seed = seed->unsigned_integer();
  if (config.plane_source == perception::TablePlaneSource::KnownHeight && !config.table_z_m) {
    node.fail("expected \"table_z_m\" with plane_source \"known_height\"");
  }
}

/// The "tracker" section: {"thor_gicp": {...}, "particle": {...}, "detection": {...}}.
void read_tracker_settings(const Node& node, perception::TrackerConfig& config) {
  node.expect_keys({"thor_gicp", "particle", "detection"});
  if (const auto thor_gicp = node.find("thor_gicp")) read_thor_gicp_settings(*thor_gicp, config.thor_gicp);
  if (const auto particle = node.find("particle")) read_particle_settings(*particle, config.particle);
  if (const auto detection = node.find("detection")) read_detection_settings(*detection, config.detection);
}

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
    scene.objects.push_back(read_object(entry));
    object_names.add(scene.objects.back().name, entry.at("name"));
  }
  if (scene.objects.empty()) objects.fail("expected at least one object, got an empty array");

  // Robots: any number, unique names.
  UniqueNames robot_names;
  if (const auto robots = root.find("robots")) {
    for (const Node& entry : robots->elements()) {
      scene.robots.push_back(read_robot(entry));
      robot_names.add(scene.robots.back().name, entry.at("name"));
      // The grasp task names an object of the scene; a robot is scripted or grasps, not both.
      if (const auto task = entry.find("grasp")) {
        task->expect_keys({"object", "carry_to", "give_to", "take_from", "height_fraction", "min_approach_alignment"});
        if (entry.has("script")) task->fail("expected either \"script\" or \"grasp\" for a robot, got both");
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
        scene.robots.back().grasp = grasp_task;
      }
    }
  }
  // Hand-over partners name other robots of the scene, and each other.
  if (const auto robots = root.find("robots")) {
    const std::vector<Node> entries = robots->elements();
    for (std::size_t r = 0; r < scene.robots.size(); ++r) {
      if (!scene.robots[r].grasp) continue;
      const GraspTask& task = *scene.robots[r].grasp;
      std::vector<std::string> others;
      for (const RobotSpec& other : scene.robots) {
        if (other.name != scene.robots[r].name) others.push_back(other.name);
      }
      const Node task_node = entries[r].at("grasp");
      if (!task.give_to.empty()) {
        const std::string to = reference(task_node.at("give_to"), others, "another robot");
        const auto& partner = scene.robots[*scene.find_robot(to)].grasp;
        if (!partner || partner->take_from != scene.robots[r].name || partner->object != task.object) {
          task_node.at("give_to").fail("expected robot " + quote_json(to) + " to have a grasp task with \"take_from\": " +
                                       quote_json(scene.robots[r].name) + " and the same object");
        }
      }
      if (!task.take_from.empty()) {
        const std::string from = reference(task_node.at("take_from"), others, "another robot");
        const auto& partner = scene.robots[*scene.find_robot(from)].grasp;
        if (!partner || partner->give_to != scene.robots[r].name) {
          task_node.at("take_from").fail("expected robot " + quote_json(from) + " to have a grasp task with \"give_to\": " +
                                         quote_json(scene.robots[r].name));
        }
      }
    }
  }
  if (const auto settings = root.find("grasp")) read_grasp_settings(*settings, scene.grasp);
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
                      .after_pointers = {}};
    UniqueNames names;
    const std::vector<Node> entries = perturbations->elements();
    for (std::size_t i = 0; i < entries.size(); ++i) {
      scene.perturbations.push_back(read_perturbation(entries[i], i, timeline));
      names.add(scene.perturbations.back().name, entries[i].has("name") ? entries[i].at("name") : entries[i]);
    }
    resolve_after(context, scene.perturbations, timeline);
  }
  return scene;
}

}  // namespace

std::string PerturbationSpec::type_name() const { return std::string(kPerturbationTypes.at(action.index())); }

std::optional<std::size_t> Scene::find_object(const std::string& object_name) const {
  for (std::size_t i = 0; i < objects.size(); ++i) {
    if (objects[i].name == object_name) return i;
  }
  return std::nullopt;
}

std::optional<std::size_t> Scene::find_robot(const std::string& robot_name) const {
  for (std::size_t i = 0; i < robots.size(); ++i) {
    if (robots[i].name == robot_name) return i;
  }
  return std::nullopt;
}

const CameraSpec* Scene::camera_with_role(CameraSpec::Role role) const {
  for (const CameraSpec& camera : cameras) {
    if (camera.role == role) return &camera;
  }
  return nullptr;
}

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

}  // namespace thorgrasp::physics
