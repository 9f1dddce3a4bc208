# ARAP baseline through CGAL. Its own target: CGAL's -frounding-math and its heavy headers stay here.
file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
if(NOT _srcs)  # still being written
  set(_srcs ${CMAKE_CURRENT_BINARY_DIR}/empty_baseline.cpp)
  file(WRITE ${_srcs} "")
endif()
find_package(CGAL REQUIRED)
add_library(dragd3d_baseline STATIC ${_srcs})
target_include_directories(dragd3d_baseline PUBLIC ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(dragd3d_baseline PUBLIC dragd3d_mesh PRIVATE CGAL::CGAL Eigen3::Eigen)
target_compile_definitions(dragd3d_baseline PRIVATE CGAL_EIGEN3_ENABLED)
dragd3d_warnings(dragd3d_baseline)
