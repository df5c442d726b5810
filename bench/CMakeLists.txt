add_executable(skelarap_bench skelarap_bench.cpp)
target_link_libraries(skelarap_bench PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json CLI11::CLI11)
get_filename_component(SKELARAP_SHARED_DIR ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
target_compile_definitions(skelarap_bench PRIVATE SKELARAP_SHARED_DIR="${SKELARAP_SHARED_DIR}" SKELARAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Microbenchmark of the local step's closest rotation (Horn's method vs JacobiSVD).
add_executable(rotation_bench rotation_bench.cpp)
target_link_libraries(rotation_bench PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json)
target_include_directories(rotation_bench PRIVATE ${PROJECT_SOURCE_DIR}/src)
# Microbenchmark of the global step's parts: ordering, factorization, fused 3-column solve.
add_executable(solver_bench solver_bench.cpp)
target_link_libraries(solver_bench PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json CLI11::CLI11)
target_include_directories(solver_bench PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_compile_definitions(solver_bench PRIVATE SKELARAP_SHARED_DIR="${SKELARAP_SHARED_DIR}")

# skelarap ARAP against CGAL's Surface_mesh_deformation (ORIGINAL_ARAP) in one process
# run (bench/cgal_bench.cpp). Optional: CGAL's headers take minutes to compile, so the
# target is built only on request:
#   apt-get install libcgal-dev        (scripts/install-deps.sh lists it)
#   cmake -S . -B build -DSKELARAP_BUILD_CGAL_BENCH=ON && cmake --build build --target cgal_bench
# Without the option the target is still defined when CGAL is found, but EXCLUDE_FROM_ALL:
# `cmake --build build --target cgal_bench` builds it, `cmake --build build` does not.
option(SKELARAP_BUILD_CGAL_BENCH "Build bench/cgal_bench (needs CGAL, libcgal-dev) in the default build" OFF)
find_package(CGAL QUIET)
if(CGAL_FOUND)
  add_executable(cgal_bench cgal_bench.cpp)
  if(NOT SKELARAP_BUILD_CGAL_BENCH)
    set_target_properties(cgal_bench PROPERTIES EXCLUDE_FROM_ALL ON)
  endif()
  target_link_libraries(cgal_bench PRIVATE skelarap::skelarap CGAL::CGAL Eigen3::Eigen nlohmann_json::nlohmann_json CLI11::CLI11)
  # CGAL's default sparse solver and closest-rotation traits are the Eigen ones.
  target_compile_definitions(cgal_bench PRIVATE CGAL_EIGEN3_ENABLED SKELARAP_SHARED_DIR="${SKELARAP_SHARED_DIR}")
  message(STATUS "skelarap: cgal_bench = available (CGAL ${CGAL_VERSION}; in the default build: ${SKELARAP_BUILD_CGAL_BENCH})")
elseif(SKELARAP_BUILD_CGAL_BENCH)
  message(WARNING "skelarap: SKELARAP_BUILD_CGAL_BENCH is ON but CGAL was not found (apt-get install libcgal-dev); cgal_bench skipped")
endif()

# Where a deformation loses volume, per skeleton point's slice (docs/results.md, cactus study).
add_executable(volume_slices volume_slices.cpp)
target_link_libraries(volume_slices PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json CLI11::CLI11)

# The figures of a frame: measure_deformation against DeformationMeter (the editor's).
add_executable(metrics_bench metrics_bench.cpp)
target_link_libraries(metrics_bench PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json CLI11::CLI11)
target_compile_definitions(metrics_bench PRIVATE SKELARAP_SHARED_DIR="${SKELARAP_SHARED_DIR}")

# A bench pointed at a missing shared folder says which file it could not open and exits
# with 1 (bench_main.h), instead of dying on an uncaught exception.
foreach(bench skelarap_bench solver_bench metrics_bench)
  add_test(NAME ${bench}.MissingSharedFolderIsAClearError
    COMMAND bash -c [[out=$("$0" --shared /nonexistent/shared 2>&1); rc=$?; echo "$out"; echo "exit code $rc"
                      [ "$rc" -eq 1 ] && grep -q "^error: .*/nonexistent/shared/bench/" <<< "$out"]] $<TARGET_FILE:${bench}>)
endforeach()
