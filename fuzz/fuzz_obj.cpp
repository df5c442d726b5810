// libFuzzer target: the OBJ reader (in memory, through detail::read_obj), then what the
// commands do with a mesh that reads (see fuzz_common.h).
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  return skelarap::fuzz::run_mesh_reader(skelarap::detail::read_obj, "fuzz.obj", data, size);
}
