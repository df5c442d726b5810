#include "viewer_app.h"

#include "gl_util.h"
#include "image.h"
#include "live_deformer.h"
#include "offscreen.h"
#include "output_paths.h"
#include "renderer.h"
#include "script.h"

#include <skelarap/constraints.h>
#include <skelarap/errors.h>
#include <skelarap/io.h>
#include <skelarap/skeleton_extraction.h>

#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>
#include <imgui_stdlib.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <numbers>
#include <optional>
#include <utility>

namespace fs = std::filesystem;

namespace skelarap::viewer {

class Viewer;

namespace {

using Eigen::Vector3d;
using Eigen::Vector3f;

const Vector3f kAnchorColor(0.85f, 0.22f, 0.20f);
const Vector3f kHandleColors[] = {{0.96f, 0.74f, 0.10f}, {0.22f, 0.68f, 0.32f}, {0.18f, 0.62f, 0.88f},
                                  {0.72f, 0.32f, 0.80f}, {0.96f, 0.48f, 0.16f}, {0.10f, 0.75f, 0.70f}};

/// An anchor group (held in place) or a handle group, moved by x' = R (x − c) + c + t
/// (the constraint files' rotate-then-translate, with c the rotation centre).
struct Group {
  std::string name;
  bool anchor = false;
  std::vector<int> vertices;  // sorted
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Vector3d t = Vector3d::Zero();
  Vector3d center = Vector3d::Zero();
  std::string center_bone;  // the bone whose origin `center` is (loaded constraints), saved by name
  std::optional<Vector3d> pivot;  // rest position to rotate about (a bone's joint), else the centroid
  // The turn as it was made, about one axis by any angle, for saving: R alone says at most
  // 180 degrees, and a 270-degree twist saved from it came back from `deform --steps` as
  // 90 degrees the other way. Unset once turns about different axes compose.
  struct Turn {
    Vector3d axis;  // unit
    double degrees = 0;
    bool operator==(const Turn&) const = default;
  };
  std::optional<Turn> turn;
  Vector3f color = kAnchorColor;

  Vector3d apply(const Vector3d& x) const { return anchor ? x : Vector3d(R * (x - center) + center + t); }
  bool moved() const { return !anchor && (!R.isIdentity(1e-12) || t.norm() > 0 || (turn && turn->degrees != 0)); }
  // Rd = the rotation by `degrees` about the unit `axis`, composed onto R: the turn goes on
  // about the same axis (or its opposite), else it is no longer one turn.
  void add_turn(const Vector3d& axis, double degrees) {
    const bool first = !turn && R.isIdentity(1e-12);
    if (first) turn = Turn{axis, degrees};
    else if (turn && turn->axis.dot(axis) > 1 - 1e-9) turn->degrees += degrees;
    else if (turn && turn->axis.dot(axis) < -(1 - 1e-9)) turn->degrees -= degrees;
    else turn.reset();
  }
  // The motion as the constraint files write it (a handle's; the turn as made where there
  // is one). Saved, and taken part way by drag-in as deform --steps takes the saved one.
  Motion motion() const {
    Motion m;
    m.translate = t;
    const Eigen::AngleAxisd matrix_turn(R);
    // A bone's name as the centre stays a name: `skelarap deform` resolves it to the same origin.
    if (turn && turn->degrees != 0)  // (R is the same rotation)
      m.rotate = Rotation{turn->axis, turn->degrees, center, center_bone};
    else if (std::abs(matrix_turn.angle()) > 1e-12)
      m.rotate = Rotation{matrix_turn.axis(), matrix_turn.angle() * 180 / std::numbers::pi, center, center_bone};
    return m;
  }
  bool operator==(const Group&) const = default;
};

/// What undo and redo step through: the groups (their vertices and motions). The method
/// settings, the camera and the display are not edits of the document.
struct EditState {
  std::vector<Group> groups;
  int current = 0;  // the group selected in the panel, restored with them
};

/// Edits that can be undone; the oldest are forgotten beyond this many.
constexpr size_t kMaxUndoSteps = 100;
/// drag-in's bound (each step settles before the next).
constexpr int kMaxDragInSteps = 10000;

enum class Tool { Camera, Brush, Box, Move, Rotate };

using app::InterruptHandlers;
using app::interrupt_signal;
using app::signal_name;

/// Xlib ends the process with exit() when the display goes (an Xvfb that Ctrl+C or
/// `timeout -s INT` stopped with the viewer, a closed X session), from inside whichever X
/// call noticed, past every destructor on the stack: a script's outputs stayed, with a
/// hidden kept copy beside a replaced file. at_exit_during_view() (std::atexit) ends the
/// script as run() would have.
struct ViewExit {
  bool in_view = false;               // between the window's making and its teardown
  Viewer* open_script = nullptr;      // a viewer whose script's outputs are not committed
  std::string failure;                // a failed script's error, while its window is torn down
} view_exit;
void at_exit_during_view();

std::string glfw_last_error;
void glfw_error(int, const char* description) { glfw_last_error = description; }

const char* kMethods[] = {"lse", "arap", "skeleton-arap"};
const char* kVolumes[] = {"off", "global", "per-bone"};  // VolumeConstraint's order
static_assert(int(VolumeConstraint::Off) == 0 && int(VolumeConstraint::Global) == 1 && int(VolumeConstraint::PerBone) == 2);
const char* kViews[] = {"front", "back", "left", "right", "top", "bottom", "iso"};

/// The roles of the constraints files that the editor reads (RunFile::what).
const char* const kConstraintsInput = "constraints file";
const char* const kLoadedConstraintsInput = "loaded constraints file";

/// What the editor writes: save-mesh, save-constraints, a screenshot.
enum class Output { Mesh, Constraints, Image };

/// The checks of an output before it is written (the library's, as the CLI makes them):
/// its name (a mesh format that is written, constraints named .json, an image named
/// .png), its folder, and that it
/// and the files written with it (a .gltf's .bin) replace none of `inputs`. Returns those
/// files. Throws naming the file.
std::vector<fs::path> check_output(Output kind, const fs::path& path, const MeshFile& mesh, const std::vector<RunFile>& inputs) {
  switch (kind) {
    case Output::Mesh: {
      check_mesh_output_name(path);
      check_run_files(inputs, mesh_output_files(path, "mesh", mesh));
      return files_written_by_write_mesh(path, mesh);
    }
    case Output::Constraints: {
      check_json_output_name(path, "constraints");  // (the CLI's: JSON under c.obj passed for a mesh)
      // The constraints read in (-c, or loaded) are the document the editor edits: saving
      // over one is what the panel's shared load/save name means, and the file is replaced
      // whole or not at all. The other inputs stay protected.
      std::vector<RunFile> protected_inputs;
      for (const RunFile& in : inputs)
        if (in.what != kConstraintsInput && in.what != kLoadedConstraintsInput) protected_inputs.push_back(in);
      check_run_files(protected_inputs, {{path, "constraints"}});
      break;
    }
    case Output::Image:
      check_png_name(path);
      check_run_files(inputs, {{path, "image"}});
      break;
  }
  return {path};
}

/// The output a script line writes, if any.
std::optional<Output> output_of(const std::string& command) {
  if (command == "save-mesh") return Output::Mesh;
  if (command == "save-constraints") return Output::Constraints;
  if (command == "screenshot" || command == "screenshot-window") return Output::Image;
  return std::nullopt;
}

}  // namespace

class Viewer final : public ScriptControl {
 public:
  explicit Viewer(const ViewRequest& request);
  ~Viewer() override;
  void run();

  // ScriptControl (also used by the panel and the mouse).
  void new_group(const std::string& name, bool anchor) override;
  void select_box(const std::string& group, float x0, float y0, float x1, float y1, bool add) override;
  void brush(const std::string& group, float x, float y, float radius, bool add) override;
  void select_vertices(const std::string& group, const std::vector<int>& vertices) override;
  void select_bone(const std::string& group, const std::string& bone, float min_weight) override;
  void drag(const std::string& group, float dx, float dy) override;
  void rotate(const std::string& group, float degrees) override;
  void set_setting(const std::string& key, const std::string& value) override;
  void set_view(const std::string& name) override;
  void frame_all() override;
  void screenshot(const fs::path& path, bool with_panel) override;
  void save_constraints(const fs::path& path) override;
  void load_constraints(const fs::path& path) override;
  void save_mesh(const fs::path& path) override;
  bool deformation_idle() override;
  bool shape_current() override { return !drag_in_ && frame_.generation == live_->request_generation(); }
  std::optional<std::string> settings_verdict() override { return live_->options_verdict(options_ticket_); }
  std::string deformation_error() override { return frame_.error; }
  void undo() override;
  void redo() override;
  void drag_in(int steps) override;
  void quit() override { quit_ = true; }
  /// For at_exit_during_view(): ends the running script as run() would (its outputs taken
  /// back) and returns its error.
  std::string fail_at_exit();

 private:
  /// `what` (a script's error) after taking its outputs back, saying so when one was.
  std::string script_failure(std::string what);
  /// The end of a script that did not reach its last line, in the words of fail_last.
  std::string unfinished_script_reason(const char* otherwise) const;
  int group_index(const std::string& name) const;
  std::string unused_name(const std::string& base) const;  // base, or "base 2", "base 3", ...
  /// Adds (or removes) vertices to group g; a vertex belongs to one group at most.
  void assign(int g, const std::vector<int>& vertices, bool add);
  std::vector<int> vertices_in_window(float x0, float y0, float x1, float y1, bool circle) const;
  Vector3d moved_centroid(const Group& g) const;
  void push_constraints();
  void push_targets();
  void collect_constraints(std::vector<int>& vertices, Eigen::MatrixX3d& targets) const;
  /// Runs an edit of the groups as one undo step (unless a mouse stroke is open: the
  /// stroke is the step). An edit that changes nothing leaves no step.
  template <class F>
  void edit(F&& action);
  void record(EditState before);  // an undo step back to `before`, if the groups changed
  void restore(EditState state);
  void finish_drag_in();  // an edit during a drag-in takes the handles to the whole way first
  // undo (from the undo list to the redo list) or redo (the other way).
  void step_through_history(std::vector<EditState>& from, std::vector<EditState>& to, const char* when_empty);
  void push_options();
  void update_colors();
  void update_overlay();
  void handle_mouse();
  void draw_panel();
  struct PendingScreenshot {
    fs::path path;
    bool for_script = false;  // asked for by a script line, which a failure then names
  };
  void take_screenshot(std::optional<PendingScreenshot>& pending);
  template <class F>
  void guarded(F&& action);
  /// Checks an output (check_output) and, for a script's line, keeps what is at its files
  /// so that the script's outputs are all or none; returns `path`.
  const fs::path& will_write(Output kind, const fs::path& path, bool for_script);
  bool script_running() const { return script_ && !script_->done(); }
  void run_frames();
  void report(const std::string& text, bool error) {
    message_ = text;
    message_is_error_ = error;
  }

  ViewRequest request_;
  // The files the viewer read, which no output may replace: those it started from (the
  // mesh and the files it reads, the constraints, skeleton and script files) and the
  // constraints files loaded since.
  std::vector<RunFile> inputs_;
  MeshFile file_;
  SkinWeights skin_;      // the rig's bones, for select-bone (empty without a rig)
  int bone_choice_ = 0;   // the panel's bone list
  std::optional<SkeletonEdges> skeleton_;
  GLFWwindow* window_ = nullptr;
  bool imgui_ready_ = false;
  std::unique_ptr<Renderer> renderer_;
  std::unique_ptr<LiveDeformer> live_;
  std::unique_ptr<ScriptRunner> script_;
  // A script's outputs, all or none (the CLI's rule for a run): kept until it has run its
  // last line, taken back when it fails (or the window is closed before its end).
  std::optional<OutputTransaction> script_outputs_;

  Camera camera_;
  DrawStyle style_;
  std::vector<Group> groups_;
  std::vector<int> owner_;  // #V: group of each vertex, -1 when free
  int current_ = 0;
  std::vector<EditState> undo_, redo_;
  std::optional<EditState> stroke_start_;  // the groups before the open mouse stroke (brush, move, rotate)
  // drag_in(): the handles at step/steps of their motions, the next step once it settles.
  struct DragIn {
    int step = 1, steps = 1;
  };
  std::optional<DragIn> drag_in_;
  int drag_in_steps_ = 20;  // the panel's choice
  DeformOptions options_;
  std::uint64_t options_ticket_ = 0;  // of the newest options sent to the worker
  int iterations_per_step_ = 2;
  LiveFrame frame_;
  int win_w_ = 1, win_h_ = 1, fb_w_ = 1, fb_h_ = 1;

  Tool tool_ = Tool::Camera;
  float brush_radius_ = 25;
  bool brush_remove_ = false;
  bool box_dragging_ = false;
  ImVec2 box_start_;
  bool show_constraints_ = true, show_skeleton_points_ = true, show_skeleton_edges_ = false, translucent_ = false;
  bool colors_dirty_ = true, overlay_dirty_ = true;
  std::string mesh_out_ = "deformed.obj", constraints_path_ = "constraints.json", screenshot_out_ = "screenshot.png";
  std::string new_group_name_ = "handle";
  std::string message_;
  bool message_is_error_ = false;
  std::optional<PendingScreenshot> pending_screenshot_, pending_window_screenshot_;  // taken after drawing
  std::optional<fs::path> pending_mesh_;  // the panel's save-mesh, made once shape_current()
  bool quit_ = false;
};

Viewer::Viewer(const ViewRequest& request)
    : request_(request),
      inputs_(mesh_input_files(request.mesh)) {
  inputs_.push_back({request.constraints, kConstraintsInput});
  inputs_.push_back({skeleton_spec_file(request.skeleton), "skeleton file"});
  inputs_.push_back({request.script, "script"});
  int width = 0, height = 0;
  parse_size(request.size, width, height);
  camera_.up = parse_axis(request.up);
  camera_.set_view(request.view);
  options_.method = parse_method(request.method);

  // Inputs first: a bad file fails before a window opens.
  file_ = read_mesh(request.mesh);
  skin_ = skin_weights(file_);
  const Mesh& mesh = file_.mesh;
  owner_.assign(mesh.vertex_count(), -1);
  frame_.U = mesh.V;
  if (!request.skeleton.empty()) skeleton_ = correlate_skeleton(mesh, load_or_extract_skeleton(request.skeleton, file_), request.skeleton_options);
  if (options_.method == Method::SkeletonArap && !skeleton_)
    throw InvalidInput("the skeleton-arap method needs a skeleton: -s SKELETON.json, -s auto to extract one from the mesh, or -s rig for a rigged scene's");
  if (!request.script.empty()) {
    script_ = std::make_unique<ScriptRunner>(read_script(request.script), request.script);
    // Its outputs are checked before any work, as the CLI checks its own: a line that
    // would write into a missing folder, replace an input (a constraints file that a line
    // before it loads included) or name a format that is not written fails now, at its line.
    std::vector<RunFile> inputs = inputs_;
    script_->check_each([&](const ScriptCommand& c) {
      if (c.args.size() != 1) return;  // (the line fails when it runs)
      if (c.name == "load-constraints") inputs.push_back({c.args[0], kLoadedConstraintsInput});
      if (const std::optional<Output> kind = output_of(c.name)) check_output(*kind, c.args[0], file_, inputs);
    });
    script_outputs_.emplace();
    view_exit.open_script = this;
    static const bool hooked = std::atexit(at_exit_during_view) == 0;
    (void)hooked;
  }

  glfwSetErrorCallback(glfw_error);
  const char* display = std::getenv("DISPLAY");
  if (!display || !*display)
    throw GlUnavailable("skelarap view needs a display ($DISPLAY is not set): run it under xvfb-run, or use skelarap render");
  if (!glfwInit()) throw GlUnavailable("GLFW cannot start: " + glfw_last_error);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_SAMPLES, 4);
  const std::string title = "skelarap view - " + fs::path(request.mesh).filename().string();
  window_ = glfwCreateWindow(width, height, title.c_str(), nullptr, nullptr);
  if (!window_) {
    glfwTerminate();
    throw GlUnavailable("no OpenGL 3.3 core window on display " + std::string(display) + ": " + glfw_last_error);
  }
  glfwMakeContextCurrent(window_);
  glfwSwapInterval(script_ ? 0 : 1);  // scripts run as fast as they can

  renderer_ = std::make_unique<Renderer>();
  renderer_->set_triangles(mesh.F);
  renderer_->set_positions(mesh.V);

  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini in the working folder
  ImGui::StyleColorsDark();
  ImGui_ImplGlfw_InitForOpenGL(window_, true);
  ImGui_ImplOpenGL3_Init("#version 330 core");
  imgui_ready_ = true;

  live_ = std::make_unique<LiveDeformer>(mesh, skeleton_);
  live_->set_iterations_per_step(iterations_per_step_);
  push_options();
  if (!request.constraints.empty()) {
    load_constraints(request.constraints);
  } else {
    new_group("anchors", true);
    new_group("handle", false);
    current_ = 0;
  }
  undo_.clear();  // the start is the first state, not an edit
  glfwGetWindowSize(window_, &win_w_, &win_h_);
  glfwGetFramebufferSize(window_, &fb_w_, &fb_h_);
  frame_all();
}

Viewer::~Viewer() {
  if (view_exit.open_script == this) view_exit.open_script = nullptr;
  live_.reset();  // joins the worker
  if (imgui_ready_) {
    ImGui_ImplOpenGL3_Shutdown();
    ImGui_ImplGlfw_Shutdown();
    ImGui::DestroyContext();
  }
  renderer_.reset();  // needs the context
  if (window_) {
    glfwDestroyWindow(window_);
    glfwTerminate();
  }
}

template <class F>
void Viewer::guarded(F&& action) {
  try {
    action();
  } catch (const std::exception& e) {
    report(e.what(), true);
  }
}

const fs::path& Viewer::will_write(Output kind, const fs::path& path, bool for_script) {
  const std::vector<fs::path> files = check_output(kind, path, file_, inputs_);
  if (for_script && script_outputs_) script_outputs_->will_write(files);
  return path;
}

// --- groups and constraints -----------------------------------------------------

std::string Viewer::unused_name(const std::string& base) const {
  auto taken = [&](const std::string& n) {
    return std::any_of(groups_.begin(), groups_.end(), [&](const Group& g) { return g.name == n; });
  };
  if (!taken(base)) return base;
  for (int k = 2;; ++k)
    if (!taken(base + " " + std::to_string(k))) return base + " " + std::to_string(k);
}

int Viewer::group_index(const std::string& name) const {
  for (size_t g = 0; g < groups_.size(); ++g)
    if (groups_[g].name == name) return int(g);
  std::string names;
  for (const Group& g : groups_) names += (names.empty() ? "" : ", ") + g.name;
  throw InvalidInput("no group '" + name + "' (groups: " + (names.empty() ? "none" : names) + ")");
}

void Viewer::new_group(const std::string& name, bool anchor) {
  if (name.empty()) throw InvalidInput("a group needs a name");
  for (const Group& g : groups_)
    if (g.name == name) throw InvalidInput("there is already a group '" + name + "'");
  edit([&] {
    Group g;
    g.name = name;
    g.anchor = anchor;
    int handles = 0;
    for (const Group& other : groups_) handles += other.anchor ? 0 : 1;
    g.color = anchor ? kAnchorColor : kHandleColors[handles % std::size(kHandleColors)];
    groups_.push_back(g);
    current_ = int(groups_.size()) - 1;
  });
}

void Viewer::assign(int g, const std::vector<int>& vertices, bool add) {
  // All checked before any is assigned: a failed call changes nothing.
  for (int v : vertices)
    if (v < 0 || v >= int(owner_.size()))
      throw InvalidInput("vertex " + std::to_string(v) + " is out of range (the mesh has " +
                         std::to_string(owner_.size()) + " vertices)");
  bool changed = false;
  for (int v : vertices) {
    const int to = add ? g : (owner_[v] == g ? -1 : owner_[v]);
    if (owner_[v] != to) owner_[v] = to, changed = true;
  }
  if (!changed) return;
  for (Group& group : groups_) group.vertices.clear();
  for (int v = 0; v < int(owner_.size()); ++v)
    if (owner_[v] >= 0) groups_[owner_[v]].vertices.push_back(v);
  // An unrotated group rotates about its bone's joint (its pivot) or else its own
  // centroid; a rotated one keeps its centre so that its motion stays what it was.
  for (Group& group : groups_) {
    if (group.vertices.empty()) group.pivot.reset(), group.center_bone.clear();  // a cleared group forgets its bone
    if (!group.R.isIdentity(1e-12) || group.vertices.empty()) continue;
    if (group.pivot) {
      group.center = *group.pivot;
      continue;
    }
    group.center_bone.clear();
    group.center.setZero();
    for (int v : group.vertices) group.center += file_.mesh.V.row(v).transpose();
    group.center /= double(group.vertices.size());
  }
  colors_dirty_ = true;
  push_constraints();
}

template <class F>
void Viewer::edit(F&& action) {
  finish_drag_in();
  if (stroke_start_) return action();
  EditState before{groups_, current_};
  try {
    action();
  } catch (...) {
    record(std::move(before));  // (the edits fail before they change anything, but if one did, it can be undone)
    throw;
  }
  record(std::move(before));
}

void Viewer::record(EditState before) {
  if (before.groups == groups_) return;
  if (undo_.size() == kMaxUndoSteps) undo_.erase(undo_.begin());
  undo_.push_back(std::move(before));
  redo_.clear();  // a new edit starts a new branch
}

void Viewer::restore(EditState state) {
  drag_in_.reset();
  std::vector<int> owner(owner_.size(), -1);
  for (size_t g = 0; g < state.groups.size(); ++g)
    for (int v : state.groups[g].vertices) owner[v] = int(g);
  // The same constrained vertices: only their targets change, no new factorization.
  bool same_vertices = true;
  for (size_t v = 0; v < owner.size() && same_vertices; ++v) same_vertices = (owner[v] >= 0) == (owner_[v] >= 0);
  groups_ = std::move(state.groups);
  owner_ = std::move(owner);
  current_ = std::clamp(state.current, 0, std::max(0, int(groups_.size()) - 1));
  colors_dirty_ = true;
  if (same_vertices) push_targets();
  else push_constraints();
}

void Viewer::undo() { step_through_history(undo_, redo_, "nothing to undo"); }
void Viewer::redo() { step_through_history(redo_, undo_, "nothing to redo"); }

void Viewer::step_through_history(std::vector<EditState>& from, std::vector<EditState>& to, const char* when_empty) {
  if (from.empty()) throw InvalidInput(when_empty);
  EditState state = std::move(from.back());
  from.pop_back();
  to.push_back({groups_, current_});
  restore(std::move(state));
}

void Viewer::collect_constraints(std::vector<int>& vertices, Eigen::MatrixX3d& targets) const {
  const double fraction = drag_in_ ? double(drag_in_->step) / drag_in_->steps : 1.0;
  vertices.clear();
  for (int v = 0; v < int(owner_.size()); ++v)
    if (owner_[v] >= 0) vertices.push_back(v);
  targets.resize(Eigen::Index(vertices.size()), 3);
  // Part way (drag-in): each handle's motion, once per group, by the fraction.
  std::vector<std::optional<Motion>> part_way(groups_.size());
  if (fraction < 1)
    for (size_t g = 0; g < groups_.size(); ++g)
      if (!groups_[g].anchor) part_way[g] = groups_[g].motion();
  for (size_t k = 0; k < vertices.size(); ++k) {
    const int g = owner_[vertices[k]];
    const Vector3d rest = file_.mesh.V.row(vertices[k]).transpose();
    const auto& motion = part_way[size_t(g)];
    targets.row(Eigen::Index(k)) = (motion ? motion->apply_part(rest, fraction) : groups_[g].apply(rest)).transpose();
  }
}

void Viewer::drag_in(int steps) {
  if (steps < 1 || steps > kMaxDragInSteps)
    throw InvalidInput("drag-in takes 1 to " + std::to_string(kMaxDragInSteps) + " steps, got " + std::to_string(steps));
  if (std::none_of(groups_.begin(), groups_.end(), [](const Group& g) { return g.moved() && !g.vertices.empty(); }))
    throw InvalidInput("nothing to drag in: no handle group is moved");
  drag_in_ = DragIn{1, steps};
  push_targets();
}

void Viewer::finish_drag_in() {
  if (!drag_in_) return;
  drag_in_.reset();
  push_targets();  // the whole motions at once
}

void Viewer::push_constraints() {
  std::vector<int> vertices;
  Eigen::MatrixX3d targets;
  collect_constraints(vertices, targets);
  live_->set_constraints(vertices, targets);
}

void Viewer::push_targets() {
  std::vector<int> vertices;
  Eigen::MatrixX3d targets;
  collect_constraints(vertices, targets);
  live_->set_targets(targets);
}

void Viewer::push_options() {
  options_ticket_ = live_->set_options(options_);
  overlay_dirty_ = true;
}

std::vector<int> Viewer::vertices_in_window(float x0, float y0, float x1, float y1, bool circle) const {
  // Window pixels -> framebuffer pixels (they differ on high-DPI screens).
  const float sx = float(fb_w_) / float(win_w_), sy = float(fb_h_) / float(win_h_);
  const float cx = x0 * sx, cy = y0 * sy, r = x1 * sx;
  const float lo_x = std::min(x0, x1) * sx, hi_x = std::max(x0, x1) * sx;
  const float lo_y = std::min(y0, y1) * sy, hi_y = std::max(y0, y1) * sy;
  std::vector<int> inside;
  const std::vector<Vector3f> pixels = camera_.project(frame_.U, fb_w_, fb_h_);
  for (int v = 0; v < int(pixels.size()); ++v) {
    const Vector3f& p = pixels[v];
    if (p.z() < -1 || p.z() > 1) continue;  // outside the clip volume
    const bool hit = circle ? (p.x() - cx) * (p.x() - cx) + (p.y() - cy) * (p.y() - cy) <= r * r
                            : p.x() >= lo_x && p.x() <= hi_x && p.y() >= lo_y && p.y() <= hi_y;
    if (hit) inside.push_back(v);
  }
  return inside;
}

void Viewer::select_box(const std::string& group, float x0, float y0, float x1, float y1, bool add) {
  const int g = group_index(group);
  edit([&] { assign(g, vertices_in_window(x0, y0, x1, y1, false), add); });
}

void Viewer::brush(const std::string& group, float x, float y, float radius, bool add) {
  const int g = group_index(group);
  edit([&] { assign(g, vertices_in_window(x, y, radius, 0, true), add); });
}

void Viewer::select_vertices(const std::string& group, const std::vector<int>& vertices) {
  const int g = group_index(group);
  edit([&] { assign(g, vertices, true); });
}

void Viewer::select_bone(const std::string& group, const std::string& bone, float min_weight) {
  if (skin_.bones.empty()) throw InvalidInput("the mesh has no rig: bones come with skinned glTF, FBX or COLLADA scenes");
  const SkinWeights::Bone* b = skin_.find(bone);
  if (b == nullptr) throw InvalidInput("the rig has no bone \"" + bone + "\" (skelarap info lists its bones)");
  if (!(min_weight > 0 && min_weight <= 1)) throw InvalidInput("the minimum weight must be in (0, 1]");
  const std::vector<int> vertices = b->vertices_bound(min_weight);
  if (vertices.empty()) throw InvalidInput("bone \"" + bone + "\" binds no vertex by a weight of " + std::to_string(min_weight) + " or more");
  const int g = group_index(group);
  edit([&] {
    assign(g, vertices, true);
    Group& chosen = groups_[g];
    chosen.pivot = b->origin;
    // Unrotated, it turns about the joint as its centre, saved by the bone's name: a turn
    // saved about its centroid with the translation that makes up for it ended in the same
    // pose, but `deform --steps` took it there the other way (the limb's root slid out of
    // the body by 1.5 radii half way).
    if (chosen.R.isIdentity(1e-12)) chosen.center = b->origin, chosen.center_bone = b->name;
  });
}

Vector3d Viewer::moved_centroid(const Group& g) const {
  Vector3d c = Vector3d::Zero();
  for (int v : g.vertices) c += g.apply(file_.mesh.V.row(v).transpose());
  return g.vertices.empty() ? c : Vector3d(c / double(g.vertices.size()));
}

void Viewer::drag(const std::string& group, float dx, float dy) {
  Group& g = groups_[group_index(group)];
  if (g.anchor) throw InvalidInput("'" + g.name + "' is an anchor group: anchors stay in place");
  if (g.vertices.empty()) throw InvalidInput("'" + g.name + "' has no vertices yet");
  const Vector3d m = moved_centroid(g);
  const float pixel = camera_.pixel_size_at(m.cast<float>(), fb_h_) * float(fb_h_) / float(win_h_);
  edit([&] { g.t += (pixel * (dx * camera_.right() - dy * camera_.screen_up())).cast<double>(); });
  push_targets();
}

void Viewer::rotate(const std::string& group, float degrees) {
  Group& g = groups_[group_index(group)];
  if (g.anchor) throw InvalidInput("'" + g.name + "' is an anchor group: anchors stay in place");
  if (g.vertices.empty()) throw InvalidInput("'" + g.name + "' has no vertices yet");
  // Rotate the moved group about its moved pivot (a bone's joint) or centroid m:
  // R <- Rd R, t <- Rd (c + t − m) + m − c.
  const Vector3d m = g.pivot ? g.apply(*g.pivot) : moved_centroid(g);
  const Vector3d axis = camera_.back().cast<double>().normalized();
  const Eigen::Matrix3d Rd = Eigen::AngleAxisd(double(degrees) * std::numbers::pi / 180, axis).toRotationMatrix();
  edit([&] {
    g.add_turn(axis, degrees);
    g.R = Rd * g.R;
    g.t = Rd * (g.center + g.t - m) + m - g.center;
  });
  push_targets();
}

void Viewer::set_setting(const std::string& key, const std::string& value) {
  if (key == "iterations") {
    const int n = parse_integer(value);
    if (n < 1 || n > 1000) throw InvalidInput("iterations per step must be 1..1000");
    iterations_per_step_ = n;
    live_->set_iterations_per_step(n);
    return;
  }
  // Ranges and combinations (poisson-ratio 0.7, volume global with lse) are left to the
  // core's Deformer, which the worker builds with them: settings_verdict() passes on
  // what it said, so that the ranges live in the library alone.
  DeformOptions o = options_;
  if (key == "method") o.method = parse_method(value);
  else if (key == "coupling") o.coupling = parse_coupling(value);
  else if (key == "skeleton-weight") o.skeleton_weight = parse_number(value);
  else if (key == "axis-weight") o.axis_weight = parse_number(value);
  else if (key == "poisson-ratio") o.poisson_ratio = parse_number(value);
  else if (key == "knot-spacing") o.knot_spacing = parse_number(value);
  else if (key == "volume") o.volume = parse_volume_constraint(value);
  else throw InvalidInput("unknown setting '" + key + "'");
  if (o.method == Method::SkeletonArap && !skeleton_)
    throw InvalidInput("the skeleton-arap method needs a skeleton: start the viewer with -s SKELETON.json");
  options_ = o;
  push_options();
}

void Viewer::set_view(const std::string& name) {
  camera_.set_view(name);
  frame_all();
}

void Viewer::frame_all() {
  Vector3f lo, hi;
  bounds(frame_.U.rows() ? frame_.U : file_.mesh.V, lo, hi);
  camera_.frame(lo, hi, float(fb_w_) / float(std::max(fb_h_, 1)));
}

void Viewer::screenshot(const fs::path& path, bool with_panel) {
  // Checked now, so that a script fails at this line; written after the frame is drawn.
  check_output(Output::Image, path, file_, inputs_);
  (with_panel ? pending_window_screenshot_ : pending_screenshot_) = PendingScreenshot{path, script_running()};
}

void Viewer::save_constraints(const fs::path& path) {
  const fs::path& out_path = will_write(Output::Constraints, path, script_running());  // checked before the work
  ConstraintSet set;
  for (const Group& g : groups_) {
    if (g.vertices.empty()) continue;  // a group must select something
    ConstraintGroup out;
    out.name = g.name;
    out.select.vertices = g.vertices;
    if (!g.anchor) out.motion = g.motion();
    set.groups.push_back(out);
  }
  if (set.groups.empty()) throw InvalidInput("nothing to save: no group has vertices");
  const std::string text = constraints_to_json(set);  // (refuses a motion that is not finite)
  write_text_file_atomically(out_path, text);
  report("saved constraints to " + path.string(), false);
}

void Viewer::load_constraints(const fs::path& path) {
  const ConstraintSet set = read_constraints(path);
  const ResolvedConstraints resolved = resolve_constraints(set, file_.mesh.V, path.string(), &skin_);
  std::vector<Group> groups;
  std::vector<int> owner(owner_.size(), -1);
  int handles = 0;
  for (size_t k = 0; k < set.groups.size(); ++k) {
    const ConstraintGroup& in = set.groups[k];
    Group g;
    g.name = in.name.empty() ? "group " + std::to_string(k) : in.name;
    g.anchor = !in.motion;
    g.color = g.anchor ? kAnchorColor : kHandleColors[handles++ % std::size(kHandleColors)];
    groups.push_back(g);
  }
  for (size_t i = 0; i < resolved.vertices.size(); ++i) {
    owner[resolved.vertices[i]] = resolved.group[i];
    groups[resolved.group[i]].vertices.push_back(resolved.vertices[i]);
  }
  for (size_t k = 0; k < groups.size(); ++k) {
    Group& g = groups[k];
    for (int v : g.vertices) g.center += file_.mesh.V.row(v).transpose();
    if (!g.vertices.empty()) g.center /= double(g.vertices.size());
    if (const auto& motion = set.groups[k].motion) {
      g.t = motion->translate;
      if (motion->rotate) {
        g.R = Eigen::AngleAxisd(motion->rotate->degrees * std::numbers::pi / 180, motion->rotate->axis.normalized()).toRotationMatrix();
        g.turn = Group::Turn{motion->rotate->axis.normalized(), motion->rotate->degrees};
        g.center = motion->rotate->center;
        if (const std::string& bone = motion->rotate->center_bone; !bone.empty()) {
          // A bone's name: its bind-pose origin, as resolve_constraints takes it (which
          // has checked above that the rig has the bone). The group turns about it too.
          g.center = skin_.find(bone)->origin;
          g.center_bone = bone;
          g.pivot = g.center;
        }
      }
    }
  }
  edit([&] {
    groups_ = std::move(groups);
    owner_ = std::move(owner);
    current_ = 0;
    for (size_t k = 0; k < groups_.size(); ++k)
      if (!groups_[k].anchor) {
        current_ = int(k);
        break;
      }
  });
  colors_dirty_ = true;
  push_constraints();
  // Read now: no output may replace it (the file that -c names is an input already).
  if (std::none_of(inputs_.begin(), inputs_.end(), [&](const RunFile& in) { return !in.path.empty() && same_file(in.path, path); }))
    inputs_.push_back({path, kLoadedConstraintsInput});
  report("loaded constraints from " + path.string(), false);
}

void Viewer::save_mesh(const fs::path& path) {
  // The shape solved for the current targets: right after an edit the one shown is still
  // the last request's (a drag's rest shape), where save-constraints saves the edit. A
  // script's line waits for it; the panel's save is made when it comes (run_frames).
  if (!shape_current() && !script_running()) {
    check_output(Output::Mesh, path, file_, inputs_);  // refused now rather than then
    pending_mesh_ = path;
    report("saving the mesh to " + path.string() + " once the deformation has caught up ...", false);
    return;
  }
  // write_mesh refuses a vertex that is not finite (naming it) before writing anything, and
  // writes a .gltf and its .bin all or none.
  write_mesh(will_write(Output::Mesh, path, script_running()), file_, frame_.U);
  std::string notes;  // what the format keeps (write_mesh_notes: a .dae's numbering, an .x3d's rig)
  for (const std::string& note : write_mesh_notes(path, file_)) notes += "; note: " + note;
  report("saved the mesh to " + path.string() + notes, false);
}

bool Viewer::deformation_idle() {
  return !drag_in_ && live_->idle(frame_.sequence);
}

// --- drawing ----------------------------------------------------------------------

void Viewer::update_colors() {
  std::vector<Vector3f> colors;
  if (show_constraints_) {
    colors.assign(owner_.size(), style_.mesh_color);
    for (size_t v = 0; v < owner_.size(); ++v)
      if (owner_[v] >= 0) colors[v] = groups_[owner_[v]].color;
  }
  renderer_->set_vertex_colors(colors);
  colors_dirty_ = false;
}

void Viewer::update_overlay() {
  Overlay overlay;
  if (skeleton_) {
    const bool deformed = frame_.skeleton_points.rows() == skeleton_->points.rows() && frame_.skeleton_points.rows() > 0;
    // Only skeleton-ARAP moves the skeleton points: with another method, show them
    // only while the mesh is at rest (elsewhere they would be stale).
    const bool at_rest = std::none_of(groups_.begin(), groups_.end(), [](const Group& g) { return g.moved(); });
    if (deformed || at_rest) overlay.add_skeleton(*skeleton_, frame_.U, deformed ? frame_.skeleton_points : skeleton_->points);
    if (!show_skeleton_edges_) overlay.line_endpoints.clear(), overlay.line_colors.clear();
    if (!show_skeleton_points_) overlay.points.clear(), overlay.point_colors.clear();
  }
  overlay.upload(*renderer_);
  overlay_dirty_ = false;
}

void Viewer::handle_mouse() {
  ImGuiIO& io = ImGui::GetIO();
  if (stroke_start_ && !ImGui::IsMouseDown(0)) {  // the stroke ended: it is one undo step
    record(std::move(*stroke_start_));
    stroke_start_.reset();
  }
  if (!io.WantCaptureKeyboard) {
    if (ImGui::IsKeyPressed(GLFW_KEY_F)) frame_all();
    // Ctrl+Z undoes, Ctrl+Shift+Z or Ctrl+Y redoes (not in the middle of a stroke).
    if (io.KeyCtrl && !stroke_start_) {
      if (ImGui::IsKeyPressed(GLFW_KEY_Z) && !io.KeyShift) undo();
      else if (ImGui::IsKeyPressed(GLFW_KEY_Y) || (ImGui::IsKeyPressed(GLFW_KEY_Z) && io.KeyShift)) redo();
    }
  }
  const bool dragging_tool = box_dragging_;
  if (io.WantCaptureMouse && !dragging_tool) return;
  const ImVec2 mouse = io.MousePos, delta = io.MouseDelta;
  if (io.MouseWheel != 0) camera_.distance *= std::pow(0.88f, io.MouseWheel);

  const bool pan = ImGui::IsMouseDown(2) || (ImGui::IsMouseDown(0) && io.KeyShift);
  const bool orbit = ImGui::IsMouseDown(1) || (ImGui::IsMouseDown(0) && !io.KeyShift && (tool_ == Tool::Camera || io.KeyAlt));
  if (pan && (delta.x != 0 || delta.y != 0)) {
    const float pixel = camera_.pixel_size_at(camera_.target, fb_h_) * float(fb_h_) / float(win_h_);
    camera_.target -= pixel * (delta.x * camera_.right() - delta.y * camera_.screen_up());
    return;
  }
  if (orbit) {
    camera_.yaw -= 0.008f * delta.x;
    camera_.pitch = std::clamp(camera_.pitch + 0.008f * delta.y, -1.55f, 1.55f);
    return;
  }
  if (current_ < 0 || current_ >= int(groups_.size())) return;
  const std::string& group = groups_[current_].name;
  const bool remove = brush_remove_ || io.KeyCtrl;
  switch (tool_) {
    case Tool::Camera:
      break;
    case Tool::Brush:
      if (ImGui::IsMouseClicked(0) && !stroke_start_) stroke_start_ = EditState{groups_, current_};
      if (ImGui::IsMouseDown(0)) brush(group, mouse.x, mouse.y, brush_radius_, !remove);
      break;
    case Tool::Box:
      if (ImGui::IsMouseClicked(0)) box_dragging_ = true, box_start_ = mouse;
      if (box_dragging_ && ImGui::IsMouseReleased(0)) {
        box_dragging_ = false;
        select_box(group, box_start_.x, box_start_.y, mouse.x, mouse.y, !remove);
      }
      break;
    case Tool::Move:
    case Tool::Rotate:
      if (ImGui::IsMouseClicked(0)) {
        // Grab the handle group nearest to the cursor (within 20 pixels), if any.
        float best = 20 * 20;
        const std::vector<Vector3f> pixels = camera_.project(frame_.U, fb_w_, fb_h_);
        for (int v = 0; v < int(owner_.size()) && v < int(pixels.size()); ++v) {
          if (owner_[v] < 0 || groups_[owner_[v]].anchor) continue;
          const Vector3f& p = pixels[v];
          const float x = p.x() * win_w_ / fb_w_ - mouse.x, y = p.y() * win_h_ / fb_h_ - mouse.y;
          if (x * x + y * y < best) best = x * x + y * y, current_ = owner_[v];
        }
        if (!stroke_start_) stroke_start_ = EditState{groups_, current_};
      }
      if (ImGui::IsMouseDown(0) && (delta.x != 0 || delta.y != 0) && !groups_[current_].anchor &&
          !groups_[current_].vertices.empty()) {
        if (tool_ == Tool::Move) drag(groups_[current_].name, delta.x, delta.y);
        else rotate(groups_[current_].name, -0.5f * delta.x);
      }
      break;
  }
}

void Viewer::draw_panel() {
  ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(330, float(win_h_) - 16), ImGuiCond_FirstUseEver);
  ImGui::Begin("skelarap");
  ImGui::TextUnformatted(fs::path(request_.mesh).filename().string().c_str());
  ImGui::Text("%d vertices, %d triangles", file_.mesh.vertex_count(), file_.mesh.face_count());
  // Two status lines that are always there, so the widgets below never jump.
  if (!frame_.error.empty()) {
    ImGui::TextColored(ImVec4(1, 0.7f, 0.3f, 1), "%s", frame_.error.c_str());
    if (ImGui::IsItemHovered()) ImGui::SetTooltip("%s", frame_.error.c_str());
  } else {
    const std::string status = std::string(deformation_idle() ? "deformation settled" : "deforming...") +
                               (frame_.warnings.empty() ? "" : " (" + std::to_string(frame_.warnings.size()) +
                                                                  " free parts follow the nearest part)");
    ImGui::TextUnformatted(status.c_str());
    if (ImGui::IsItemHovered() && !frame_.warnings.empty()) {
      std::string all;
      for (const std::string& w : frame_.warnings) all += w + "\n";
      ImGui::SetTooltip("%s", all.c_str());
    }
  }
  ImGui::TextColored(message_is_error_ ? ImVec4(1, 0.4f, 0.35f, 1) : ImVec4(0.5f, 0.9f, 0.5f, 1), "%s",
                     message_.empty() ? " " : message_.c_str());
  if (ImGui::IsItemHovered() && !message_.empty()) ImGui::SetTooltip("%s", message_.c_str());

  if (ImGui::CollapsingHeader("Deformation", ImGuiTreeNodeFlags_DefaultOpen)) {
    int method = int(options_.method);
    if (ImGui::Combo("method", &method, kMethods, skeleton_ ? 3 : 2)) guarded([&] { set_setting("method", kMethods[method]); });
    if (options_.method == Method::SkeletonArap) {
      int coupling = options_.coupling == Coupling::TwoWay ? 0 : 1;
      const char* couplings[] = {"two-way", "one-way"};
      if (ImGui::Combo("coupling", &coupling, couplings, 2)) guarded([&] { set_setting("coupling", couplings[coupling]); });
      float lambda = float(options_.skeleton_weight);
      if (ImGui::SliderFloat("lambda", &lambda, 0.01f, 100.0f, "%.3g", ImGuiSliderFlags_Logarithmic))
        guarded([&] { set_setting("skeleton-weight", std::to_string(lambda)); });
      if (options_.coupling == Coupling::TwoWay) {
        float axis = float(options_.axis_weight);
        if (ImGui::SliderFloat("axis weight", &axis, 0.0f, 100.0f, "%.3g"))
          guarded([&] { set_setting("axis-weight", std::to_string(axis)); });
        float nu = float(options_.poisson_ratio);
        if (ImGui::SliderFloat("Poisson ratio", &nu, 0.0f, 0.5f, "%.2f"))
          guarded([&] { set_setting("poisson-ratio", std::to_string(nu)); });
      }
    }
    if (options_.method != Method::Lse || options_.volume != VolumeConstraint::Off) {  // LSE has none
      int volume = int(options_.volume);
      if (ImGui::Combo("hold the volume", &volume, kVolumes, options_.method == Method::SkeletonArap ? 3 : 2))
        guarded([&] { set_setting("volume", kVolumes[volume]); });
    }
    int iterations = iterations_per_step_;
    if (ImGui::SliderInt("iterations/step", &iterations, 1, 20)) guarded([&] { set_setting("iterations", std::to_string(iterations)); });
    if (frame_.volume_defined) ImGui::Text("volume change  %+.3f %%", 100 * frame_.volume_change);
    else ImGui::Text("volume change  none (the mesh encloses no volume)");
    ImGui::Text("edge error     %.4f", frame_.edge_error);
    if (frame_.folded_edges > 0)  // the report's folded_edges: the surface creases or folds over
      ImGui::TextColored(ImVec4(1.0f, 0.45f, 0.3f, 1.0f), "folded edges   %d", frame_.folded_edges);
    else
      ImGui::Text("folded edges   0");
    ImGui::Text("ms/iteration   %.2f   (factor %.0f ms)", frame_.ms_per_iteration, frame_.factorization_ms);
    if (skeleton_ && options_.method == Method::SkeletonArap)
      ImGui::Text("skeleton       %d points, %d edges, spacing %.3g", int(skeleton_->points.rows()),
                  int(skeleton_->edges.size()), skeleton_->spacing);
    ImGui::Text("iterations     %d  %s", frame_.iterations, deformation_idle() ? "(settled)" : "(running)");
    ImGui::Text("FPS            %.0f", ImGui::GetIO().Framerate);
  }

  if (ImGui::CollapsingHeader("Tools", ImGuiTreeNodeFlags_DefaultOpen)) {
    int tool = int(tool_);
    ImGui::RadioButton("camera", &tool, int(Tool::Camera));
    ImGui::SameLine();
    ImGui::RadioButton("brush", &tool, int(Tool::Brush));
    ImGui::SameLine();
    ImGui::RadioButton("box", &tool, int(Tool::Box));
    ImGui::RadioButton("move", &tool, int(Tool::Move));
    ImGui::SameLine();
    ImGui::RadioButton("rotate", &tool, int(Tool::Rotate));
    tool_ = Tool(tool);
    ImGui::SliderFloat("brush radius", &brush_radius_, 3, 150, "%.0f px");
    ImGui::Checkbox("remove from group (or hold Ctrl)", &brush_remove_);
    ImGui::TextDisabled("left drag: tool (orbit in camera mode)\nright drag: orbit, middle/shift drag: pan\nwheel: zoom, F: frame all\nCtrl+Z: undo, Ctrl+Y or Ctrl+Shift+Z: redo");
  }

  if (ImGui::CollapsingHeader("Groups", ImGuiTreeNodeFlags_DefaultOpen)) {
    for (size_t g = 0; g < groups_.size(); ++g) {
      const Group& group = groups_[g];
      ImGui::PushID(int(g));
      ImGui::ColorButton("##c", ImVec4(group.color.x(), group.color.y(), group.color.z(), 1), ImGuiColorEditFlags_NoTooltip,
                         ImVec2(14, 14));
      ImGui::SameLine();
      char label[160];
      std::snprintf(label, sizeof label, "%s  (%zu, %s%s)", group.name.c_str(), group.vertices.size(),
                    group.anchor ? "anchor" : "handle", group.moved() ? ", moved" : "");
      if (ImGui::Selectable(label, int(g) == current_)) current_ = int(g);
      ImGui::PopID();
    }
    ImGui::InputText("name", &new_group_name_);
    if (ImGui::Button("new handle")) guarded([&] { new_group(unused_name(new_group_name_), false); });
    ImGui::SameLine();
    if (ImGui::Button("new anchor")) guarded([&] { new_group(unused_name(new_group_name_), true); });
    if (current_ >= 0 && current_ < int(groups_.size()) && !skin_.bones.empty()) {
      // A rig's bone: its vertices join the group, which then turns about the bone's joint.
      bone_choice_ = std::clamp(bone_choice_, 0, int(skin_.bones.size()) - 1);
      if (ImGui::BeginCombo("bone", skin_.bones[bone_choice_].name.c_str())) {
        for (int b = 0; b < int(skin_.bones.size()); ++b)
          if (ImGui::Selectable(skin_.bones[b].name.c_str(), b == bone_choice_)) bone_choice_ = b;
        ImGui::EndCombo();
      }
      ImGui::SameLine();
      if (ImGui::Button("add"))
        guarded([&] { select_bone(groups_[current_].name, skin_.bones[bone_choice_].name, float(BoneSelector{}.min_weight)); });
    }
    if (current_ >= 0 && current_ < int(groups_.size())) {
      if (ImGui::Button("clear")) guarded([&] { edit([&] { assign(current_, groups_[current_].vertices, false); }); });
      ImGui::SameLine();
      if (ImGui::Button("reset motion")) {
        edit([&] {
          groups_[current_].R.setIdentity();
          groups_[current_].t.setZero();
          groups_[current_].turn.reset();
        });
        push_targets();
      }
      ImGui::SameLine();
      if (ImGui::Button("delete")) {
        guarded([&] {
          edit([&] {
            assign(current_, groups_[current_].vertices, false);
            groups_.erase(groups_.begin() + current_);
            for (int& o : owner_) o = o > current_ ? o - 1 : o;
            current_ = std::max(0, current_ - 1);
          });
          colors_dirty_ = true;
          push_constraints();
        });
      }
    }
    if (ImGui::Button(drag_in_ ? "dragging in..." : "drag in")) guarded([&] { drag_in(drag_in_steps_); });
    if (ImGui::IsItemHovered())
      ImGui::SetTooltip("take the handles from rest along their motions in steps, each settled before the next\n"
                        "(as deform --steps; a turn of 360 degrees shows as a twist, not as the rest shape)");
    ImGui::SameLine();
    ImGui::SetNextItemWidth(90);
    ImGui::SliderInt("steps", &drag_in_steps_, 2, 100);
    ImGui::BeginDisabled(undo_.empty() || stroke_start_.has_value());
    if (ImGui::Button("undo")) guarded([&] { undo(); });
    ImGui::EndDisabled();
    ImGui::SameLine();
    ImGui::BeginDisabled(redo_.empty() || stroke_start_.has_value());
    if (ImGui::Button("redo")) guarded([&] { redo(); });
    ImGui::EndDisabled();
    ImGui::SameLine();
    ImGui::TextDisabled("Ctrl+Z, Ctrl+Y (%zu / %zu steps)", undo_.size(), redo_.size());
  }

  if (ImGui::CollapsingHeader("Display", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::Checkbox("flat", &style_.flat);
    ImGui::SameLine();
    ImGui::Checkbox("wireframe", &style_.wireframe);
    ImGui::SameLine();
    ImGui::Checkbox("translucent", &translucent_);
    if (ImGui::Checkbox("constraint colours", &show_constraints_)) colors_dirty_ = true;
    if (skeleton_) {
      if (ImGui::Checkbox("skeleton points", &show_skeleton_points_)) overlay_dirty_ = true;
      ImGui::SameLine();
      if (ImGui::Checkbox("skeleton edges", &show_skeleton_edges_)) {
        overlay_dirty_ = true;
        translucent_ = show_skeleton_edges_;  // they run inside the surface
      }
    }
    static int view = 0;
    if (ImGui::Combo("view", &view, kViews, int(std::size(kViews)))) guarded([&] { set_view(kViews[view]); });
    if (ImGui::Button("frame all (F)")) frame_all();
  }

  if (ImGui::CollapsingHeader("Files", ImGuiTreeNodeFlags_DefaultOpen)) {
    ImGui::InputText("##mesh", &mesh_out_);
    ImGui::SameLine();
    if (ImGui::Button("save mesh")) guarded([&] { save_mesh(mesh_out_); });
    ImGui::InputText("##constraints", &constraints_path_);
    ImGui::SameLine();
    if (ImGui::Button("save")) guarded([&] { save_constraints(constraints_path_); });
    ImGui::SameLine();
    if (ImGui::Button("load")) guarded([&] { load_constraints(constraints_path_); });
    ImGui::InputText("##screenshot", &screenshot_out_);
    ImGui::SameLine();
    if (ImGui::Button("screenshot")) guarded([&] { screenshot(screenshot_out_, false); });
  }
  ImGui::End();

  // Selection feedback, drawn over the scene (not part of screenshots).
  ImDrawList* draw = ImGui::GetForegroundDrawList();
  const ImVec2 mouse = ImGui::GetIO().MousePos;
  if (tool_ == Tool::Brush && !ImGui::GetIO().WantCaptureMouse) draw->AddCircle(mouse, brush_radius_, IM_COL32(255, 220, 60, 200), 48, 1.5f);
  if (box_dragging_) draw->AddRect(box_start_, mouse, IM_COL32(255, 220, 60, 220), 0, 0, 1.5f);
}

void Viewer::take_screenshot(std::optional<PendingScreenshot>& pending) {
  // Of the shape solved for the current targets, as save_mesh (a script's line waited for it).
  if (!pending || (!pending->for_script && !shape_current())) return;
  const PendingScreenshot shot = *pending;
  pending.reset();
  glReadBuffer(GL_BACK);
  try {
    write_png(will_write(Output::Image, shot.path, shot.for_script), read_pixels(fb_w_, fb_h_));
    report("saved a screenshot to " + shot.path.string(), false);
  } catch (const std::exception& e) {
    report(e.what(), true);
    // A script must not go on silently; its screenshot line ran in this frame's step().
    if (shot.for_script) script_->fail_last(e.what());
  }
}

std::string Viewer::script_failure(std::string what) {
  // Said only when a file was taken back (not for a write that failed, nor for a device
  // written in place).
  if (script_outputs_ && script_outputs_->roll_back()) what += " (the files the script wrote are taken back)";
  script_outputs_.reset();
  view_exit.open_script = nullptr;
  return what;
}

std::string Viewer::unfinished_script_reason(const char* otherwise) const {
  return interrupt_signal() != 0 ? std::string("interrupted by ") + signal_name(interrupt_signal()) + " before the script's end"
                               : otherwise;
}

std::string Viewer::fail_at_exit() {
  // The worker first (it waits for at most the iterations of one step): exit() runs this
  // from inside an X call of the main thread, past the destructor that would join it, and
  // the script's files are then taken back with nothing else running. (The worker takes
  // no X call and holds its lock only briefly, so the join cannot wait on this thread.)
  live_.reset();
  try {
    script_->fail_last(unfinished_script_reason("the display was lost before the script's end"));
  } catch (const InvalidInput& e) {
    return script_failure(e.what());
  }
  return {};
}

void Viewer::run() {
  const InterruptHandlers handlers;
  try {
    run_frames();
    if (script_running()) script_->fail_last(unfinished_script_reason("the window was closed before the script's end"));
  } catch (const InvalidInput& e) {
    // The script failed: its files are taken back now, before the window goes.
    const std::string what = script_failure(e.what());
    if (interrupt_signal() != 0) throw Interrupted(what, interrupt_signal());
    throw InvalidInput(what);
  }
}

void Viewer::run_frames() {
  while (!glfwWindowShouldClose(window_) && !quit_ && interrupt_signal() == 0) {  // (a signal closes it too)
    // Pace the loop: input wakes it at once; otherwise ~60 frames/s while the worker
    // deforms and a few when idle, so drawing does not starve the solver of CPU.
    const bool busy = !deformation_idle();
    glfwWaitEventsTimeout(script_running() ? (busy ? 1.0 / 60 : 0.001) : (busy ? 1.0 / 60 : 0.25));
    glfwGetWindowSize(window_, &win_w_, &win_h_);
    glfwGetFramebufferSize(window_, &fb_w_, &fb_h_);
    if (fb_w_ <= 0 || fb_h_ <= 0 || win_w_ <= 0 || win_h_ <= 0) {  // minimized
      glfwWaitEventsTimeout(0.1);
      continue;
    }
    LiveFrame newest;
    if (live_->latest(newest, frame_.sequence)) {
      frame_ = std::move(newest);
      renderer_->set_positions(frame_.U);
      overlay_dirty_ = true;
    }
    if (drag_in_ && live_->idle(frame_.sequence)) {  // this step settled: the next, or the end
      if (++drag_in_->step > drag_in_->steps) drag_in_.reset();
      else push_targets();
    }
    if (pending_mesh_ && shape_current()) guarded([&] { save_mesh(*std::exchange(pending_mesh_, std::nullopt)); });
    ImGui_ImplOpenGL3_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    if (script_running()) script_->step(*this);  // errors end the viewer with the line
    guarded([&] { handle_mouse(); });
    draw_panel();

    if (colors_dirty_) update_colors();
    if (overlay_dirty_) update_overlay();
    style_.mesh_alpha = translucent_ ? 0.35f : 1.0f;
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    renderer_->draw(camera_, fb_w_, fb_h_, style_);
    take_screenshot(pending_screenshot_);
    ImGui::Render();
    ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
    take_screenshot(pending_window_screenshot_);
    if (script_outputs_ && script_->done()) {  // it ran to its end
      script_outputs_->commit();
      script_outputs_.reset();
      view_exit.open_script = nullptr;
    }
    glfwSwapBuffers(window_);
  }
}

namespace {

void at_exit_during_view() {
  if (!view_exit.in_view) return;  // (the end of a run that went through run_view)
  view_exit.in_view = false;
  std::string failure = view_exit.failure;
  if (Viewer* viewer = view_exit.open_script) failure = viewer->fail_at_exit();
  if (!failure.empty()) std::fprintf(stderr, "error: %s\n", failure.c_str());
  // Interrupted, the process ends as run_view's caller ends it: 128 + the signal for a
  // script that did not finish, 0 for a window closed by it.
  if (interrupt_signal() != 0) {
    std::fflush(nullptr);
    std::_Exit(failure.empty() ? 0 : 128 + interrupt_signal());
  }
}

}  // namespace

void run_view(const ViewRequest& request) {
  std::exception_ptr failure;
  {
    Viewer viewer(request);
    view_exit.in_view = true;
    try {
      viewer.run();
    } catch (const std::exception& e) {
      view_exit.failure = e.what();  // for at_exit_during_view, should the teardown lose the display
      failure = std::current_exception();
    }
  }  // the window goes
  view_exit = ViewExit{};
  if (failure) std::rethrow_exception(failure);
}

}  // namespace skelarap::viewer
