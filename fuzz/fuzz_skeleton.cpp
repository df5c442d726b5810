// libFuzzer target: the skeleton JSON (see run_skeleton in fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return skelarap::fuzz::run_skeleton(data, size);
}
