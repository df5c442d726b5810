# A separate project that uses an installed skelarap through find_package.
cmake_minimum_required(VERSION 3.25)
project(skelarap_consumer LANGUAGES CXX)
find_package(skelarap REQUIRED)
add_executable(bend_capsule main.cpp)
target_link_libraries(bend_capsule PRIVATE skelarap::skelarap)
