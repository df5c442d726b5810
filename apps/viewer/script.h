#pragma once
/// \file script.h
/// `skelarap view --script FILE`: commands, one per line, that drive the real
/// window as a user would (tests under Xvfb, demos). Blank lines and lines
/// starting with '#' are skipped, and so is a UTF-8 byte order mark at the start.
/// Pixels are window coordinates from the top-left.
///
///   new-group NAME                 a new (empty) handle group, made current
///   new-anchor-group NAME          a new (empty) anchor group
///   select-box GROUP x0 y0 x1 y1   add the vertices drawn inside the box (through the mesh)
///   deselect-box GROUP x0 y0 x1 y1 remove them
///   brush GROUP x y r              add the vertices within r pixels of (x, y) (r above 0)
///   unbrush GROUP x y r            remove them
///   select-vertices GROUP i j ...  add vertices by index
///   select-bone GROUP BONE [W]     add the vertices a rigged scene binds to BONE by at least W
///                                  (default 0.5); the group then rotates about the bone's joint
///   drag GROUP dx dy               move a handle group in the view plane, in pixels
///   rotate GROUP degrees           rotate a handle group about the view axis through its centroid
///                                  (or its bone's joint)
///   method lse|arap|skeleton-arap  coupling two-way|one-way   skeleton-weight L   axis-weight A   poisson-ratio NU
///   knot-spacing R                 the skeleton's axis knots, in bone radii (0: every point an unknown)
///   volume off|global|per-bone     (not with lse; per-bone: skeleton-arap only)   iterations N (per step, 1 to 1000)
///   view front|side|top|...        frame
///   wait-frames N (0 or more)      wait-converged [SECONDS]   (more than 0, at most 86400 (a day),
///                                  default 120 s, then an error; also an error when the deformation failed)
///   screenshot PATH                the 3D view without the panel, PNG (PATH must end in .png)
///   screenshot-window PATH         the whole window, panel included
///   save-constraints PATH          load-constraints PATH      save-mesh PATH
///                                  (save-mesh and the screenshots first wait until the shape
///                                  has been solved for the current targets: wait-converged
///                                  for the settled shape)
///   undo                           redo     (the group edits above, as Ctrl+Z and Ctrl+Y do:
///                                  each line is one step; an error when there is none)
///   drag-in N                      take the handles from rest along their motions in N steps,
///                                  each settled before the next (deform --steps); wait-converged
///                                  waits for the last
///   quit
/// The anchor set made at start-up is the group "anchors". A setting line waits for the
/// core to check the setting, alone and with the others, and fails there: the ranges are
/// the CLI's options' (poisson-ratio 0.7 fails, so does volume global after method lse,
/// or on an open mesh). No output (screenshot, save-constraints, save-mesh) may be one of
/// the viewer's inputs: the mesh and the files it reads (a .gltf's buffers and images),
/// the constraints and skeleton files it started with, the script, or a constraints file
/// loaded before it; nor may the files written with it (a .gltf's .bin). These checks, the
/// output's name (a mesh format that is written, constraints named .json, an image named
/// .png) and its folder
/// (there, writable) are made for every line before the script starts, naming the line.
/// A script's outputs are all or none, as a CLI run's are: when a line fails (or the window
/// is closed before the end), the files that the lines before it wrote are taken back (a
/// file that was there is put back as it was).

#include <chrono>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace skelarap::viewer {

struct ScriptCommand {
  int line = 0;
  std::string name;
  std::vector<std::string> args;
};

/// What a script can do to the viewer. The viewer implements it; every call may
/// throw skelarap::Error, which stops the script with the line number.
class ScriptControl {
 public:
  virtual ~ScriptControl() = default;
  virtual void new_group(const std::string& name, bool anchor) = 0;
  virtual void select_box(const std::string& group, float x0, float y0, float x1, float y1, bool add) = 0;
  virtual void brush(const std::string& group, float x, float y, float radius, bool add) = 0;
  virtual void select_vertices(const std::string& group, const std::vector<int>& vertices) = 0;
  /// Adds the vertices a rigged scene binds to `bone` by at least min_weight; the group
  /// then rotates about the bone's origin (its joint).
  virtual void select_bone(const std::string& group, const std::string& bone, float min_weight) = 0;
  virtual void drag(const std::string& group, float dx, float dy) = 0;
  virtual void rotate(const std::string& group, float degrees) = 0;
  /// Method settings by name: method, coupling, skeleton-weight, axis-weight, poisson-ratio,
  /// knot-spacing, volume, iterations.
  virtual void set_setting(const std::string& key, const std::string& value) = 0;
  /// What the core said of the settings set last, once the deformation has tried them: ""
  /// when it took them, else why not. Empty until then. A setting line waits for it, so
  /// that a value the core refuses fails at that line.
  virtual std::optional<std::string> settings_verdict() = 0;
  virtual void set_view(const std::string& name) = 0;
  virtual void frame_all() = 0;
  /// PNG of the 3D view, or of the whole window with the panel (with_panel).
  virtual void screenshot(const std::filesystem::path& path, bool with_panel = false) = 0;
  virtual void save_constraints(const std::filesystem::path& path) = 0;
  virtual void load_constraints(const std::filesystem::path& path) = 0;
  virtual void save_mesh(const std::filesystem::path& path) = 0;
  /// True when the shown deformation answers every request and has settled.
  virtual bool deformation_idle() = 0;
  /// True when the shown shape has been solved (one step at least) for the current
  /// targets, the whole motions (not a drag-in's part way): save-mesh and the screenshots
  /// wait for it, so that what they save goes with what save-constraints saves there.
  virtual bool shape_current() = 0;
  /// What the core threw for the shown deformation (empty: it worked). wait-converged
  /// fails on it, so that a script does not go on past a failed deformation.
  virtual std::string deformation_error() = 0;
  /// Takes back the last edit of the groups (selection, motion, a new group, loaded
  /// constraints) / makes it again. \throw InvalidInput when there is none.
  virtual void undo() = 0;
  virtual void redo() = 0;
  /// Takes the handle groups from rest along their motions in `steps` steps (1 to 10000),
  /// each settled before the next, as `deform --steps` does; deformation_idle() is false
  /// until the last has settled. An edit meanwhile takes them the whole way first.
  virtual void drag_in(int steps) = 0;
  virtual void quit() = 0;
};

/// A whole string as a finite number / an integer ("10abc" is neither), for script
/// arguments and panel settings. \throw InvalidInput naming the string.
double parse_number(const std::string& s);
int parse_integer(const std::string& s);

/// Parses a script file (read_text_input: a folder is refused, a leading byte order mark
/// skipped). Throws IoError / InvalidInput naming the file and line.
std::vector<ScriptCommand> read_script(const std::filesystem::path& path);

/// Runs the commands over the frames of the viewer: call step() once per frame;
/// it runs commands until one has to wait for later frames.
class ScriptRunner {
 public:
  ScriptRunner(std::vector<ScriptCommand> commands, std::string source);
  /// Throws skelarap::InvalidInput "script FILE line N: ..." when a command fails.
  void step(ScriptControl& control);
  bool done() const { return next_ >= commands_.size(); }
  /// Calls check(c) for every command, in order, before the script runs; what it throws
  /// fails as step() fails, naming the line (the outputs' checks before any work).
  void check_each(const std::function<void(const ScriptCommand&)>& check) const;
  /// Fails for the command step() ran last, named as step() names its errors: for work
  /// that ends after step() returned (a screenshot is written at the end of the frame).
  [[noreturn]] void fail_last(const std::string& what) const;

  /// The longest wait-converged timeout, in seconds: a day. Bounded so that now +
  /// timeout fits the clock's nanoseconds (1e10 s overflowed it: an instant timeout).
  static constexpr int kMaxWaitSeconds = 86400;

 private:
  void execute(const ScriptCommand& c, ScriptControl& control);
  std::string where(const ScriptCommand& c) const;  // "script FILE line N (name)"

  std::vector<ScriptCommand> commands_;
  std::string source_;
  size_t next_ = 0;
  size_t last_ = 0;  // the command run last
  int frames_to_wait_ = 0;
  bool waiting_converged_ = false;
  bool waiting_settings_ = false;  // for the core's verdict on the settings of the current line
  std::chrono::steady_clock::time_point wait_deadline_;
};

}  // namespace skelarap::viewer
