# dragd3d: DragD3D mesh editing (geometry core, renderer, Stable Diffusion prior) in C++/LibTorch.
cmake_minimum_required(VERSION 3.22)
project(dragd3d VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(DRAGD3D_BUILD_TESTS "Build the GoogleTest suite" ON)
option(DRAGD3D_BUILD_BENCH "Build the Google Benchmark programs" ON)
option(DRAGD3D_BUILD_FUZZERS "Build libFuzzer targets for the mesh readers (needs clang)" OFF)
option(DRAGD3D_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(DRAGD3D_CUDA "Build the CUDA rasteriser (needs a CUDA LibTorch and nvcc)" OFF)

# A folder of unpacked Debian packages (scripts/gpu-pack.sh) to find the dependencies in, for a
# machine that has a compiler, CMake and LibTorch but none of the Debian -dev packages.
set(DRAGD3D_DEPS_PREFIX "" CACHE PATH "A carried dependency prefix made by scripts/gpu-pack.sh")
if(DRAGD3D_DEPS_PREFIX)
  get_filename_component(DRAGD3D_DEPS_PREFIX "${DRAGD3D_DEPS_PREFIX}" ABSOLUTE)
  list(PREPEND CMAKE_PREFIX_PATH "${DRAGD3D_DEPS_PREFIX}/usr" "${DRAGD3D_DEPS_PREFIX}/usr/lib/x86_64-linux-gnu/cmake"
    "${DRAGD3D_DEPS_PREFIX}/usr/share/cmake")
  list(PREPEND CMAKE_LIBRARY_PATH "${DRAGD3D_DEPS_PREFIX}/usr/lib/x86_64-linux-gnu")
  list(PREPEND CMAKE_INCLUDE_PATH "${DRAGD3D_DEPS_PREFIX}/usr/include")
  # The carried shared libraries' own dependencies (CHOLMOD's AMD, METIS, BLAS) are found at run
  # time through the binaries' RPATH, old-style so that it also covers indirect dependencies.
  set(CMAKE_BUILD_RPATH "${DRAGD3D_DEPS_PREFIX}/usr/lib/x86_64-linux-gnu"
    "${DRAGD3D_DEPS_PREFIX}/usr/lib/x86_64-linux-gnu/blas" "${DRAGD3D_DEPS_PREFIX}/usr/lib/x86_64-linux-gnu/lapack")
  add_link_options(-Wl,--disable-new-dtags)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(GNUInstallDirs)
include(CompileSpeed)
include(Dependencies)
include(Warnings)
include(BuildInfo)

if(DRAGD3D_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

# Where tests, benchmarks and examples find data they read but never copy.
set(DRAGD3D_SHARED_DIR "${CMAKE_CURRENT_SOURCE_DIR}/../shared" CACHE PATH "The shared cases and golden data")
set(DRAGD3D_DATA_DIR "${CMAKE_CURRENT_SOURCE_DIR}/data" CACHE PATH "Meshes the setup extracts (CGAL demo data)")

add_subdirectory(src/dragd3d)
add_subdirectory(app)
add_subdirectory(python)
add_subdirectory(blender)
if(DRAGD3D_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(DRAGD3D_BUILD_BENCH)
  add_subdirectory(bench)
endif()
if(DRAGD3D_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()
include(Packaging)
