# The `dragd3d` Python module (DESIGN §2 python/, docs/python.md): the package folder
# build/python/dragd3d/ = the pure-Python files of python/dragd3d/ + the extension _dragd3d*.so,
# built from two translation units — module.cpp (meshes, edits, ARAP, metrics; pybind11 and the
# library's headers only) and torch_bindings.cpp, the one file that includes <torch/extension.h>
# (LibTorch's Python casters, so tensors cross without copies). It links the same static module
# libraries as the CLI, so its results are the CLI's bit for bit.
#   -DDRAGD3D_PYTHON=OFF   do not build it (it is also skipped, with a message, when Python's
#                          headers, pybind11 or LibTorch's libtorch_python are missing)
# Python is Debian's /usr/bin/python3 when it exists (the one python3-torch, python3-numpy and
# python3-pytest belong to), else the first python3 on PATH; -DPython3_EXECUTABLE=... picks another.
option(DRAGD3D_PYTHON "Build the dragd3d Python module" ON)
if(NOT DRAGD3D_PYTHON)
  return()
endif()
if(NOT Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3)
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
find_package(pybind11 CONFIG QUIET)
find_library(DRAGD3D_TORCH_PYTHON_LIBRARY torch_python HINTS ${TORCH_INSTALL_PREFIX}/lib)
if(NOT Python3_FOUND OR NOT pybind11_FOUND OR NOT DRAGD3D_TORCH_PYTHON_LIBRARY)
  message(STATUS "dragd3d: not building the Python module (needs python3-dev, pybind11-dev and python3-torch: "
    "scripts/setup.sh installs them)")
  set(DRAGD3D_PYTHON_BUILT OFF PARENT_SCOPE)
  return()
endif()
set(DRAGD3D_PYTHON_BUILT ON PARENT_SCOPE)
set(DRAGD3D_PYTHON_EXECUTABLE ${Python3_EXECUTABLE} PARENT_SCOPE)

set(_pkg ${PROJECT_BINARY_DIR}/python/dragd3d)
pybind11_add_module(dragd3d_python MODULE NO_EXTRAS module.cpp torch_bindings.cpp ${PROJECT_SOURCE_DIR}/app/spec_metrics.cpp)
set_target_properties(dragd3d_python PROPERTIES OUTPUT_NAME _dragd3d LIBRARY_OUTPUT_DIRECTORY ${_pkg})
target_include_directories(dragd3d_python PRIVATE ${PROJECT_SOURCE_DIR}/app ${PROJECT_BINARY_DIR}/python/generated)
target_link_libraries(dragd3d_python PRIVATE dragd3d_job dragd3d_metrics dragd3d_baseline dragd3d_deform dragd3d_render
  dragd3d_geometry dragd3d_mesh dragd3d_core nlohmann_json::nlohmann_json ${DRAGD3D_TORCH_PYTHON_LIBRARY})
target_compile_definitions(dragd3d_python PRIVATE TORCH_EXTENSION_NAME=_dragd3d)
dragd3d_warnings(dragd3d_python)

# What __version__ and the LibTorch check read (cmake/BuildInfo.cmake's commit).
string(REGEX MATCH "^[0-9]+\\.[0-9]+\\.[0-9]+" _torch_version "${Torch_VERSION}")
if(NOT _torch_version)
  set(_torch_version "${Torch_VERSION}")
endif()
file(STRINGS ${PROJECT_SOURCE_DIR}/src/dragd3d/core/threads.h _spin REGEX "kOpenmpSpinCount = \"[0-9]+\"")
string(REGEX REPLACE ".*\"([0-9]+)\".*" "\\1" _openmp_spin_count "${_spin}")
set(DRAGD3D_OPENMP_SPIN_COUNT ${_openmp_spin_count} PARENT_SCOPE)  # the tests' environment
configure_file(_build_info.py.in ${_pkg}/_build_info.py @ONLY)
# The package's pure-Python files, copied into the build tree's package (re-copied when they change).
file(GLOB _py_files CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/dragd3d/*)
foreach(_f IN LISTS _py_files)
  get_filename_component(_name ${_f} NAME)
  configure_file(${_f} ${_pkg}/${_name} COPYONLY)
endforeach()

# Install where Debian's python3 finds it: PREFIX/lib/python3.X/dist-packages, which is on its
# sys.path for both /usr/local (`cmake --install`) and /usr (the python3-dragd3d .deb). The
# extension is built for this one Python version (its file name says which).
set(_site lib/python${Python3_VERSION_MAJOR}.${Python3_VERSION_MINOR}/dist-packages)
set(DRAGD3D_PYTHON_INSTALL_DIR "${_site}" CACHE STRING "Where `cmake --install` puts the dragd3d package (relative to the prefix)")
install(TARGETS dragd3d_python LIBRARY DESTINATION ${DRAGD3D_PYTHON_INSTALL_DIR}/dragd3d COMPONENT python)
install(FILES ${_py_files} ${_pkg}/_build_info.py DESTINATION ${DRAGD3D_PYTHON_INSTALL_DIR}/dragd3d COMPONENT python)
