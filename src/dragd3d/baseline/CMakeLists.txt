# ARAP baseline through CGAL (found in cmake/dragd3dDependencies.cmake). Its own target: CGAL's
# -frounding-math and its heavy headers stay here.
file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT _srcs)  # still being written
  set(_srcs ${CMAKE_CURRENT_BINARY_DIR}/empty_baseline.cpp)
  file(WRITE ${_srcs} "")
endif()
add_library(dragd3d_baseline STATIC ${_srcs})
set_target_properties(dragd3d_baseline PROPERTIES EXPORT_NAME baseline)
target_include_directories(dragd3d_baseline PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(dragd3d_baseline PUBLIC dragd3d_mesh PRIVATE CGAL::CGAL Eigen3::Eigen)
target_compile_definitions(dragd3d_baseline PRIVATE CGAL_EIGEN3_ENABLED)
dragd3d_warnings(dragd3d_baseline)
set_property(GLOBAL APPEND PROPERTY DRAGD3D_LIBRARIES dragd3d_baseline)
