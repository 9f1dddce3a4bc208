# The `dragd3d` executable: main.cpp plus one cmd_*.cpp per subcommand. Each cmd file registers
# itself (see command.h), so adding a subcommand needs no edit here or in main.cpp.
file(GLOB _cmds CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/server/*.cpp)
# report.cpp is a library of its own so tests/e2e can check the page it builds directly.
add_library(dragd3d_app_report STATIC report.cpp)
target_include_directories(dragd3d_app_report PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dragd3d_app_report PUBLIC dragd3d_core nlohmann_json::nlohmann_json)
dragd3d_warnings(dragd3d_app_report)
add_executable(dragd3d main.cpp command.cpp edit_outputs.cpp ${_cmds})
target_include_directories(dragd3d PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dragd3d PRIVATE dragd3d_app_report dragd3d_deform dragd3d_render dragd3d_diffusion dragd3d_geometry
  dragd3d_mesh dragd3d_core dragd3d_baseline CLI11::CLI11 nlohmann_json::nlohmann_json dragd3d_httplib)
target_compile_definitions(dragd3d PRIVATE DRAGD3D_VERSION="${PROJECT_VERSION}"
  DRAGD3D_WEB_DIR="${PROJECT_SOURCE_DIR}/web")
dragd3d_warnings(dragd3d)
