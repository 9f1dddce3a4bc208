# One static library per module; the arrows core <- mesh <- geometry <- deform -> render, diffusion
# and deform <- job are the only link dependencies, so a wrong include is a link error.
# Each module compiles every .cpp in its folder (new files need no CMake edit).
function(dragd3d_module name)
  cmake_parse_arguments(M "" "" "DEPS;PRIVATE_DEPS" ${ARGN})
  file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.cpp)
  if(NOT _srcs)  # a module still being written: an empty library keeps the tree configurable
    set(_srcs ${CMAKE_CURRENT_BINARY_DIR}/empty_${name}.cpp)
    file(WRITE ${_srcs} "")
  endif()
  add_library(dragd3d_${name} STATIC ${_srcs})
  # Installed and exported as dragd3d::<name> (cmake/Packaging.cmake), headers under include/.
  set_target_properties(dragd3d_${name} PROPERTIES EXPORT_NAME ${name})
  target_include_directories(dragd3d_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(dragd3d_${name} PUBLIC ${M_DEPS} PRIVATE ${M_PRIVATE_DEPS})
  dragd3d_warnings(dragd3d_${name})
  dragd3d_unity(dragd3d_${name})
  dragd3d_torch_pch(dragd3d_${name})  # for its sources that include <torch/torch.h>
  set_property(GLOBAL APPEND PROPERTY DRAGD3D_LIBRARIES dragd3d_${name})
endfunction()

dragd3d_module(core DEPS spdlog::spdlog Threads::Threads)
dragd3d_module(mesh DEPS dragd3d_core Eigen3::Eigen PRIVATE_DEPS tinyobjloader::tinyobjloader nlohmann_json::nlohmann_json)
find_library(TINYGLTF_LIBRARY tinygltf)
if(TINYGLTF_INCLUDE_DIR AND TINYGLTF_LIBRARY)
  target_include_directories(dragd3d_mesh SYSTEM PRIVATE ${TINYGLTF_INCLUDE_DIR} ${STB_INCLUDE_DIR})
  target_compile_definitions(dragd3d_mesh PRIVATE DRAGD3D_HAVE_TINYGLTF=1)
  target_link_libraries(dragd3d_mesh PRIVATE ${TINYGLTF_LIBRARY})
endif()
dragd3d_module(geometry DEPS dragd3d_mesh dragd3d_torch PRIVATE_DEPS SuiteSparse::CHOLMOD)
dragd3d_module(render DEPS dragd3d_mesh dragd3d_torch PRIVATE_DEPS dragd3d_stb)
if(DRAGD3D_CUDA)  # the CUDA rasteriser, in its own target so nvcc never sees the C++ warning flags
  enable_language(CUDA)
  add_library(dragd3d_render_cuda STATIC render/rasterize_cuda.cu)
  set_target_properties(dragd3d_render_cuda PROPERTIES EXPORT_NAME render_cuda)
  target_include_directories(dragd3d_render_cuda PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
  target_link_libraries(dragd3d_render_cuda PUBLIC dragd3d_torch)
  set_target_properties(dragd3d_render_cuda PROPERTIES CUDA_STANDARD 17 POSITION_INDEPENDENT_CODE ON)
  target_link_libraries(dragd3d_render PRIVATE dragd3d_render_cuda)
  set_property(GLOBAL APPEND PROPERTY DRAGD3D_LIBRARIES dragd3d_render_cuda)
  target_compile_definitions(dragd3d_render PRIVATE DRAGD3D_HAVE_CUDA=1)
endif()
dragd3d_module(diffusion DEPS dragd3d_core dragd3d_torch PRIVATE_DEPS nlohmann_json::nlohmann_json)
if(TARGET dragd3d_dnnl)  # the Winograd convolutions (cmake/dragd3dDependencies.cmake)
  target_link_libraries(dragd3d_diffusion PRIVATE dragd3d_dnnl)
endif()
dragd3d_module(deform DEPS dragd3d_geometry dragd3d_render dragd3d_diffusion nlohmann_json::nlohmann_json)
add_subdirectory(baseline)
add_subdirectory(metrics)
# One edit as a job (spec + overrides, the loop and its hooks, the outputs and report.html), for
# `dragd3d edit`, `arap`, `serve` and `batch`.
dragd3d_module(job DEPS dragd3d_deform dragd3d_render dragd3d_mesh dragd3d_core dragd3d_baseline nlohmann_json::nlohmann_json)
# The editor's HTTP server (`dragd3d serve`) and the web page built into it. Not installed: a
# front end of the binary, with cpp-httplib linked privately.
include(WebAssets)
dragd3d_web_assets(_web_assets_cpp)
file(GLOB _serve_srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/serve/*.cpp)
add_library(dragd3d_serve STATIC ${_serve_srcs} ${_web_assets_cpp})
target_include_directories(dragd3d_serve PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(dragd3d_serve PUBLIC dragd3d_job PRIVATE dragd3d_metrics dragd3d_httplib nlohmann_json::nlohmann_json)
dragd3d_warnings(dragd3d_serve)
dragd3d_unity(dragd3d_serve)
