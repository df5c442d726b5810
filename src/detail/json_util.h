#pragma once
// Small helpers for reading JSON input files with error messages that name the file
// and the path to the offending value (e.g. `c.json: groups[1].select.box.min: ...`).

#include <skelarap/errors.h>

#include <Eigen/Core>
#include <filesystem>
#include <initializer_list>
#include <nlohmann/json.hpp>
#include <string>

namespace skelarap::detail {

/// Reads a whole text file (a JSON input, a script; a pipe or a device too). Throws
/// IoError naming the path, also at the first NUL byte ("not a text file").
std::string read_text_file(const std::filesystem::path& path);

/// Parses JSON; a syntax error becomes InvalidInput naming `what` and the byte offset.
nlohmann::json parse_json(const std::string& text, const std::string& what);

/// A JSON value with the file name and the path that leads to it, for messages.
/// For a message refusing `v` as an index: " (3.0 is written as a fraction: write 3)"
/// when v is a float with no fraction (as Python's json.dumps writes a float array's
/// indices), else "". Indices stay integers, as in the Python module: a float is
/// refused rather than truncated.
std::string whole_float_hint(const nlohmann::json& v);

class JsonReader {
 public:
  JsonReader(const nlohmann::json& value, std::string what, std::string path = "")
      : value_(&value), what_(std::move(what)), path_(std::move(path)) {}

  const nlohmann::json& value() const { return *value_; }
  /// The member `key` (InvalidInput if missing or this is not an object).
  JsonReader at(const std::string& key) const;
  /// The element `index` of an array.
  JsonReader at(size_t index) const;
  /// Same value, with `label` in place of the path in messages.
  JsonReader renamed(const std::string& label) const { return JsonReader(*value_, what_, label); }

  double number(const std::string& key) const;          ///< a finite number member
  std::string string(const std::string& key) const;     ///< a string member
  Eigen::Vector3d vec3(const std::string& key) const;   ///< a member [x, y, z] of finite numbers
  Eigen::Vector3d as_vec3() const;                      ///< this value as [x, y, z]
  /// Fails naming the first key of this object that is neither in `known` nor a
  /// "comment" (is_comment): a typo such as "centre" would otherwise be ignored
  /// silently. Fails too when this is not an object.
  void check_keys(std::initializer_list<const char*> known) const;

  [[noreturn]] void fail(const std::string& message) const;

 private:
  const nlohmann::json* value_;
  std::string what_, path_;
};

/// Every object of a constraints or skeleton file may carry a "comment": a string for
/// people (where the file came from, what a group is for), ignored by the readers.
/// True when `key` of `object` is that comment; fails when its value is not a string,
/// so that a misused "comment" (an object meant as data) is not dropped silently.
bool is_comment(const JsonReader& object, const std::string& key);

}  // namespace skelarap::detail
