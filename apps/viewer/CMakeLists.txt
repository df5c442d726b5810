# skelarap_viewer: the offscreen renderer (`skelarap render`) and the interactive
# viewer (`skelarap view`). A thin front end: all deformation goes through the core.
add_library(skelarap_viewer STATIC
  gl_util.cpp
  image.cpp
  offscreen.cpp
  output_paths.cpp
  renderer.cpp
  render_command.cpp
  live_deformer.cpp
  script.cpp
  viewer_app.cpp)
target_include_directories(skelarap_viewer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_include_directories(skelarap_viewer SYSTEM PRIVATE ${SKELARAP_STB_INCLUDE_DIR})
target_compile_definitions(skelarap_viewer PRIVATE GL_GLEXT_PROTOTYPES=1)
target_link_libraries(skelarap_viewer
  PUBLIC skelarap::skelarap skelarap_app_common
  PRIVATE PkgConfig::SKELARAP_IMGUI glfw OpenGL::OpenGL OpenGL::EGL Threads::Threads
          nlohmann_json::nlohmann_json)
target_compile_options(skelarap_viewer PRIVATE -Wall -Wextra $<$<BOOL:${SKELARAP_WERROR}>:-Werror>)

# Dear ImGui's GLFW + OpenGL 3 backends: Debian's libimgui.a has them compiled in;
# other packagings ship only their sources (sometimes gzipped), so compile those then.
include(CheckCXXSourceCompiles)
# (imgui before glfw: with --as-needed, the archive must come first.)
set(CMAKE_REQUIRED_LIBRARIES ${SKELARAP_IMGUI_LINK_LIBRARIES} glfw OpenGL::OpenGL)
check_cxx_source_compiles("
  struct GLFWwindow;
  bool ImGui_ImplGlfw_InitForOpenGL(GLFWwindow*, bool);
  bool ImGui_ImplOpenGL3_Init(const char*);
  int main() { return ImGui_ImplGlfw_InitForOpenGL(nullptr, true) && ImGui_ImplOpenGL3_Init(nullptr); }"
  SKELARAP_IMGUI_HAS_BACKENDS)
unset(CMAKE_REQUIRED_LIBRARIES)
if(NOT SKELARAP_IMGUI_HAS_BACKENDS)
  set(backend_dir /usr/share/doc/libimgui-dev/examples/backends)
  foreach(name imgui_impl_glfw.cpp imgui_impl_opengl3.cpp)
    set(out ${CMAKE_CURRENT_BINARY_DIR}/imgui_backends/${name})
    if(EXISTS ${backend_dir}/${name})
      configure_file(${backend_dir}/${name} ${out} COPYONLY)
    elseif(EXISTS ${backend_dir}/${name}.gz)
      file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/imgui_backends)
      execute_process(COMMAND gzip -dc ${backend_dir}/${name}.gz OUTPUT_FILE ${out} RESULT_VARIABLE gz_failed)
      if(gz_failed)
        message(FATAL_ERROR "cannot unpack ${backend_dir}/${name}.gz")
      endif()
    else()
      message(FATAL_ERROR "skelarap viewer: libimgui has no GLFW/OpenGL3 backends and ${backend_dir} has no sources; "
                          "configure with -DSKELARAP_BUILD_VIEWER=OFF")
    endif()
    target_sources(skelarap_viewer PRIVATE ${out})
  endforeach()
  # The backend sources include "imgui.h" and their own headers.
  target_include_directories(skelarap_viewer SYSTEM PRIVATE ${SKELARAP_IMGUI_INCLUDE_DIRS} ${SKELARAP_IMGUI_INCLUDE_DIRS}/backends)
  message(STATUS "skelarap viewer: compiling the ImGui GLFW/OpenGL3 backends from ${backend_dir}")
endif()
