# The link dependencies of the dragd3d libraries, found as imported targets with SYSTEM include
# directories. Included by the build (Dependencies.cmake) and, installed beside the exported
# targets, by dragd3dConfig.cmake, so a consumer's find_package(dragd3d) finds exactly what the
# libraries were built against. Every one is a Debian 12 package (scripts/setup.sh installs them).
# Guarded so a second include (a consumer that already found Torch, say) changes nothing.

find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(spdlog REQUIRED)

# LibTorch: Debian's libtorch-dev (CPU) or a CUDA LibTorch 2.x given by CMAKE_PREFIX_PATH. Its
# include directories are made SYSTEM so its headers do not flood anyone's warnings.
if(NOT TARGET torch)
  find_package(Torch REQUIRED)
endif()
get_target_property(_dragd3d_torch_inc torch INTERFACE_INCLUDE_DIRECTORIES)
if(_dragd3d_torch_inc)
  set_target_properties(torch PROPERTIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${_dragd3d_torch_inc}")
endif()
# at::parallel_for is a header template: with LibTorch's OpenMP backend its `#pragma omp parallel`
# is compiled in the caller's translation units, which therefore need -fopenmp.
find_package(OpenMP REQUIRED COMPONENTS CXX)

# SuiteSparse has no CMake config on Debian 12: wrap cholmod.h / libcholmod ourselves.
if(NOT TARGET SuiteSparse::CHOLMOD)
  find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
  find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
  find_library(SUITESPARSECONFIG_LIBRARY suitesparseconfig REQUIRED)
  add_library(SuiteSparse::CHOLMOD UNKNOWN IMPORTED)
  set_target_properties(SuiteSparse::CHOLMOD PROPERTIES
    IMPORTED_LOCATION "${CHOLMOD_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
    INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${CHOLMOD_INCLUDE_DIR}"
    INTERFACE_LINK_LIBRARIES "${SUITESPARSECONFIG_LIBRARY}")
endif()

# tinyobjloader (Debian ships a CMake config; fall back to the header + library).
if(NOT TARGET tinyobjloader::tinyobjloader)
  find_package(tinyobjloader CONFIG QUIET)
endif()
if(NOT TARGET tinyobjloader::tinyobjloader)
  find_path(TINYOBJLOADER_INCLUDE_DIR tiny_obj_loader.h REQUIRED)
  find_library(TINYOBJLOADER_LIBRARY tinyobjloader REQUIRED)
  add_library(tinyobjloader::tinyobjloader UNKNOWN IMPORTED)
  set_target_properties(tinyobjloader::tinyobjloader PROPERTIES
    IMPORTED_LOCATION "${TINYOBJLOADER_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${TINYOBJLOADER_INCLUDE_DIR}")
endif()

# CGAL for the ARAP baseline and the self-intersection metric (header-only on Debian 12, with GMP/MPFR).
find_package(CGAL REQUIRED)

# oneDNN (libdnnl-dev), the library Debian's LibTorch runs its CPU convolutions with, called directly
# for the Winograd 3×3 convolutions of CPU inference (diffusion/conv2d.cpp). Only beside Debian's
# own LibTorch, which links this very libdnnl.so.2: a LibTorch that bundles its own oneDNN (the
# CUDA builds) keeps its convolutions, and so does a build without the headers.
if(NOT TARGET dragd3d_dnnl AND Torch_DIR MATCHES "^/usr/(lib|share)/")
  find_path(DNNL_INCLUDE_DIR oneapi/dnnl/dnnl.hpp)
  find_library(DNNL_LIBRARY dnnl)
  if(DNNL_INCLUDE_DIR AND DNNL_LIBRARY)
    add_library(dragd3d_dnnl UNKNOWN IMPORTED)
    set_target_properties(dragd3d_dnnl PROPERTIES
      IMPORTED_LOCATION "${DNNL_LIBRARY}"
      INTERFACE_INCLUDE_DIRECTORIES "${DNNL_INCLUDE_DIR}"
      INTERFACE_SYSTEM_INCLUDE_DIRECTORIES "${DNNL_INCLUDE_DIR}"
      INTERFACE_COMPILE_DEFINITIONS DRAGD3D_HAVE_DNNL=1)
  endif()
endif()
