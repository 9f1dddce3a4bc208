// Ctrl-C and SIGTERM: a stop flag that long computations poll at fine grain (between network
// blocks and render passes, core of issue 38 row 2), so a signal is honoured within a second or
// two even inside one long iteration, and a registry of the temporary files being written, so a
// signal that ends the process leaves none behind.
//
// install_interrupt_handlers() (the CLI's main) catches SIGINT and SIGTERM. While some code polls
// the flag (an InterruptHandledScope or InterruptibleScope is alive) a signal only sets it: the
// check points inside an InterruptibleScope throw Interrupted, and the job that armed the scope
// stops as it does between iterations (EditJob writes the partial result). With no scope alive,
// or at the third signal, the handler removes every registered temporary file and ends the
// process with the signal's default action, as without a handler.
#pragma once

#include <filesystem>
#include <stdexcept>

namespace dragd3d {

/// Thrown at a check point once a signal asked to stop. Not a dragd3d::Error: handlers of
/// errors must not take it for one. The job that armed the InterruptibleScope catches it.
class Interrupted : public std::runtime_error {
 public:
  explicit Interrupted(int signal) : std::runtime_error("interrupted"), signal_(signal) {}
  /// SIGINT or SIGTERM (or 0 when requested without a signal).
  int signal() const { return signal_; }

 private:
  int signal_;
};

/// Catches SIGINT and SIGTERM with the handler described above. Installed even where the
/// process inherited SIGINT as ignored (a script's `cmd &` job): a polling command (edit, batch)
/// started in the background still stops on a SIGINT and writes its partial result, as `edit`
/// always did (docs/edit.md "Interrupting"); a command that does not poll keeps ignoring a signal
/// it inherited as ignored. `ignore_inherited` = true keeps an inherited SIG_IGN altogether.
void install_interrupt_handlers(bool ignore_inherited = false);

/// True once a signal (or request_interrupt) asked to stop.
bool interrupt_requested();
/// The signal that asked (SIGINT, SIGTERM), 0 for request_interrupt() or none.
int interrupt_signal();
/// Sets the flag as a signal would (tests, a front end's cancel).
void request_interrupt(int signal = 0);
/// Clears the flag (tests, before a new job).
void clear_interrupt();

/// A check point: throws Interrupted when the flag is set and an InterruptibleScope is alive
/// (anywhere in the process). Costs one atomic load.
void throw_if_interrupted();

/// While alive, signals set the flag instead of ending the process (the code polls
/// interrupt_requested(), e.g. between iterations). Nests.
class InterruptHandledScope {
 public:
  InterruptHandledScope();
  ~InterruptHandledScope();
  InterruptHandledScope(const InterruptHandledScope&) = delete;
  InterruptHandledScope& operator=(const InterruptHandledScope&) = delete;
};

/// While alive, signals set the flag instead of ending the process, and throw_if_interrupted()
/// throws. Nests.
class InterruptibleScope {
 public:
  InterruptibleScope();
  ~InterruptibleScope();
  InterruptibleScope(const InterruptibleScope&) = delete;
  InterruptibleScope& operator=(const InterruptibleScope&) = delete;

 private:
  InterruptHandledScope handled_;
};

/// Registers a temporary file (atomic_file.h) for removal when a signal ends the process;
/// unregister_temporary once it was renamed or removed. Async-signal-safe removal: the paths are
/// kept in fixed storage (paths over 4095 bytes, or more than 256 at once, are not registered).
void register_temporary(const std::filesystem::path& tmp);
void unregister_temporary(const std::filesystem::path& tmp);
/// Removes every registered temporary file now (what the handler does before ending the process).
void remove_registered_temporaries();

}  // namespace dragd3d
