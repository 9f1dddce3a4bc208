# Quality metrics of an edit (DESIGN §2 metrics): its own target, like baseline/, so CGAL's
# -frounding-math and heavy headers stay in self_intersections.cpp's target. Depends on core and
# mesh only (never on deform, render or LibTorch): any result, from any method, can be measured.
file(GLOB _srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(dragd3d_metrics STATIC ${_srcs})
set_target_properties(dragd3d_metrics PROPERTIES EXPORT_NAME metrics)
target_include_directories(dragd3d_metrics PUBLIC
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/src> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(dragd3d_metrics PUBLIC dragd3d_mesh nlohmann_json::nlohmann_json PRIVATE CGAL::CGAL Eigen3::Eigen)
dragd3d_warnings(dragd3d_metrics)
set_property(GLOBAL APPEND PROPERTY DRAGD3D_LIBRARIES dragd3d_metrics)
