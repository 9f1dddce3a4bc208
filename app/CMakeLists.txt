# The `dragd3d` executable: main.cpp plus one cmd_*.cpp per subcommand. Each cmd file registers
# itself (see command.h), so adding a subcommand needs no edit here or in main.cpp.
file(GLOB _cmds CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cmd_*.cpp)
add_executable(dragd3d main.cpp command.cpp spec_metrics.cpp version.cpp
  batch_manifest.cpp batch_run.cpp batch_slurm.cpp batch_summary.cpp ${_cmds})
target_include_directories(dragd3d PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(dragd3d PRIVATE dragd3d_serve dragd3d_job dragd3d_deform dragd3d_render dragd3d_diffusion dragd3d_geometry
  dragd3d_mesh dragd3d_core dragd3d_baseline dragd3d_metrics CLI11::CLI11 nlohmann_json::nlohmann_json)
# The generated build-info header (the git commit) is seen by version.cpp alone, so a new commit
# recompiles that one file and ccache keeps every other object.
set_source_files_properties(version.cpp PROPERTIES INCLUDE_DIRECTORIES ${PROJECT_BINARY_DIR}/generated)
if(DRAGD3D_CUDA)
  set_source_files_properties(version.cpp PROPERTIES COMPILE_DEFINITIONS DRAGD3D_HAVE_CUDA=1)
endif()
target_compile_definitions(dragd3d PRIVATE DRAGD3D_VERSION="${PROJECT_VERSION}")
dragd3d_warnings(dragd3d)
dragd3d_unity(dragd3d)
install(TARGETS dragd3d RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT runtime)
