# Every third-party dependency, found once, as imported targets with SYSTEM include directories.
# All of them come from Debian 12 packages (scripts/setup.sh installs them).

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 CONFIG QUIET)
if(NOT TARGET CLI11::CLI11)
  find_path(CLI11_INCLUDE_DIR CLI/CLI.hpp REQUIRED)
  add_library(CLI11::CLI11 INTERFACE IMPORTED)
  set_target_properties(CLI11::CLI11 PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${CLI11_INCLUDE_DIR}")
endif()

# LibTorch: Debian's libtorch-dev (CPU) or a CUDA LibTorch 2.x given by CMAKE_PREFIX_PATH.
# Linked through the `torch` target only; its include directories are made SYSTEM so its
# headers do not flood our warnings.
find_package(Torch REQUIRED)
if(TARGET torch)
  get_target_property(_torch_inc torch INTERFACE_INCLUDE_DIRECTORIES)
  if(_torch_inc)
    set_target_properties(torch PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_torch_inc}")
  endif()
endif()
add_library(dragd3d_torch INTERFACE)
target_link_libraries(dragd3d_torch INTERFACE torch)
if(TORCH_CXX_FLAGS)
  separate_arguments(_torch_flags UNIX_COMMAND "${TORCH_CXX_FLAGS}")
  target_compile_options(dragd3d_torch INTERFACE ${_torch_flags})
endif()
# at::parallel_for is a header template: with LibTorch's OpenMP backend (Debian's and the official
# builds: AT_PARALLEL_OPENMP in ATen/Config.h) its `#pragma omp parallel` is compiled in OUR
# translation units, and without -fopenmp every one of our parallel loops silently runs on one
# thread. Eigen's own OpenMP GEMM stays off: LibTorch owns the threads.
find_package(OpenMP REQUIRED COMPONENTS CXX)
target_link_libraries(dragd3d_torch INTERFACE OpenMP::OpenMP_CXX)
target_compile_definitions(dragd3d_torch INTERFACE EIGEN_DONT_PARALLELIZE)

# SuiteSparse has no CMake config on Debian 12: wrap cholmod.h / libcholmod ourselves.
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
find_library(SUITESPARSECONFIG_LIBRARY suitesparseconfig REQUIRED)
add_library(SuiteSparse::CHOLMOD UNKNOWN IMPORTED)
set_target_properties(SuiteSparse::CHOLMOD PROPERTIES
  IMPORTED_LOCATION "${CHOLMOD_LIBRARY}"
  INTERFACE_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
  INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
  INTERFACE_LINK_LIBRARIES "${SUITESPARSECONFIG_LIBRARY}")

# tinyobjloader (Debian ships a CMake config; fall back to the header + library).
find_package(tinyobjloader CONFIG QUIET)
if(NOT TARGET tinyobjloader::tinyobjloader)
  find_path(TINYOBJLOADER_INCLUDE_DIR tiny_obj_loader.h REQUIRED)
  find_library(TINYOBJLOADER_LIBRARY tinyobjloader REQUIRED)
  add_library(tinyobjloader::tinyobjloader UNKNOWN IMPORTED)
  set_target_properties(tinyobjloader::tinyobjloader PROPERTIES
    IMPORTED_LOCATION "${TINYOBJLOADER_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${TINYOBJLOADER_INCLUDE_DIR}")
endif()

# stb (header-only; the implementation is compiled once in render/image_io.cpp).
find_path(STB_INCLUDE_DIR stb_image.h PATH_SUFFIXES stb REQUIRED)
add_library(dragd3d_stb INTERFACE)
target_include_directories(dragd3d_stb SYSTEM INTERFACE "${STB_INCLUDE_DIR}")

# cpp-httplib (header-only) for `dragd3d serve`.
find_path(HTTPLIB_INCLUDE_DIR httplib.h REQUIRED)
add_library(dragd3d_httplib INTERFACE)
target_include_directories(dragd3d_httplib SYSTEM INTERFACE "${HTTPLIB_INCLUDE_DIR}")

# tinygltf (header-only in Debian) for glTF 2.0.
find_path(TINYGLTF_INCLUDE_DIR tiny_gltf.h)

# CGAL is found only by the baseline target, so its -frounding-math stays there.
