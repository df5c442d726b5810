# skelarap_viewer: the offscreen renderer (`skelarap render`) and the interactive
# viewer (`skelarap view`). A thin front end: all deformation goes through the core.
add_library(skelarap_viewer STATIC
  gl_util.cpp
  image.cpp
  offscreen.cpp
  renderer.cpp
  render_command.cpp
  live_deformer.cpp
  script.cpp
  viewer_app.cpp)
target_include_directories(skelarap_viewer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(skelarap_viewer SYSTEM PRIVATE ${SKELARAP_STB_INCLUDE_DIR})
target_compile_definitions(skelarap_viewer PRIVATE GL_GLEXT_PROTOTYPES=1)
target_link_libraries(skelarap_viewer
  PUBLIC skelarap::skelarap
  PRIVATE OpenGL::OpenGL OpenGL::EGL glfw PkgConfig::SKELARAP_IMGUI Threads::Threads nlohmann_json::nlohmann_json)
target_compile_options(skelarap_viewer PRIVATE -Wall -Wextra $<$<BOOL:${SKELARAP_WERROR}>:-Werror>)
