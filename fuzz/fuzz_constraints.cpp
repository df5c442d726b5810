// libFuzzer target: the constraints JSON (see run_constraints in fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return skelarap::fuzz::run_constraints(data, size);
}
