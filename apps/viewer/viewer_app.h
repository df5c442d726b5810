#pragma once
/// \file viewer_app.h
/// `skelarap view`: the interactive window (GLFW, OpenGL 3.3 core, Dear ImGui).

#include <skelarap/errors.h>
#include <skelarap/skeleton.h>

#include "interrupts.h"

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

/// A script ended by SIGINT or SIGTERM (Ctrl+C, kill) fails as any failed script does,
/// its files taken back: app::Interrupted.
using app::Interrupted;

/// Opens the window and runs until it is closed (or the script quits). SIGINT and SIGTERM
/// close it as the window's close button does, once the window is open; a script still
/// running then fails (Interrupted). Throws skelarap::Error for bad inputs, a missing
/// display or a failing script line.
void run_view(const ViewRequest& request);

}  // namespace skelarap::viewer
