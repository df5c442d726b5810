#include "script.h"

#include <skelarap/constraints.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>

#include <cmath>
#include <sstream>

namespace skelarap::viewer {

namespace {

float to_float(const std::string& s) {
  const auto v = static_cast<float>(parse_number(s));
  if (!std::isfinite(v)) throw InvalidInput("'" + s + "' is out of range");
  return v;
}

void expect_args(const ScriptCommand& c, size_t count) {
  if (c.args.size() != count)
    throw InvalidInput(c.name + " takes " + std::to_string(count) + " argument" + (count == 1 ? "" : "s") + ", got " +
                       std::to_string(c.args.size()));
}

}  // namespace

double parse_number(const std::string& s) {
  size_t used = 0;
  double v = 0;
  try {
    v = std::stod(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != s.size() || !std::isfinite(v)) throw InvalidInput("'" + s + "' is not a number");
  return v;
}

int parse_integer(const std::string& s) {
  size_t used = 0;
  int v = 0;
  try {
    v = std::stoi(s, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != s.size()) throw InvalidInput("'" + s + "' is not an integer");
  return v;
}

std::vector<ScriptCommand> read_script(const std::filesystem::path& path) {
  // The library's reading of a text input: a folder read as an empty script, which left
  // the window open with nothing to run, and a byte order mark was part of line 1's command.
  std::istringstream in;
  try {
    in.str(read_text_input(path));
  } catch (const IoError& e) {
    throw IoError("script " + std::string(e.what()));
  }
  std::vector<ScriptCommand> commands;
  std::string text;
  for (int line = 1; std::getline(in, text); ++line) {
    std::istringstream words(text);
    ScriptCommand c;
    c.line = line;
    if (!(words >> c.name) || c.name[0] == '#') continue;
    for (std::string w; words >> w;) c.args.push_back(w);
    commands.push_back(std::move(c));
  }
  return commands;
}

ScriptRunner::ScriptRunner(std::vector<ScriptCommand> commands, std::string source)
    : commands_(std::move(commands)), source_(std::move(source)) {}

void ScriptRunner::step(ScriptControl& control) {
  while (next_ < commands_.size()) {
    const ScriptCommand& c = commands_[next_];
    if (frames_to_wait_ > 0) {
      --frames_to_wait_;
      return;
    }
    if (waiting_converged_) {
      if (!control.deformation_idle()) {
        if (std::chrono::steady_clock::now() > wait_deadline_)
          throw InvalidInput(where(c) + ": wait-converged timed out (the deformation is still running)");
        return;
      }
      waiting_converged_ = false;
      if (const std::string error = control.deformation_error(); !error.empty())
        throw InvalidInput(where(c) + ": the deformation failed: " + error);
      ++next_;
      continue;
    }
    if (waiting_settings_) {
      const std::optional<std::string> verdict = control.settings_verdict();
      if (!verdict) return;  // the worker takes them up within one of its steps
      waiting_settings_ = false;
      if (!verdict->empty()) throw InvalidInput(where(c) + ": " + *verdict);
      ++next_;
      continue;
    }
    // What save-mesh and a screenshot save is the shape of the targets that the lines before
    // set (right after a drag, the one shown is still the rest shape).
    const bool shows_the_shape = c.name == "save-mesh" || c.name.rfind("screenshot", 0) == 0;
    if (shows_the_shape && !control.shape_current()) return;
    last_ = next_;
    try {
      execute(c, control);
    } catch (const std::exception& e) {
      throw InvalidInput(where(c) + ": " + e.what());
    }
    if (waiting_converged_ || waiting_settings_) return;  // checked from the next frame on
    ++next_;
    if (frames_to_wait_ > 0 || c.name.rfind("screenshot", 0) == 0) return;  // a screenshot is taken at the end of this frame
  }
}

std::string ScriptRunner::where(const ScriptCommand& c) const {
  return "script " + source_ + " line " + std::to_string(c.line) + " (" + c.name + ")";
}

void ScriptRunner::check_each(const std::function<void(const ScriptCommand&)>& check) const {
  for (const ScriptCommand& c : commands_) {
    try {
      check(c);
    } catch (const std::exception& e) {
      throw InvalidInput(where(c) + ": " + e.what());
    }
  }
}

void ScriptRunner::fail_last(const std::string& what) const {
  if (commands_.empty()) throw InvalidInput("script " + source_ + ": " + what);
  throw InvalidInput(where(commands_[last_]) + ": " + what);
}

void ScriptRunner::execute(const ScriptCommand& c, ScriptControl& control) {
  const auto& a = c.args;
  if (c.name == "new-group" || c.name == "new-anchor-group") {
    expect_args(c, 1);
    control.new_group(a[0], c.name == "new-anchor-group");
  } else if (c.name == "select-box" || c.name == "deselect-box") {
    expect_args(c, 5);
    control.select_box(a[0], to_float(a[1]), to_float(a[2]), to_float(a[3]), to_float(a[4]), c.name == "select-box");
  } else if (c.name == "brush" || c.name == "unbrush") {
    expect_args(c, 4);
    const float radius = to_float(a[3]);
    if (!(radius > 0)) throw InvalidInput("the brush radius must be a number of pixels above 0, got '" + a[3] + "'");
    control.brush(a[0], to_float(a[1]), to_float(a[2]), radius, c.name == "brush");
  } else if (c.name == "select-vertices") {
    if (a.size() < 2) throw InvalidInput("select-vertices takes a group and vertex indices");
    std::vector<int> vertices;
    for (size_t i = 1; i < a.size(); ++i) vertices.push_back(parse_integer(a[i]));
    control.select_vertices(a[0], vertices);
  } else if (c.name == "select-bone") {
    if (a.size() < 2 || a.size() > 3) throw InvalidInput("select-bone takes a group, a bone name and optionally a minimum weight");
    control.select_bone(a[0], a[1], a.size() == 3 ? to_float(a[2]) : float(BoneSelector{}.min_weight));
  } else if (c.name == "drag") {
    expect_args(c, 3);
    control.drag(a[0], to_float(a[1]), to_float(a[2]));
  } else if (c.name == "rotate") {
    expect_args(c, 2);
    control.rotate(a[0], to_float(a[1]));
  } else if (c.name == "method" || c.name == "coupling" || c.name == "skeleton-weight" || c.name == "axis-weight" ||
             c.name == "poisson-ratio" || c.name == "knot-spacing" || c.name == "volume" ||
             c.name == "iterations") {
    expect_args(c, 1);
    control.set_setting(c.name, a[0]);
    waiting_settings_ = c.name != "iterations";  // the viewer checks that one itself
  } else if (c.name == "view") {
    expect_args(c, 1);
    control.set_view(a[0]);
  } else if (c.name == "frame") {
    expect_args(c, 0);
    control.frame_all();
  } else if (c.name == "wait-frames") {
    expect_args(c, 1);
    const int frames = parse_integer(a[0]);
    if (frames < 0) throw InvalidInput("the number of frames must be 0 or more, got '" + a[0] + "'");
    frames_to_wait_ = frames;
  } else if (c.name == "wait-converged") {
    if (a.size() > 1) throw InvalidInput("wait-converged takes at most a timeout in seconds");
    const double seconds = a.empty() ? 120.0 : parse_number(a[0]);
    if (!(seconds > 0 && seconds <= kMaxWaitSeconds))
      throw InvalidInput("the timeout must be a number of seconds above 0 and at most " + std::to_string(kMaxWaitSeconds) +
                         " (a day), got '" + a[0] + "'");
    waiting_converged_ = true;
    wait_deadline_ = std::chrono::steady_clock::now() +
                     std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(seconds));
  } else if (c.name == "screenshot" || c.name == "screenshot-window") {
    expect_args(c, 1);
    control.screenshot(a[0], c.name == "screenshot-window");
  } else if (c.name == "save-constraints") {
    expect_args(c, 1);
    control.save_constraints(a[0]);
  } else if (c.name == "load-constraints") {
    expect_args(c, 1);
    control.load_constraints(a[0]);
  } else if (c.name == "save-mesh") {
    expect_args(c, 1);
    control.save_mesh(a[0]);
  } else if (c.name == "drag-in") {
    expect_args(c, 1);
    control.drag_in(parse_integer(a[0]));
  } else if (c.name == "undo" || c.name == "redo") {
    expect_args(c, 0);
    c.name == "undo" ? control.undo() : control.redo();
  } else if (c.name == "quit") {
    expect_args(c, 0);
    control.quit();
  } else {
    throw InvalidInput("unknown command '" + c.name + "'");
  }
}

}  // namespace skelarap::viewer
