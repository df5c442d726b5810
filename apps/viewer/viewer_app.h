#pragma once
/// \file viewer_app.h
/// `skelarap view`: the interactive window (GLFW, OpenGL 3.3 core, Dear ImGui).

#include <skelarap/errors.h>
#include <skelarap/skeleton.h>

#include <string>

namespace skelarap::viewer {

struct ViewRequest {
  std::string mesh, constraints, skeleton;
  std::string method = "arap";
  std::string script;             ///< commands to run, one per line (tests, demos)
  std::string size = "1280x800";
  std::string view = "front";
  std::string up = "z";
  SkeletonOptions skeleton_options;  ///< how the skeleton is sampled and joined to the surface
};

/// A script ended by SIGINT or SIGTERM (Ctrl+C, kill): it fails as any failed script
/// does, its files taken back, and the process should exit with 128 + signal() (130 for
/// SIGINT), as a shell reports a command that the signal ended.
class Interrupted : public InvalidInput {
 public:
  Interrupted(const std::string& what, int signal) : InvalidInput(what), signal_(signal) {}
  int signal() const { return signal_; }

 private:
  int signal_;
};

/// Opens the window and runs until it is closed (or the script quits). SIGINT and SIGTERM
/// close it as the window's close button does, once the window is open; a script still
/// running then fails (Interrupted). Throws skelarap::Error for bad inputs, a missing
/// display or a failing script line.
void run_view(const ViewRequest& request);

}  // namespace skelarap::viewer
