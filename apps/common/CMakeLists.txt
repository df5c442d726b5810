# What the front ends (apps/cli, apps/viewer) share: the handling of SIGINT and SIGTERM.
add_library(skelarap_app_common STATIC interrupts.cpp)
target_include_directories(skelarap_app_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(skelarap_app_common PUBLIC skelarap::skelarap)
target_compile_options(skelarap_app_common PRIVATE -Wall -Wextra $<$<BOOL:${SKELARAP_WERROR}>:-Werror>)
