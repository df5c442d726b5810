#pragma once
/// \file view_commands.h
/// Registers the `view` (interactive window) and `render` (offscreen PNG)
/// subcommands on the skelarap command line. Implemented in apps/cli/view_commands.cpp.

namespace CLI {
class App;
}

/// Adds `view` and `render`; their callbacks run the command during parsing.
void add_view_commands(CLI::App& app);
