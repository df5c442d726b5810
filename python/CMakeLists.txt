# The Python module `skelarap` (pybind11 over the core library). Built when pybind11
# and a Python 3 interpreter that imports numpy are found: numpy is what the module's
# arrays are, at build and at run time. The interpreter is the first of `python3` on
# the PATH and /usr/bin/python3 (Debian's, where python3-numpy installs) that imports
# numpy, unless Python3_EXECUTABLE is given.
if(NOT Python3_EXECUTABLE)
  find_program(SKELARAP_PATH_PYTHON3 python3)
  foreach(candidate ${SKELARAP_PATH_PYTHON3} /usr/bin/python3)
    if(EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import numpy" RESULT_VARIABLE no_numpy OUTPUT_QUIET ERROR_QUIET)
      if(no_numpy EQUAL 0)
        set(Python3_EXECUTABLE "${candidate}")
        break()
      endif()
    endif()
  endforeach()
endif()
if(NOT Python3_EXECUTABLE)
  message(STATUS "skelarap: Python module = off (no python3 that imports numpy: apt-get install python3-numpy)")
  return()
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module)
find_package(pybind11 2.6 CONFIG QUIET)
if(NOT Python3_FOUND OR NOT pybind11_FOUND)
  message(STATUS "skelarap: Python module = off (needs python3-dev and pybind11-dev)")
  return()
endif()

# NO_EXTRAS: no link-time optimization (the core library is not built for it).
pybind11_add_module(skelarap_python NO_EXTRAS skelarap_module.cpp)
set_target_properties(skelarap_python PROPERTIES OUTPUT_NAME skelarap LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(skelarap_python PRIVATE skelarap::skelarap)
target_compile_options(skelarap_python PRIVATE -Wall -Wextra $<$<BOOL:${SKELARAP_WERROR}>:-Werror>)
# Debian's interpreter reads PREFIX/lib/python3.X/dist-packages for PREFIX = /usr/local and /usr.
set(SKELARAP_PYTHON_INSTALL_DIR lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages
    CACHE STRING "where cmake --install puts the Python module (relative to the prefix)")
install(TARGETS skelarap_python LIBRARY DESTINATION ${SKELARAP_PYTHON_INSTALL_DIR})
# For tests/python and the README: the interpreter the module was built for.
set(SKELARAP_PYTHON_EXECUTABLE "${Python3_EXECUTABLE}" PARENT_SCOPE)
set(SKELARAP_PYTHON_MODULE_DIR "${CMAKE_CURRENT_BINARY_DIR}" PARENT_SCOPE)
message(STATUS "skelarap: Python module = on (${Python3_EXECUTABLE}, import it with PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR})")
