# A separate project that uses an installed skelarap through find_package: the
# examples, built and run by the install test (tests/check_install.sh).
cmake_minimum_required(VERSION 3.25)
project(skelarap_consumer LANGUAGES CXX)
find_package(skelarap REQUIRED)
foreach(example bend_capsule three_methods drag)
  if(example STREQUAL bend_capsule)
    add_executable(${example} main.cpp)  # the smallest program
  else()
    add_executable(${example} ${example}.cpp)
  endif()
  target_link_libraries(${example} PRIVATE skelarap::skelarap)
endforeach()
