# Every third-party dependency of the build, found once, as imported targets with SYSTEM include
# directories. The libraries' own link dependencies are in dragd3dDependencies.cmake (installed for
# find_package(dragd3d)); what only the executables and the build need is found here.
include(dragd3dDependencies)

find_package(CLI11 CONFIG QUIET)
if(NOT TARGET CLI11::CLI11)
  find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
  add_library(CLI11::CLI11 INTERFACE IMPORTED)
  set_target_properties(CLI11::CLI11 PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${CLI11_INCLUDE_DIR}")
endif()

# LibTorch with the flags every translation unit that includes it needs. Exported (as
# dragd3d::libtorch) because the module libraries link it publicly. Eigen's own OpenMP GEMM stays
# off: LibTorch owns the threads.
add_library(dragd3d_torch INTERFACE)
set_target_properties(dragd3d_torch PROPERTIES EXPORT_NAME libtorch)
target_link_libraries(dragd3d_torch INTERFACE torch OpenMP::OpenMP_CXX)
if(TORCH_CXX_FLAGS)
  separate_arguments(_torch_flags UNIX_COMMAND "${TORCH_CXX_FLAGS}")
  target_compile_options(dragd3d_torch INTERFACE ${_torch_flags})
endif()
target_compile_definitions(dragd3d_torch INTERFACE EIGEN_DONT_PARALLELIZE)

# stb (header-only; the implementation is compiled once in render/image_io.cpp). Exported because
# the static render library names it as a (link-only) dependency.
find_path(STB_INCLUDE_DIR stb_image.h PATH_SUFFIXES stb REQUIRED)
add_library(dragd3d_stb INTERFACE)
set_target_properties(dragd3d_stb PROPERTIES EXPORT_NAME stb)
target_include_directories(dragd3d_stb SYSTEM INTERFACE "$<BUILD_INTERFACE:${STB_INCLUDE_DIR}>")

# cpp-httplib for `dragd3d serve`. Debian's is a compiled library (libcpp-httplib.so) built with
# OpenSSL, zlib and brotli: its pkg-config file carries the matching CPPHTTPLIB_*_SUPPORT
# defines, without which the header's classes differ from the library's and requests crash.
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPPHTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(dragd3d_httplib INTERFACE)
target_link_libraries(dragd3d_httplib INTERFACE PkgConfig::CPPHTTPLIB)

# tinygltf (header-only in Debian) for glTF 2.0.
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h)
