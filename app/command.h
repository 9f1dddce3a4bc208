// Registry of CLI subcommands. Each cmd_*.cpp defines a static Registrar that adds its
// subcommand to the CLI11 app and returns the function to run when it is chosen.
#pragma once

#include <CLI/CLI.hpp>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace dragd3d::app {

/// What a subcommand's setup returns: the action run after parsing; its return is the exit code.
using Action = std::function<int()>;

/// Adds the subcommand's options to `parent` (a new CLI::App* via parent.add_subcommand) and
/// returns the subcommand together with its action.
using Setup = std::function<std::pair<CLI::App*, Action>(CLI::App& parent)>;

struct Registrar {
  Registrar(int order, Setup setup);
};

/// All registered subcommands, sorted by `order` (the order `--help` lists them in).
std::vector<Setup> registered_commands();

/// True when stdout is a terminal (progress bars), false for pipes and files (plain lines).
bool stdout_is_tty();

}  // namespace dragd3d::app
