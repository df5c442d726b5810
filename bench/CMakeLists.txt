add_executable(skelarap_bench skelarap_bench.cpp)
target_link_libraries(skelarap_bench PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json CLI11::CLI11)
get_filename_component(SKELARAP_SHARED_DIR ${PROJECT_SOURCE_DIR}/../shared ABSOLUTE)
target_compile_definitions(skelarap_bench PRIVATE SKELARAP_SHARED_DIR="${SKELARAP_SHARED_DIR}" SKELARAP_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Microbenchmark of the local step's closest rotation (Horn's method vs JacobiSVD).
add_executable(rotation_bench rotation_bench.cpp)
target_link_libraries(rotation_bench PRIVATE skelarap::skelarap nlohmann_json::nlohmann_json)
target_include_directories(rotation_bench PRIVATE ${PROJECT_SOURCE_DIR}/src)
