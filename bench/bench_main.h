#pragma once
// The benches' way out on an error: a missing ../shared, a bad mesh or constraints file
// is reported on stderr with the file at fault and exit code 1, instead of an uncaught
// exception (std::terminate: "terminate called after throwing...", abort, core dump).

#include <exception>
#include <iostream>

namespace skelarap::bench {

/// main's body: run(argc, argv), its exceptions turned into "error: ..." and 1.
inline int main_reporting_errors(int (*run)(int, char**), int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << std::endl;
    return 1;
  }
}

}  // namespace skelarap::bench
