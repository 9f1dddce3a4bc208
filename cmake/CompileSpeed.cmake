# Compile less, and never twice: ccache as the compiler launcher where it is installed, one
# precompiled <torch/torch.h> shared by every LibTorch-heavy target, and each module's sources
# compiled in batches (BENCHMARKS.md "Build times").
#   -DDRAGD3D_CCACHE=OFF   compile without ccache
#   -DDRAGD3D_PCH=OFF      no precompiled headers (each translation unit parses LibTorch itself)
#   -DDRAGD3D_UNITY=OFF    one translation unit per source (an edit then recompiles one file, not
#                          its batch: for working on one module)

option(DRAGD3D_CCACHE "Compile through ccache when it is installed" ON)
option(DRAGD3D_PCH "Precompile <torch/torch.h> once for the LibTorch-heavy targets" ON)
option(DRAGD3D_UNITY "Compile each library's and program's sources in batches (unity build)" ON)
set(DRAGD3D_UNITY_BATCH 8 CACHE STRING "Sources per batch of the unity build")

# A unity build: CMake compiles `target`'s sources DRAGD3D_UNITY_BATCH at a time as one
# translation unit that includes them. Nearly every source includes LibTorch's headers, whose
# parsing (or loading the precompiled one: several seconds for 600 MB) and whose inline templates'
# code generation cost more than most files' own code; a batch pays them once. Sources' file-local
# names (anonymous namespaces) must therefore be distinct within a module.
function(dragd3d_unity target)
  if(DRAGD3D_UNITY)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${DRAGD3D_UNITY_BATCH})
    # GCC warns when a class with linkage (a pimpl's Impl) holds a type of an anonymous namespace
    # that is not the main file's: in a batch, no source is the main file.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      target_compile_options(${target} PRIVATE -Wno-subobject-linkage)
    endif()
  endif()
endfunction()

# Must run before the first target is created: targets copy the launcher when they are made.
if(DRAGD3D_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(DRAGD3D_CCACHE_PROGRAM ccache)
  if(DRAGD3D_CCACHE_PROGRAM)
    # pch_defines,time_macros: ccache's conditions for caching compilations that use a PCH.
    # base_dir: hits across clones in different folders (CI clones afresh each run).
    set(_launcher ${CMAKE_COMMAND} -E env
      "CCACHE_SLOPPINESS=pch_defines,time_macros,include_file_mtime,include_file_ctime"
      "CCACHE_BASEDIR=${PROJECT_SOURCE_DIR}" ${DRAGD3D_CCACHE_PROGRAM})
    foreach(_lang C CXX CUDA)
      set(CMAKE_${_lang}_COMPILER_LAUNCHER ${_launcher})
    endforeach()
    message(STATUS "dragd3d: compiling through ${DRAGD3D_CCACHE_PROGRAM}")
  endif()
endif()

# GCC uses a precompiled header only where it was built with the same code-model flags (and the
# same -Wpedantic; every user of this function has dragd3d_warnings), and a
# library's -fPIC and an executable's -fPIE differ (__PIE__), so there are two hosts: one static
# library for the module libraries and one executable for the programs (the CLI, tests, benches).
# Every other target reuses its kind's header instead of parsing LibTorch again.
function(dragd3d_torch_pch target)
  if(NOT DRAGD3D_PCH)
    return()
  endif()
  # Loading the 600 MB header costs a few seconds, more than a file that includes only
  # <ATen/core/Tensor.h> spends parsing it: only the sources that include <torch/torch.h> use it.
  # In a unity build a batch holds several sources: it gets the header when any of the target's does.
  get_target_property(_srcs ${target} SOURCES)
  get_target_property(_dir ${target} SOURCE_DIR)
  get_target_property(_unity ${target} UNITY_BUILD)
  set(_users 0)
  foreach(_s IN LISTS _srcs)
    get_filename_component(_abs "${_s}" ABSOLUTE BASE_DIR "${_dir}")
    set(_hit "")
    if(EXISTS "${_abs}")
      file(STRINGS "${_abs}" _hit REGEX "^#include <torch/torch\\.h>")
    endif()
    if(_hit)
      math(EXPR _users "${_users} + 1")
    elseif(NOT _unity)
      set_source_files_properties("${_s}" TARGET_DIRECTORY ${target} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    endif()
  endforeach()
  if(_users EQUAL 0)
    return()
  endif()
  get_target_property(_type ${target} TYPE)
  if(_type STREQUAL "EXECUTABLE")
    set(_host dragd3d_pch_exe)
  else()
    set(_host dragd3d_pch_lib)
  endif()
  if(NOT TARGET ${_host})
    set(_src ${PROJECT_BINARY_DIR}/${_host}.cpp)
    if(_type STREQUAL "EXECUTABLE")
      file(WRITE ${_src} "int main() { return 0; }\n")
      add_executable(${_host} EXCLUDE_FROM_ALL ${_src})
    else()
      file(WRITE ${_src} "")
      add_library(${_host} STATIC EXCLUDE_FROM_ALL ${_src})
    endif()
    target_link_libraries(${_host} PRIVATE dragd3d_torch)
    # The warning flags too: -Wpedantic changes the predefined macros (__cpp_runtime_arrays), and a
    # header built without it is refused by every target that has it.
    dragd3d_warnings(${_host})
    target_precompile_headers(${_host} PRIVATE <torch/torch.h>)
  endif()
  target_precompile_headers(${target} REUSE_FROM ${_host})
endfunction()
