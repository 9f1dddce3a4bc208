# The Python module's tests (pytest, Debian's python3-pytest), one CTest test per file, label
# python. They import the build tree's package (build/python/dragd3d) and compare with the CLI
# at the same fixed thread count as the other tests (DRAGD3D_TEST_THREADS).
if(NOT DRAGD3D_PYTHON_BUILT)
  return()
endif()
execute_process(COMMAND ${DRAGD3D_PYTHON_EXECUTABLE} -c "import pytest" RESULT_VARIABLE _no_pytest OUTPUT_QUIET ERROR_QUIET)
if(_no_pytest)
  message(STATUS "dragd3d: no Python tests (needs python3-pytest: scripts/setup.sh installs it)")
  return()
endif()
file(GLOB _py_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.py)
foreach(_t IN LISTS _py_tests)
  get_filename_component(_name ${_t} NAME_WE)
  string(REGEX REPLACE "^test_" "" _name ${_name})
  add_test(NAME python.${_name}
    COMMAND ${DRAGD3D_PYTHON_EXECUTABLE} -m pytest -q -p no:cacheprovider ${_t}
    WORKING_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
  # GOMP_SPINCOUNT: the CLI's wait policy at the tests' fixed count (pytest imports numpy first).
  set_tests_properties(python.${_name} PROPERTIES LABELS python TIMEOUT 900 ENVIRONMENT
    "PYTHONPATH=${PROJECT_BINARY_DIR}/python;DRAGD3D_THREADS=${DRAGD3D_TEST_THREADS};GOMP_SPINCOUNT=${DRAGD3D_OPENMP_SPIN_COUNT};DRAGD3D_BINARY=$<TARGET_FILE:dragd3d>;DRAGD3D_DATA_DIR=${DRAGD3D_DATA_DIR};DRAGD3D_SOURCE_DIR=${PROJECT_SOURCE_DIR};DRAGD3D_BUILD_DIR=${PROJECT_BINARY_DIR};DRAGD3D_SHARED_DIR=${DRAGD3D_SHARED_DIR}")
endforeach()
# pip builds the module once more, in build-pip/ (through ccache: mostly cache hits of this build).
set_tests_properties(python.install PROPERTIES TIMEOUT 2400)
