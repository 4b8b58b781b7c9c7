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

}  // namespace thorgrasp::app::scene_io
