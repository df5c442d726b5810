#pragma once
// SIGINT and SIGTERM (Ctrl+C, kill) for the front ends: noted, not obeyed where they land,
// so that a run stops at its next safe point and takes back what it wrote (an
// OutputTransaction's rollback) instead of leaving a partial or mixed set of files with a
// hidden kept copy or a temporary file beside them.
#include <skelarap/errors.h>

#include <csignal>
#include <string>

namespace skelarap::app {

/// While one lives, SIGINT and SIGTERM set interrupt_signal() instead of ending the
/// process. A signal ignored when it was made (a background job's SIGINT) stays ignored,
/// as shells expect. They nest: the inner one puts the outer one's handling back.
class InterruptHandlers {
 public:
  InterruptHandlers();
  ~InterruptHandlers();
  InterruptHandlers(const InterruptHandlers&) = delete;
  InterruptHandlers& operator=(const InterruptHandlers&) = delete;

 private:
  struct sigaction previous_[2]{};
};

/// The signal that asked the run to stop (SIGINT, SIGTERM), 0 until one does.
int interrupt_signal();
/// "SIGINT", "SIGTERM" or "a signal".
const char* signal_name(int signal);

/// A run ended by SIGINT or SIGTERM: it fails as any failed run does, its files taken
/// back, and the process should exit with 128 + signal() (130 for SIGINT), as a shell
/// reports a command that the signal ended.
class Interrupted : public InvalidInput {
 public:
  Interrupted(const std::string& what, int signal) : InvalidInput(what), signal_(signal) {}
  int signal() const { return signal_; }

 private:
  int signal_;
};

/// Throws Interrupted ("interrupted by SIGINT <where>: nothing is written") when a signal
/// has come; a safe point of a long run (between iterations, before each frame, before
/// the outputs are committed).
void stop_if_interrupted(const std::string& where);

}  // namespace skelarap::app
