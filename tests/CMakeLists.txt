find_package(GTest REQUIRED)
include(GoogleTest)
file(GLOB SKELARAP_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
add_executable(skelarap_tests ${SKELARAP_TEST_SOURCES})
target_link_libraries(skelarap_tests PRIVATE skelarap::skelarap GTest::gmock GTest::gtest GTest::gtest_main nlohmann_json::nlohmann_json TBB::tbb)
target_include_directories(skelarap_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/src ${PROJECT_SOURCE_DIR}/bench)
# Real meshes live in ../shared beside the checkout (never copied into the repository).
get_filename_component(SKELARAP_SHARED_DIR ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
target_compile_definitions(skelarap_tests PRIVATE
  SKELARAP_SHARED_DIR="${SKELARAP_SHARED_DIR}"
  SKELARAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  SKELARAP_CLI_PATH="$<$<TARGET_EXISTS:skelarap_cli>:$<TARGET_FILE:skelarap_cli>>")
# The scene-format tests build their scenes with assimp itself.
if(assimp_FOUND)
  target_link_libraries(skelarap_tests PRIVATE assimp)
  set_source_files_properties(io_scene_test.cpp viewer_test.cpp PROPERTIES COMPILE_DEFINITIONS SKELARAP_HAVE_ASSIMP=1)
endif()
# Sanitized build: the tests' own code under AddressSanitizer only. UndefinedBehaviorSanitizer
# stays on the library, the CLI and the Python module it tests; on the tests' code (GoogleTest's
# and Eigen's templates for the most part) it doubled their compile time, half of the sanitized
# build: robustness_test.cpp 87 s of one core with it, 45 s without.
if(SKELARAP_SANITIZE)
  target_compile_options(skelarap_tests PRIVATE -fno-sanitize=undefined)
endif()
gtest_discover_tests(skelarap_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)

# The installed package works for another project (find_package + link + run), also one
# compiled for AVX2. Not in the sanitized build: a consumer compiled without the
# sanitizers cannot link a sanitized library, and the release build checks this.
if(NOT SKELARAP_SANITIZE)
  add_test(NAME install_and_find_package
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_install.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} "${SKELARAP_PYTHON_EXECUTABLE}")
  set_tests_properties(install_and_find_package PROPERTIES TIMEOUT 600)
endif()

# The Python module's tests (python/), with the module on PYTHONPATH and the CLI for
# the comparison of reports.
if(TARGET skelarap_python)
  add_test(NAME python_module COMMAND ${SKELARAP_PYTHON_EXECUTABLE} -m unittest -v test_skelarap
           WORKING_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/python)
  set(python_test_environment
    "PYTHONPATH=${SKELARAP_PYTHON_MODULE_DIR}" "SKELARAP_SOURCE_DIR=${PROJECT_SOURCE_DIR}" "SKELARAP_SHARED_DIR=${SKELARAP_SHARED_DIR}"
    "SKELARAP_CLI=$<$<TARGET_EXISTS:skelarap_cli>:$<TARGET_FILE:skelarap_cli>>" "PYTHONDONTWRITEBYTECODE=1")
  if(SKELARAP_SANITIZE)
    # The interpreter is not sanitized: the runtimes are preloaded for the module. No
    # leak check (CPython keeps its objects at exit by design).
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libasan.so OUTPUT_VARIABLE asan_runtime OUTPUT_STRIP_TRAILING_WHITESPACE)
    execute_process(COMMAND ${CMAKE_CXX_COMPILER} -print-file-name=libubsan.so OUTPUT_VARIABLE ubsan_runtime OUTPUT_STRIP_TRAILING_WHITESPACE)
    list(APPEND python_test_environment "LD_PRELOAD=${asan_runtime} ${ubsan_runtime}"
         "ASAN_OPTIONS=detect_leaks=0:abort_on_error=1:strict_string_checks=1" "UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1")
  endif()
  set_tests_properties(python_module PROPERTIES TIMEOUT 600 ENVIRONMENT "${python_test_environment}")
endif()

# The documentation's relative links and anchors (README.md, docs/*.md). The script uses
# only Python's standard library, so it runs with the Python module's interpreter when
# there is one and with any python3 otherwise: it needs no module built.
set(SKELARAP_DOC_LINKS_PYTHON "${SKELARAP_PYTHON_EXECUTABLE}")
if(NOT SKELARAP_DOC_LINKS_PYTHON)
  find_program(SKELARAP_PATH_PYTHON3 python3)
  set(SKELARAP_DOC_LINKS_PYTHON "${SKELARAP_PATH_PYTHON3}")
endif()
if(SKELARAP_DOC_LINKS_PYTHON)
  add_test(NAME doc_links COMMAND ${SKELARAP_DOC_LINKS_PYTHON} ${CMAKE_SOURCE_DIR}/scripts/check_doc_links.py ${CMAKE_SOURCE_DIR})
else()
  message(STATUS "skelarap: test doc_links = off (no python3)")
endif()
