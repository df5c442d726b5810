# libFuzzer targets: one per input kind (the mesh readers, the constraints JSON, the
# skeleton JSON). Build them as a separate clang build, e.g.
#
#   CC=clang CXX=clang++ cmake -S . -B build-fuzz -DSKELARAP_BUILD_FUZZERS=ON \
#     -DSKELARAP_BUILD_TESTS=OFF -DSKELARAP_BUILD_BENCH=OFF -DSKELARAP_BUILD_APPS=OFF \
#     -DSKELARAP_BUILD_VIEWER=OFF -DSKELARAP_BUILD_PYTHON=OFF -DCMAKE_BUILD_TYPE=RelWithDebInfo
#   (or: cmake --preset fuzz && cmake --build --preset fuzz -j2)
#   cmake --build build-fuzz -j2
#   fuzz/run_all.sh 60            # every target for 60 s, prints executions per target
#
# The library itself is compiled with coverage instrumentation (-fsanitize=fuzzer-no-link)
# and AddressSanitizer + UndefinedBehaviorSanitizer (added here unless SKELARAP_SANITIZE
# already did), so that a bug inside the readers is found where it happens.

if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "SKELARAP_BUILD_FUZZERS needs clang (libFuzzer): configure with CC=clang CXX=clang++ "
                      "(Debian: apt-get install clang libclang-rt-14-dev)")
endif()

set(SKELARAP_FUZZ_SANITIZERS address,undefined)
target_compile_options(skelarap PRIVATE -fsanitize=fuzzer-no-link)
if(NOT SKELARAP_SANITIZE)
  target_compile_options(skelarap PRIVATE -fsanitize=${SKELARAP_FUZZ_SANITIZERS} -fno-omit-frame-pointer
                                          -fno-sanitize-recover=undefined)
endif()

# Each target: fuzz_<name> from fuzz_<name>.cpp, seeds in corpus/<name>/.
set(SKELARAP_FUZZ_TARGETS obj off ply stl constraints skeleton)
foreach(name IN LISTS SKELARAP_FUZZ_TARGETS)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR}/src ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(fuzz_${name} PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json)
  target_compile_options(fuzz_${name} PRIVATE -Wall -Wextra -fsanitize=fuzzer,${SKELARAP_FUZZ_SANITIZERS}
                                              -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,${SKELARAP_FUZZ_SANITIZERS})
endforeach()
list(JOIN SKELARAP_FUZZ_TARGETS ", " SKELARAP_FUZZ_LIST)
message(STATUS "skelarap: fuzz targets (fuzz_<name>) = ${SKELARAP_FUZZ_LIST} (run fuzz/run_all.sh SECONDS)")
