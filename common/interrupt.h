// Prompt, clean stops on Ctrl-C (SIGINT) and SIGTERM.
//
// The programs install the handlers once at start. A signal only sets a flag;
// long loops poll interrupted() (cheap: one relaxed atomic load) at least every
// few milliseconds of work, stop, and return interrupted_status() up their call
// chain like any other failure, so destructors run and AtomicFile removes its
// temporary file. A second signal while the first is being honoured ends the
// process at once (exit status 128 + signal), for a stop that is stuck.
#pragma once

#include <string>
#include <vector>

#include "common/status.h"

namespace loom {

// Installs the SIGINT and SIGTERM handlers (idempotent).
void install_interrupt_handlers();

// Whether a stop was requested. Safe from any thread.
bool interrupted();

// The signal that requested the stop (SIGINT, SIGTERM), or 0 when none did.
int interrupt_signal();

// Requests a stop as if `signal_number` had arrived (tests; resume checkpoints).
void request_interrupt(int signal_number);

// Forgets a requested stop (tests only).
void clear_interrupt();

// "interrupted by SIGINT" (or SIGTERM): the Status a stopped computation returns.
Status interrupted_status();

// The exit status a program returns after a stop: 128 + the signal (130 for SIGINT).
int interrupted_exit_code();

// What a program prints after a stop: "interrupted by SIGINT; nothing written to
// OUT.exr, OUT.png" or, when some outputs were already in place,
// "interrupted by SIGINT after writing OUT.exr; nothing written to OUT.png".
std::string interrupted_message(const std::vector<std::string>& written, const std::vector<std::string>& not_written);

}  // namespace loom
