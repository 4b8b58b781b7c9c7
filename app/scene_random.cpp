// The scene's `random` ranges: sampled into the document with the seed before validation, so that
// drawn values are checked like written ones (docs/scene-format.md, "Random ranges").
#include <random>

#include "app/scene_parts.hpp"

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

namespace {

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
}  // namespace

std::vector<SampledValue> apply_random(json& document, const Context& context, std::uint64_t seed) {
  if (!document.contains("random")) return {};
  const json ranges = document["random"];
  const Node section(ranges, "/random", context);
  section.expect_object();
  std::mt19937_64 rng(seed);
  std::vector<SampledValue> sampled;
  std::vector<std::string> removed;  // elements a count dropped: "/objects/4", ...
  for (const auto& [target_pointer, spec] : ranges.items()) {
    const Node entry(spec, "/random/" + escape_token(target_pointer), context);

    // Find the target value.
    if (!is_json_pointer(target_pointer)) {
      entry.fail("expected a JSON pointer such as \"/objects/0/mass_kg\" as the key, got " + quote_json(target_pointer));
    }
    if (target_pointer == "/seed" || target_pointer == "/random" || target_pointer.starts_with("/random/")) {
      entry.fail("expected a pointer outside /seed and /random, got " + quote_json(target_pointer));
    }
    entry.expect_keys({"uniform", "add_uniform", "choice", "count"});
    const std::string mode = entry.exactly_one_of({"uniform", "add_uniform", "choice", "count"});
    // An entry inside an element a count dropped has nothing left to draw (it still draws, so that
    // the other entries' values do not depend on the count).
    // (a named copy of the binding: clang before 16 does not let a lambda capture a structured binding)
    const std::string& pointer = target_pointer;
    const bool dropped = std::any_of(removed.begin(), removed.end(), [&](const std::string& r) {
      return pointer == r || pointer.starts_with(r + "/");
    });
    const double u = sample_uniform(rng, 0.0, 1.0);
    if (dropped) {
      if (mode == "uniform" || mode == "add_uniform") {
        const std::size_t n = spec.at(mode).size() == 2 && spec.at(mode)[0].is_array() ? spec.at(mode)[0].size() : 1;
        for (std::size_t i = 1; i < n; ++i) rng();
      }
      continue;
    }
    json* target = nullptr;
    try {
      const json::json_pointer pointer(target_pointer);
      if (document.contains(pointer)) target = &document.at(pointer);
    } catch (const json::exception&) {
      target = nullptr;
    }
    if (target == nullptr) entry.fail("expected a pointer to a value of the scene, but nothing is at " + target_pointer);

    // {"choice": [a, b, ...]}: one of the listed values (any JSON), each as likely.
    if (mode == "choice") {
      const Node options = entry.at("choice");
      const std::vector<Node> listed = options.elements();
      if (listed.empty()) options.fail("expected a non-empty array of values to choose from");
      const std::size_t index = std::min(listed.size() - 1, static_cast<std::size_t>(u * static_cast<double>(listed.size())));
      *target = listed[index].value();
      sampled.push_back({target_pointer, entry.pointer(), {static_cast<double>(index)}});
      continue;
    }
    // {"count": [lo, hi]} on an array: its first n elements stay, n a whole number in [lo, hi].
    if (mode == "count") {
      const Node bounds = entry.at("count");
      const std::vector<Node> lo_hi = bounds.elements();
      if (lo_hi.size() != 2) bounds.fail("expected [lo, hi], got an array of " + std::to_string(lo_hi.size()));
      if (!target->is_array()) entry.fail("expected a pointer to an array for \"count\", but " + target_pointer + " holds " + type_phrase(*target));
      const int lo = lo_hi[0].integer(0, static_cast<int>(target->size()));
      const int hi = lo_hi[1].integer(0, static_cast<int>(target->size()));
      if (lo > hi) bounds.fail("expected lo <= hi, got lo " + std::to_string(lo) + " > hi " + std::to_string(hi));
      const int n = std::min(hi, lo + static_cast<int>(u * static_cast<double>(hi - lo + 1)));
      for (int i = static_cast<int>(target->size()) - 1; i >= n; --i) removed.push_back(target_pointer + "/" + std::to_string(i));
      target->erase(target->begin() + n, target->end());
      sampled.push_back({target_pointer, entry.pointer(), {static_cast<double>(n)}});
      continue;
    }

    // uniform and add_uniform: the target must be a number or an array of numbers.
    const std::string expected_target = "expected a pointer to a number or an array of numbers in the scene, but ";
    const bool numeric_array = target->is_array() && !target->empty() &&
                               std::all_of(target->begin(), target->end(), [](const json& x) { return x.is_number(); });
    if (!target->is_number() && !numeric_array) {
      entry.fail(expected_target + target_pointer + " holds " + type_phrase(*target));
    }

    // Read [lo, hi] shaped like the target.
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

    // Draw and write back: replace or add (the first element from the draw above).
    std::vector<double> values;
    const auto draw = [&](json& value, std::size_t i) {
      const double x = i == 0 ? lo[0] + (hi[0] - lo[0]) * u : sample_uniform(rng, lo[i], hi[i]);
      value = mode == "uniform" ? x : value.get<double>() + x;
      values.push_back(value.get<double>());
    };
    if (target->is_number()) {
      draw(*target, 0);
    } else {
      for (std::size_t i = 0; i < target->size(); ++i) draw((*target)[i], i);
    }
    sampled.push_back({target_pointer, entry.pointer(), std::move(values)});
  }
  return sampled;
}

}  // namespace thorgrasp::app::scene_io
