# `cmake --install` and `cpack -G DEB`.
#   PREFIX/bin/dragd3d                               the CLI               (component runtime)
#   PREFIX/share/dragd3d/{schema,examples}           the spec schema, the example specs
#   PREFIX/share/dragd3d/data/cgal/meshes/           the CGAL demo meshes the examples read
#   PREFIX/share/dragd3d/blender/dragd3d_blender.zip the Blender add-on (blender/CMakeLists.txt)
#   PREFIX/share/doc/dragd3d/                        README, BENCHMARKS, docs/
#   PREFIX/include/dragd3d/<module>/*.h              the library's headers (component dev)
#   PREFIX/lib/libdragd3d_<module>.a                 one static library per module
#   PREFIX/lib/python3.X/dist-packages/dragd3d/      the Python module           (component python)
#   PREFIX/lib/cmake/dragd3d/                        find_package(dragd3d CONFIG): dragd3d::core,
#                                                    ::mesh, ::geometry, ::render, ::diffusion,
#                                                    ::deform, ::job, ::baseline, ::metrics
# The .deb packages are `dragd3d` (runtime: Depends computed by dpkg-shlibdeps from what the
# binary links), `python3-dragd3d` (the module) and `dragd3d-dev` (headers, libraries, the CMake package; Depends: the -dev
# packages whose CMake modules dragd3dConfig.cmake finds, which no tool can read off a header).
include(CMakePackageConfigHelpers)

set(DRAGD3D_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/dragd3d)
get_property(_libs GLOBAL PROPERTY DRAGD3D_LIBRARIES)
install(TARGETS ${_libs} dragd3d_torch dragd3d_stb EXPORT dragd3dTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/src/dragd3d DESTINATION ${CMAKE_INSTALL_INCLUDEDIR} COMPONENT dev
  FILES_MATCHING PATTERN "*.h")
install(EXPORT dragd3dTargets NAMESPACE dragd3d:: DESTINATION ${DRAGD3D_CMAKE_DIR} COMPONENT dev)
configure_package_config_file(${CMAKE_CURRENT_LIST_DIR}/dragd3dConfig.cmake.in
  ${PROJECT_BINARY_DIR}/dragd3dConfig.cmake INSTALL_DESTINATION ${DRAGD3D_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/dragd3dConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/dragd3dConfig.cmake ${PROJECT_BINARY_DIR}/dragd3dConfigVersion.cmake
  ${CMAKE_CURRENT_LIST_DIR}/dragd3dDependencies.cmake DESTINATION ${DRAGD3D_CMAKE_DIR} COMPONENT dev)

install(DIRECTORY ${PROJECT_SOURCE_DIR}/schema ${PROJECT_SOURCE_DIR}/examples
  DESTINATION ${CMAKE_INSTALL_DATADIR}/dragd3d COMPONENT runtime)
# The meshes the examples read ("../data/cgal/meshes/NAME.off" from examples/), from the CGAL demo
# data scripts/setup.sh extracts, so the installed examples run where they are installed.
foreach(_mesh elephant armadillo femur)
  install(FILES ${DRAGD3D_DATA_DIR}/cgal/meshes/${_mesh}.off DESTINATION ${CMAKE_INSTALL_DATADIR}/dragd3d/data/cgal/meshes
    COMPONENT runtime OPTIONAL)
endforeach()
install(FILES ${PROJECT_SOURCE_DIR}/README.md ${PROJECT_SOURCE_DIR}/BENCHMARKS.md
  DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)
install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/ DESTINATION ${CMAKE_INSTALL_DOCDIR} COMPONENT runtime)

set(CPACK_PACKAGE_NAME dragd3d)
set(CPACK_PACKAGE_VENDOR "dragd3d")
set(CPACK_PACKAGE_CONTACT "dragd3d developers <dragd3d@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY
  "DragD3D mesh editing: drag vertices, keep parts rigid, guided by a Stable Diffusion prior")
set(CPACK_PACKAGE_DIRECTORY ${PROJECT_BINARY_DIR}/packages)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_GENERATOR DEB)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL runtime dev)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)  # dragd3d_<version>_amd64.deb
set(CPACK_DEBIAN_PACKAGE_SECTION graphics)
set(CPACK_DEBIAN_RUNTIME_PACKAGE_NAME dragd3d)
set(CPACK_DEBIAN_RUNTIME_PACKAGE_SHLIBDEPS ON)
# The example specs read the CGAL demo meshes from ../data/cgal/meshes (README "Install").
set(CPACK_DEBIAN_RUNTIME_PACKAGE_SUGGESTS libcgal-demo)
set(CPACK_DEBIAN_DEV_PACKAGE_NAME dragd3d-dev)
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS
  "libtorch-dev, libdnnl-dev, libeigen3-dev, libsuitesparse-dev, libcgal-dev, libtinyobjloader-dev, nlohmann-json3-dev, libspdlog-dev, libstb-dev")
set(CPACK_DEBIAN_DEV_PACKAGE_SECTION libdevel)
# python3-dragd3d: the Python module (python/CMakeLists.txt), when it is built. Depends: what the
# extension links (dpkg-shlibdeps), the CLI's package of the same version and python3-torch,
# whose torch must be the LibTorch the extension links.
if(DRAGD3D_PYTHON_BUILT)
  list(APPEND CPACK_COMPONENTS_ALL python)
  set(CPACK_DEBIAN_PYTHON_PACKAGE_NAME python3-dragd3d)
  set(CPACK_DEBIAN_PYTHON_PACKAGE_SHLIBDEPS ON)
  set(CPACK_DEBIAN_PYTHON_PACKAGE_DEPENDS "dragd3d (= ${PROJECT_VERSION}), python3-torch, python3-numpy")
  set(CPACK_DEBIAN_PYTHON_PACKAGE_SECTION python)
endif()
include(CPack)
