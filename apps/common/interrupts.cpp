#include "interrupts.h"

namespace skelarap::app {
namespace {

/// Set by the handler, which may do nothing else (async-signal-safe).
volatile std::sig_atomic_t noted_signal = 0;
extern "C" void note_interrupt(int signal) { noted_signal = signal; }
constexpr int kSignals[2] = {SIGINT, SIGTERM};

}  // namespace

InterruptHandlers::InterruptHandlers() {
  noted_signal = 0;
  struct sigaction action {};
  action.sa_handler = note_interrupt;
  sigemptyset(&action.sa_mask);
  action.sa_flags = SA_RESTART;  // a write under way goes on, not fails with EINTR
  for (int k = 0; k < 2; ++k)
    if (::sigaction(kSignals[k], nullptr, &previous_[k]) == 0 && previous_[k].sa_handler != SIG_IGN)
      ::sigaction(kSignals[k], &action, nullptr);
}

InterruptHandlers::~InterruptHandlers() {
  for (int k = 0; k < 2; ++k) ::sigaction(kSignals[k], &previous_[k], nullptr);
}

int interrupt_signal() { return noted_signal; }

const char* signal_name(int signal) { return signal == SIGINT ? "SIGINT" : signal == SIGTERM ? "SIGTERM" : "a signal"; }

void stop_if_interrupted(const std::string& where) {
  if (const int signal = noted_signal; signal != 0)
    throw Interrupted(std::string("interrupted by ") + signal_name(signal) + " " + where + ": nothing is written", signal);
}

}  // namespace skelarap::app
