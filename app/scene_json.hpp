#pragma once
// The validating JSON reader of the scene loader (internal to app/scene_*.cpp): a Node walks the
// parsed document and keeps the RFC 6901 pointer of the value it looks at. Every read checks the
// type, the range and the allowed keys, and throws SceneError(file, pointer, message) at the first
// problem. Absent optional keys leave the defaults of the structs untouched, so the defaults live
// in one place (app/scene.hpp, physics/world_spec.hpp and the settings headers).

#include <nlohmann/json.hpp>

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include "app/scene.hpp"

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

/// Largest magnitude accepted for any real number: catches typos such as 1e30 for a mass.
constexpr double kMaxMagnitude = 1e6;

// ---- Message formatting ----

/// Shortest text that reads back as the same double ("0.1", "-2", "1e+12", "inf").
inline std::string format_number(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0.0 ? "inf" : "-inf";
  std::array<char, 32> buffer{};
  const auto result = std::to_chars(buffer.data(), buffer.data() + buffer.size(), x);
  return std::string(buffer.data(), result.ptr);
}

/// A string as a JSON string literal, quotes and escapes included (invalid UTF-8 replaced).
inline std::string quote_json(std::string_view text) {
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
inline std::string join_plain(const std::vector<std::string_view>& items) {
  std::string out;
  for (const auto item : items) out += (out.empty() ? "" : ", ") + std::string(item);
  return out;
}

/// One reference token of a JSON pointer: "~" -> "~0", "/" -> "~1" (RFC 6901).
inline std::string escape_token(std::string_view token) {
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
inline std::string type_phrase(const json& value) {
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

  /// A path to an existing folder, resolved against the scene file's folder.
  std::filesystem::path existing_folder() const {
    const std::string text = string();
    if (text.empty()) fail("expected a folder path, got an empty string");
    const std::filesystem::path resolved = context_->resolve(text);
    std::error_code error;
    if (!std::filesystem::is_directory(resolved, error)) fail("expected an existing folder, but " + resolved.string() + " is not one");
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
inline std::string reference(const Node& node, const std::vector<std::string>& names, const std::string& what) {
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

/// Parses the scene text; a syntax error names the line and column.
json parse_document(const std::string& text, const Context& context);

}  // namespace thorgrasp::app::scene_io
