cmake_minimum_required(VERSION 3.25)
project(skelarap VERSION 0.1.0 LANGUAGES CXX)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(SKELARAP_BUILD_TESTS "Build the GoogleTest suite" ON)
option(SKELARAP_BUILD_BENCH "Build the benchmark executable" ON)
option(SKELARAP_BUILD_APPS "Build the command-line program" ON)
option(SKELARAP_BUILD_PYTHON "Build the Python module (needs pybind11, python3-dev, numpy)" ON)
option(SKELARAP_WITH_CHOLMOD "Use SuiteSparse CHOLMOD for the sparse Cholesky (else Eigen SimplicialLDLT)" ON)
option(SKELARAP_WERROR "Treat warnings as errors" OFF)
option(SKELARAP_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(SKELARAP_BUILD_FUZZERS "Build the libFuzzer targets in fuzz/ (clang only; see fuzz/run_all.sh)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

include(GNUInstallDirs)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3 REQUIRED)
find_package(embree 3 REQUIRED)
find_package(TBB REQUIRED)
if(SKELARAP_WITH_CHOLMOD)
  find_package(CHOLMOD)
endif()

if(SKELARAP_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Scene formats (glTF, FBX, COLLADA, …) through assimp: optional. Only src/io_scene.cpp
# includes it. Linked by its plain name so that the installed static library's export
# needs no find_dependency (Debian's libassimp is in the default library path).
option(SKELARAP_WITH_ASSIMP "Read and write scene formats (glTF, FBX, COLLADA, ...) with assimp" ON)
if(SKELARAP_WITH_ASSIMP)
  find_package(assimp 5 QUIET)
endif()

option(SKELARAP_WITH_CGAL "Build the skeleton extraction (skelarap extract-skeleton, -s auto) with CGAL" ON)
if(SKELARAP_WITH_CGAL)
  find_package(CGAL QUIET)
endif()

# --- core library ---------------------------------------------------------------
file(GLOB SKELARAP_SOURCES CONFIGURE_DEPENDS src/*.cpp src/detail/*.cpp)
add_library(skelarap ${SKELARAP_SOURCES})
add_library(skelarap::skelarap ALIAS skelarap)
target_include_directories(skelarap
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(skelarap
  PUBLIC Eigen3::Eigen
  PRIVATE nlohmann_json::nlohmann_json embree TBB::tbb)
target_compile_options(skelarap PRIVATE -Wall -Wextra $<$<BOOL:${SKELARAP_WERROR}>:-Werror>)
# Eigen matrices cross the API (results are allocated in the library and freed in the
# caller, and the other way round), so both sides must agree on Eigen's allocator. Eigen
# picks it from the compiler flags: a program built with -march=native or -mavx (32-byte
# alignment) or with -fsanitize=address took Eigen's own aligned allocator and freed the
# library's plain malloc blocks with it (a crash at the first DeformResult). The library
# is built for baseline x86-64, where these two are Eigen's own values; PUBLIC gives them
# to every program that links it (test: install_and_find_package, with -mavx2).
target_compile_definitions(skelarap PUBLIC EIGEN_MAX_ALIGN_BYTES=16 EIGEN_MALLOC_ALREADY_ALIGNED=1)
if(CHOLMOD_FOUND)
  target_compile_definitions(skelarap PRIVATE SKELARAP_HAVE_CHOLMOD=1)
  if(CHOLMOD_WITH_METIS)
    target_compile_definitions(skelarap PRIVATE SKELARAP_HAVE_METIS=1)
  endif()
  target_include_directories(skelarap PRIVATE ${CHOLMOD_INCLUDE_DIRS})
  target_link_libraries(skelarap PRIVATE ${CHOLMOD_LIBRARIES})
  message(STATUS "skelarap: sparse Cholesky = CHOLMOD (${CHOLMOD_LIBRARIES})")
else()
  message(STATUS "skelarap: sparse Cholesky = Eigen SimplicialLDLT (CHOLMOD not found or disabled)")
endif()
# Skeleton extraction (mean curvature flow, CGAL): optional. Only
# src/detail/curve_skeleton.cpp includes CGAL, and only that file gets CGAL's compile
# flags (-frounding-math must stay out of the solver's files); it is not a separate
# target so that it compiles in parallel with the rest. CGAL is header-only here, but
# its exact predicates need GMP and MPFR at link time (also for programs that link the
# installed static library: plain names in the export).
if(CGAL_FOUND)
  get_target_property(cgal_options CGAL::CGAL INTERFACE_COMPILE_OPTIONS)
  get_target_property(cgal_definitions CGAL::CGAL INTERFACE_COMPILE_DEFINITIONS)
  set(curve_skeleton_definitions SKELARAP_HAVE_CGAL=1)
  if(cgal_definitions)
    list(APPEND curve_skeleton_definitions ${cgal_definitions})
  endif()
  set(curve_skeleton_options "")
  if(cgal_options)
    list(APPEND curve_skeleton_options ${cgal_options})
  endif()
  if(SKELARAP_SANITIZE)
    # CGAL's templates under the sanitizers with -O2 -g took 3 minutes of one core
    # (-O1 -g0: 80 s); this file's frames lose their line numbers, nothing else.
    list(APPEND curve_skeleton_options -O1 -g0)
  endif()
  set_source_files_properties(src/detail/curve_skeleton.cpp PROPERTIES COMPILE_DEFINITIONS "${curve_skeleton_definitions}"
                              COMPILE_OPTIONS "${curve_skeleton_options}")
  target_link_libraries(skelarap PRIVATE gmpxx mpfr gmp)
  message(STATUS "skelarap: skeleton extraction = CGAL ${CGAL_VERSION} mean curvature flow")
else()
  message(STATUS "skelarap: skeleton extraction off (CGAL not found or disabled)")
endif()
if(assimp_FOUND)
  set_source_files_properties(src/io_scene.cpp PROPERTIES COMPILE_DEFINITIONS SKELARAP_HAVE_ASSIMP=1)
  target_link_libraries(skelarap PRIVATE assimp)
  message(STATUS "skelarap: scene formats = assimp ${assimp_VERSION}")
else()
  message(STATUS "skelarap: scene formats off (assimp not found or disabled: libassimp-dev)")
endif()
set_target_properties(skelarap PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(SKELARAP_SANITIZE)
  # Programs linked against a sanitized library need the runtimes too (e.g. the
  # find_package consumer built by the install test).
  target_link_options(skelarap INTERFACE -fsanitize=address,undefined)
endif()

# --- what the front ends share (signal handling)
if(SKELARAP_BUILD_APPS)
  add_subdirectory(apps/common)
endif()

# --- viewer (`skelarap render` / `skelarap view`): optional, needs OpenGL + EGL, GLFW, Dear ImGui, stb
option(SKELARAP_BUILD_VIEWER "Build the offscreen renderer and the interactive viewer (needs GL, GLFW, ImGui, stb)" ON)
if(SKELARAP_BUILD_VIEWER AND SKELARAP_BUILD_APPS)
  set(OpenGL_GL_PREFERENCE GLVND)
  find_package(OpenGL COMPONENTS OpenGL EGL)
  find_package(glfw3 3.3 QUIET)
  find_package(Threads)
  find_package(PkgConfig QUIET)
  if(PkgConfig_FOUND)
    pkg_check_modules(SKELARAP_IMGUI QUIET IMPORTED_TARGET imgui)
  endif()
  find_path(SKELARAP_STB_INCLUDE_DIR stb/stb_image_write.h)
  if(OpenGL_OpenGL_FOUND AND OpenGL_EGL_FOUND AND glfw3_FOUND AND SKELARAP_IMGUI_FOUND AND SKELARAP_STB_INCLUDE_DIR)
    add_subdirectory(apps/viewer)
    message(STATUS "skelarap: viewer = on (render, view)")
  else()
    message(STATUS "skelarap: viewer = off (needs libopengl-dev libegl-dev libglfw3-dev libimgui-dev libstb-dev)")
  endif()
endif()

# --- front ends, tests, bench ---------------------------------------------------
if(SKELARAP_BUILD_APPS)
  find_package(CLI11 REQUIRED)
  add_subdirectory(apps/cli)
endif()
if(SKELARAP_BUILD_PYTHON)
  add_subdirectory(python)
endif()
if(SKELARAP_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SKELARAP_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(SKELARAP_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()

# --- install + package config ---------------------------------------------------
include(CMakePackageConfigHelpers)
install(TARGETS skelarap EXPORT skelarapTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/skelarap DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT skelarapTargets NAMESPACE skelarap:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/skelarap)
configure_package_config_file(cmake/skelarapConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/skelarapConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/skelarap)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/skelarapConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/skelarapConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/skelarapConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/skelarap)
