#include "detail/json_util.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <system_error>
#include <vector>

namespace skelarap::detail {

std::string read_text_file(const std::filesystem::path& path) {
  // Opening a directory "succeeds" and reads as empty (then "not valid JSON"): say so.
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw IoError(path.string() + ": is a directory, not a file");
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in)  // the reason as the mesh readers give it ("No such file or directory", ...)
    throw IoError(path.string() + ": cannot open file for reading" +
                  (errno != 0 ? ": " + std::generic_category().message(errno) : std::string()));
  // In chunks, and no further than a NUL byte, which no text input holds: a device that
  // never ends (--script /dev/zero, -c /dev/urandom) was read until the memory ran out,
  // and the out-of-memory error then named the mesh.
  std::string text;
  char chunk[1 << 16];
  while (in) {
    in.read(chunk, sizeof chunk);
    const std::streamsize got = in.gcount();
    if (const char* nul = std::find(chunk, chunk + got, '\0'); nul != chunk + got)
      throw IoError(path.string() + ": not a text file (a NUL byte at byte " +
                    std::to_string(text.size() + static_cast<size_t>(nul - chunk)) + ")");
    text.append(chunk, static_cast<size_t>(got));
  }
  if (in.bad()) throw IoError(path.string() + ": read error");
  return text;
}

namespace {

// Where the number literal `token` first stands as a whole number outside strings in
// `text`, as "line L, column C" (1-based), or "" when it is not found. nlohmann's DOM
// parser drops the position of its out-of-range error, whose message quotes the literal.
std::string position_of_number(const std::string& text, const std::string& token) {
  if (token.empty()) return "";
  const auto part_of_number = [](char c) {
    return std::isdigit(static_cast<unsigned char>(c)) || c == '.' || c == 'e' || c == 'E' || c == '+' || c == '-';
  };
  long line = 1;
  std::size_t line_start = 0;
  bool in_string = false;
  for (std::size_t at = 0; at < text.size(); ++at) {
    const char c = text[at];
    if (c == '\n') line += 1, line_start = at + 1;
    if (in_string) {
      if (c == '\\') ++at;  // an escaped character, a quote too
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (part_of_number(c) && (at == 0 || !part_of_number(text[at - 1]))) {
      std::size_t end = at;
      while (end < text.size() && part_of_number(text[end])) ++end;
      if (text.compare(at, end - at, token) == 0)
        return "line " + std::to_string(line) + ", column " + std::to_string(at - line_start + 1);
      at = end - 1;
    }
  }
  return "";
}

/// Refuses a key given twice in one object, which nlohmann's parser takes silently, the
/// last one winning (a second "groups" array dropped the first). Follows the parse's
/// events to know where it is, so that the message gives the object's path as
/// JsonReader's messages do (`groups[1]`).
class DuplicateKeyCheck {
 public:
  explicit DuplicateKeyCheck(const std::string& what) : what_(what) {}

  bool operator()(int /*depth*/, nlohmann::json::parse_event_t event, const nlohmann::json& parsed) {
    using Event = nlohmann::json::parse_event_t;
    switch (event) {
      case Event::object_start:
      case Event::array_start:
        count_element();
        open_.push_back({event == Event::object_start});
        break;
      case Event::object_end:
      case Event::array_end:
        open_.pop_back();
        break;
      case Event::key: {
        Open& object = open_.back();
        const std::string& key = parsed.get_ref<const std::string&>();
        if (!object.keys.insert(key).second)
          throw InvalidInput(what_ + ": " + (open_.size() > 1 ? path_to(open_.size() - 1) + ": " : "") + "the key \"" +
                             key + "\" is given twice (a key may appear once in an object: which one was meant?)");
        object.key = key;
        break;
      }
      case Event::value:
        count_element();
        break;
    }
    return true;  // keep everything
  }

 private:
  struct Open {
    bool object;
    std::set<std::string> keys = {};
    std::string key = {};  // of the member being read
    long index = -1;       // of the array element being read
  };
  // A value starts: the next element of an enclosing array.
  void count_element() {
    if (!open_.empty() && !open_.back().object) ++open_.back().index;
  }
  // The path of the value open_[depth] (0: the document), as "groups[1].select".
  std::string path_to(std::size_t depth) const {
    std::string path;
    for (std::size_t k = 0; k < depth; ++k)
      path += open_[k].object ? (path.empty() ? "" : ".") + open_[k].key : "[" + std::to_string(open_[k].index) + "]";
    return path;
  }

  const std::string& what_;
  std::vector<Open> open_;
};

}  // namespace

nlohmann::json parse_json(const std::string& text, const std::string& what) {
  try {
    return nlohmann::json::parse(text, DuplicateKeyCheck(what));
  } catch (const nlohmann::json::out_of_range& e) {  // 1e999: valid syntax, no double holds it
    const std::string message = e.what();
    const std::size_t open = message.find('\''), close = message.rfind('\'');
    const std::string token = open != std::string::npos && close > open ? message.substr(open + 1, close - open - 1) : "";
    const std::string where = position_of_number(text, token);
    if (!where.empty())
      throw InvalidInput(what + ": " + where + ": the number " + token + " is not a finite number (beyond the range of a double)");
    throw InvalidInput(what + ": a number is not a finite number: " + message);
  } catch (const nlohmann::json::exception& e) {
    throw InvalidInput(what + ": not valid JSON: " + e.what());
  }
}

std::string whole_float_hint(const nlohmann::json& v) {
  if (!v.is_number_float()) return "";
  const double x = v.get<double>();
  if (!std::isfinite(x) || x != std::trunc(x) || std::abs(x) > 1e15) return "";
  return " (" + v.dump() + " is written as a fraction: write " + std::to_string(static_cast<long long>(x)) + ")";
}

JsonReader JsonReader::at(const std::string& key) const {
  if (!value_->is_object()) fail("expected an object");
  auto it = value_->find(key);
  const std::string child = path_.empty() ? key : path_ + "." + key;
  if (it == value_->end()) JsonReader(*value_, what_, path_).fail("missing \"" + key + "\"");
  return JsonReader(*it, what_, child);
}

JsonReader JsonReader::at(size_t index) const {
  if (!value_->is_array() || index >= value_->size()) fail("expected an array of at least " + std::to_string(index + 1) + " elements");
  return JsonReader((*value_)[index], what_, path_ + "[" + std::to_string(index) + "]");
}

double JsonReader::number(const std::string& key) const {
  const JsonReader v = at(key);
  if (!v.value().is_number()) v.fail("expected a number");
  const double x = v.value().get<double>();
  if (!std::isfinite(x)) v.fail("expected a finite number");
  return x;
}

std::string JsonReader::string(const std::string& key) const {
  const JsonReader v = at(key);
  if (!v.value().is_string()) v.fail("expected a string");
  return v.value().get<std::string>();
}

Eigen::Vector3d JsonReader::vec3(const std::string& key) const { return at(key).as_vec3(); }

Eigen::Vector3d JsonReader::as_vec3() const {
  if (!value_->is_array() || value_->size() != 3) fail("expected [x, y, z]");
  Eigen::Vector3d v;
  for (int k = 0; k < 3; ++k) {
    const auto& e = (*value_)[k];
    if (!e.is_number()) fail("expected [x, y, z] of numbers");
    v[k] = e.get<double>();
    if (!std::isfinite(v[k])) fail("expected finite numbers");
  }
  return v;
}

void JsonReader::fail(const std::string& message) const {
  throw InvalidInput(what_ + ": " + (path_.empty() ? "" : path_ + ": ") + message);
}

void JsonReader::check_keys(std::initializer_list<const char*> known) const {
  if (!value().is_object()) fail("expected an object");
  for (const auto& item : value().items())
    if (!is_comment(*this, item.key()) &&
        std::none_of(known.begin(), known.end(), [&](const char* k) { return item.key() == k; })) {
      std::string expected;
      for (const char* k : known) expected += (expected.empty() ? "" : ", ") + std::string(k);
      fail("unknown key \"" + item.key() + "\" (expected " + expected + ")");
    }
}

bool is_comment(const JsonReader& object, const std::string& key) {
  if (key != "comment") return false;
  if (!object.value()["comment"].is_string()) object.at("comment").fail("must be a string (a note, ignored)");
  return true;
}

}  // namespace skelarap::detail
