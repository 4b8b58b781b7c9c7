// The scene text to a JSON document (app/scene_json.hpp).
#include "app/scene_json.hpp"

#include <set>
#include <sstream>

namespace thorgrasp::app::scene_io {

using nlohmann::json;
using namespace thorgrasp::physics;  // the world keys fill physics::WorldSpec

namespace {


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
}  // namespace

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

}  // namespace thorgrasp::app::scene_io
