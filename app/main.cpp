// dragd3d: the command-line entry point. Parses the subcommand, runs it, and turns every
// dragd3d::Error into one line on stderr and a non-zero exit.
#include <ATen/Parallel.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdio>
#include <exception>
#include <map>
#include <string>

#include "command.h"
#include "version.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/core/log.h"
#include "dragd3d/core/threads.h"
#include "dragd3d/geometry/parallel.h"

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  dragd3d::configure_allocator();
  CLI::App cli{"dragd3d " DRAGD3D_VERSION
               ": drag points of a triangle mesh; the rest of the region follows, rigid parts stay "
               "rigid, and a Stable Diffusion prior keeps the object plausible (DragD3D)."};
  cli.require_subcommand(1);
  cli.set_version_flag("--version", dragd3d::app::version_text(), "Version, git commit, LibTorch version, CUDA");
  int verbose = 0;
  bool quiet = false;
  cli.add_flag("-v,--verbose", verbose, "More log output (debug)");
  cli.add_flag("-q,--quiet", quiet, "Warnings and errors only");

  std::map<CLI::App*, dragd3d::app::Action> actions;
  for (const auto& setup : dragd3d::app::registered_commands()) {
    auto [sub, action] = setup(cli);
    actions[sub] = std::move(action);
  }
  // "dragd3d nosuch": CLI11 would say "A subcommand is required"; name the word and the commands.
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.empty() || arg[0] == '-') continue;  // the global options take no values
    bool known = false;
    std::string names;
    for (const CLI::App* sub : cli.get_subcommands([](CLI::App*) { return true; })) {  // in --help's order
      known = known || sub->check_name(arg);
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::fprintf(stderr, "dragd3d: error: unknown command '%s'; commands: %s (dragd3d --help)\n", arg.c_str(),
                   names.c_str());
      return 2;
    }
    break;
  }
  try {
    cli.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return cli.exit(e);
  }
  dragd3d::log::set_verbosity(quiet ? 0 : 1 + verbose);
  // SIGINT / SIGTERM: a command that polls stops cleanly; any other ends at once but leaves no
  // temporary file (core/interrupt.h). `serve` and `batch` install their own.
  dragd3d::install_interrupt_handlers();
  try {
    // LibTorch defaults to one thread here; use the machine (or DRAGD3D_THREADS), fewer while
    // other processes keep cores busy.
    dragd3d::configure_threads();
    if (const int ran = dragd3d::parallel_for_threads(); ran < at::get_num_threads())
      dragd3d::log::warn("parallel loops run on {} of {} threads: this build lacks OpenMP (rebuild with "
                         "scripts/setup.sh)", ran, at::get_num_threads());
    for (auto& [sub, action] : actions)
      if (sub->parsed()) return action();
    return 2;
  } catch (const dragd3d::Interrupted& e) {
    std::fprintf(stderr, "dragd3d: interrupted\n");
    return 128 + (e.signal() > 0 ? e.signal() : SIGINT);
  } catch (const dragd3d::Error& e) {
    std::fprintf(stderr, "dragd3d: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "dragd3d: error: %s\n", e.what());
    return 1;
  }
}
